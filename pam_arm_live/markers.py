"""The arm drawn in 3D: the geometry of ``arm_markers``, as plain numbers (no rclpy).

After the paper's Fig. 1 (Khames and Al-Jodah, "Second Order Sliding Mode Controller Design
for Pneumatic Artificial Muscle", Journal of Engineering 24(1), 2018; the rig of Repperger,
Johnson and Phillips, "A VSC position tracking system involving a large scale pneumatic
muscle actuator", IEEE CDC 1998): a pulley of radius r at the joint carries the link of
length l; a cable over the pulley joins two muscles that hang below it, one on each side.

Frame ``base``: the joint at the origin, x horizontal, z up, the arm turning about y in the
x-z plane; q is measured from +x towards +z, so gravity's torque goes with cos q (δ7 of eq.
15). With τ = (F_t − F_b) r (eq. 2) the tricep must turn the link towards +q: pulling down at
x = −r does, so the tricep hangs at x = −r and the bicep at x = +r. Each muscle's contraction
is eq. 10-11, x_t = (π/2 + q) r and x_b = (π/2 − q) r (their sum, π r, is the cable's
constant length), so a contracting muscle shortens and its cable lengthens. Its pressure is
P_t = P0t + ΔP and P_b = P0b − ΔP (eq. 8-9, as corrected in docs/paper.md); colour (blue at
0 kPa, red at 2 P0) and thickness follow it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pam_arm_sim.model import TABLE_2, ArmParameters

__all__ = ["Part", "Geometry", "arm_parts", "link_tip", "muscle_pressures"]

# Drawing sizes [m]: the paper gives none; these keep the muscles below the pulley for the
# runs' range of q (about 0.5-2.6 rad) and in proportion to the link.
_ANCHOR_DEPTH = 0.55  # the muscles' lower ends, below the joint
_REST_LENGTH = 0.35  # a muscle's drawn length at zero contraction
_MIN_LENGTH = 0.03
_LINK_WIDTH = 0.03
_MUSCLE_WIDTH = (0.025, 0.07)  # at 0 kPa and at 2 P0


@dataclass(frozen=True)
class Part:
    """One marker: ``kind`` ``cylinder`` (centre ``position``, axis along the quaternion
    ``orientation`` (x, y, z, w) applied to +z, ``scale`` = diameters and length) or ``lines``
    (``points``, pairs of ends, ``scale[0]`` = width). ``colour`` is RGBA in 0..1.
    """

    id: int
    name: str
    kind: str
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    scale: tuple[float, float, float] = (0.0, 0.0, 0.0)
    colour: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    points: tuple[tuple[float, float, float], ...] = ()


@dataclass(frozen=True)
class Geometry:
    """The arm's sizes: pulley radius r and link length l from Table 2, P0 of each muscle."""

    r: float = TABLE_2.r
    l: float = TABLE_2.l  # noqa: E741 (Table 2's symbol, as ArmParameters.l)
    p0_bicep: float = TABLE_2.P0b
    p0_tricep: float = TABLE_2.P0t

    @classmethod
    def of(cls, arm: ArmParameters) -> Geometry:
        return cls(arm.r, arm.l, arm.P0b, arm.P0t)


def link_tip(q: float, geometry: Geometry = Geometry()) -> tuple[float, float, float]:
    """The link's free end at angle q: l (cos q, 0, sin q)."""
    return (geometry.l * math.cos(q), 0.0, geometry.l * math.sin(q))


def muscle_pressures(delta_p: float, geometry: Geometry = Geometry()) -> tuple[float, float]:
    """(P_b, P_t) [kPa] = (P0b − ΔP, P0t + ΔP), eq. 8-9."""
    return geometry.p0_bicep - delta_p, geometry.p0_tricep + delta_p


def _about_y(angle: float) -> tuple[float, float, float, float]:
    """The rotation taking +z to (cos q, 0, sin q): a turn of π/2 − q about +y."""
    half = 0.5 * (math.pi / 2 - angle)
    return (0.0, math.sin(half), 0.0, math.cos(half))


def _link(id_: int, name: str, q: float, g: Geometry, colour) -> Part:
    tip = link_tip(q, g)
    return Part(id_, name, "cylinder", position=(tip[0] / 2, 0.0, tip[2] / 2),
                orientation=_about_y(q), scale=(_LINK_WIDTH, _LINK_WIDTH, g.l), colour=colour)


def _pressure_look(pressure: float, p0: float) -> tuple[float, tuple]:
    share = min(max(pressure / (2.0 * p0), 0.0), 1.0) if p0 > 0 else 0.5
    width = _MUSCLE_WIDTH[0] + share * (_MUSCLE_WIDTH[1] - _MUSCLE_WIDTH[0])
    return width, (share, 0.2, 1.0 - share, 0.9)


def _muscle(id_: int, name: str, side: float, contraction: float, pressure: float,
            p0: float, g: Geometry) -> tuple[Part, tuple]:
    """A muscle from its anchor up to where its cable starts; returns it and the cable."""
    x = side * g.r
    length = min(max(_REST_LENGTH - contraction, _MIN_LENGTH), _ANCHOR_DEPTH - _MIN_LENGTH)
    bottom = -_ANCHOR_DEPTH
    top = bottom + length
    width, colour = _pressure_look(pressure, p0)
    part = Part(id_, name, "cylinder", position=(x, 0.0, (top + bottom) / 2),
                scale=(width, width, length), colour=colour)
    return part, ((x, 0.0, top), (x, 0.0, 0.0))


def arm_parts(q: float, q_d: float | None, delta_p: float,
              geometry: Geometry = Geometry()) -> list[Part]:
    """The drawing at angle q with the reference q_d (None: no ghost) and the input ΔP:
    pulley, link, the two muscles with their cables, and the ghost link at q_d.

    Parameters
    ----------
    q : float
        The arm's angle [rad].
    q_d : float or None
        The reference angle [rad] of the ghost link; None = no ghost.
    delta_p : float
        ΔP [kPa]: the muscles are drawn at their pressures P0b − ΔP and P0t + ΔP (eq. 8-9).
    geometry : Geometry
        The sizes and initial pressures to draw with (Table 2's by default).
    """
    g = geometry
    p_b, p_t = muscle_pressures(delta_p, g)
    bicep, bicep_cable = _muscle(2, "bicep", +1.0, (math.pi / 2 - q) * g.r, p_b,
                                 g.p0_bicep, g)
    tricep, tricep_cable = _muscle(3, "tricep", -1.0, (math.pi / 2 + q) * g.r, p_t,
                                   g.p0_tricep, g)
    # The cable wraps the upper half of the pulley between its two tangent points.
    arc = [(g.r * math.cos(a), 0.0, g.r * math.sin(a))
           for a in (math.pi * k / 12 for k in range(13))]
    cable = [bicep_cable[0], bicep_cable[1], tricep_cable[0], tricep_cable[1]]
    for a, b in zip(arc, arc[1:]):
        cable += [a, b]
    parts = [
        Part(0, "pulley", "cylinder", orientation=(math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)),
             scale=(2 * g.r, 2 * g.r, 0.02), colour=(0.6, 0.6, 0.6, 1.0)),
        _link(1, "link", q, g, (0.9, 0.9, 0.9, 1.0)),
        bicep,
        tricep,
        Part(4, "cable", "lines", scale=(0.004, 0.0, 0.0), colour=(0.1, 0.1, 0.1, 1.0),
             points=tuple(cable)),
    ]
    if q_d is not None:
        parts.append(_link(5, "reference", q_d, g, (0.2, 0.9, 0.3, 0.35)))
    return parts
