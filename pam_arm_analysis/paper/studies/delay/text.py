"""The report's section on a transport delay of ΔP, as Markdown made from the study's numbers.
No ROS here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from pam_arm_analysis.formatting import LABEL, fmt, table
from pam_arm_analysis.loop.metrics import SETTLE
from pam_arm_analysis.paper.studies.delay.study import Result
from pam_arm_common.names import PAPER_LAWS

__all__ = ["markdown"]


def boundary_sentence(st: Result, law: str) -> str:
    """Where ``law`` stops tracking, in words, with the errors on both sides."""
    b = st.boundary[law]
    label = LABEL[law]
    if b is None:
        worst = max(p.rms_error for p in st.scan[law])
        return (f"{label} tracks at every delay tried up to {st.limit_ms} ms (worst RMS e "
                f"{fmt(worst * 1e3)} mrad)")
    by_delay = {p.delay_ms: p for p in st.scan[law]}
    before, at = by_delay[b - 1], by_delay[b]
    return (f"{label} stops tracking at a delay of {b} ms: RMS e {fmt(before.rms_error * 1e3)} "
            f"mrad at {b - 1} ms, {fmt(at.rms_error * 1e3)} mrad at {b} ms")


def _trend(st: Result, law: str) -> str:
    """How the sines' error and chattering of ``law`` change from the shortest to the
    longest delay of the table, in numbers.
    """
    lo, hi = min(st.delays_ms), max(st.delays_ms)
    a, b = st.point(law, "sines", lo), st.point(law, "sines", hi)
    return (f"{LABEL[law]} from {lo} to {hi} ms: RMS e {fmt(a.rms_error * 1e3)} → "
            f"{fmt(b.rms_error * 1e3)} mrad (×{fmt(b.rms_error / a.rms_error)}), ΔP total "
            f"variation {fmt(a.total_variation)} → {fmt(b.total_variation)} kPa/s.")


def _tables(st: Result) -> list[str]:
    """The table of the section: sines, then steps, every law and delay."""
    rows_sines, rows_steps = [], []
    for law in PAPER_LAWS:
        for d in st.delays_ms:
            p, q = st.point(law, "sines", d), st.point(law, "steps", d)
            rows_sines.append([LABEL[law], f"{d}", fmt(p.rms_error * 1e3), fmt(p.max_error * 1e3),
                               fmt(p.total_variation), fmt(p.high_frequency_rms)])
            rows_steps.append([LABEL[law], f"{d}", fmt(q.rms_error * 1e3), fmt(q.max_error * 1e3),
                               fmt(q.overshoot_percent), fmt(q.total_variation),
                               fmt(q.high_frequency_rms)])
    return [
        "Sines (eq. 32, 100 s):",
        "",
        *table(["law", "delay [ms]", "RMS e [mrad]", "max e [mrad]",
                "ΔP total variation [kPa/s]", "ΔP RMS > 10 Hz [kPa]"], rows_sines),
        "",
        "Steps (60 s):",
        "",
        *table(["law", "delay [ms]", "RMS e, held levels [mrad]", "max e [mrad]",
                "overshoot at the 100° step [%]", "ΔP total variation [kPa/s]",
                "ΔP RMS > 10 Hz [kPa]"], rows_steps),
    ]


def markdown(st: Result, pictures: Sequence[str] = ()) -> list[str]:
    """The report's section on the delay, as lines of Markdown; ``pictures``: the figure
    files that :func:`~pam_arm_analysis.paper.studies.delay.figures.figures` wrote.
    """
    lines = [
        "## A transport delay on the ΔP link",
        "",
        "The plant applies each ΔP a whole number of 1 ms steps late (plant parameter "
        "`command_delay`, zeros at the start), as a link between controller and rig would; "
        "`pam_arm_analysis.paper.studies.delay`, everything else as in the paper's runs. "
        "Tracking error: "
        f"RMS and max |e| over t ≥ {SETTLE:g} s on the sines, over the last {SETTLE:g} s of "
        "each level on the steps. Chattering: total variation of the command ΔP per second, "
        "and its RMS above 10 Hz.",
        "",
        *_tables(st),
        "",
        f"**Where each law stops tracking** (sines; stops = RMS e over t ≥ {SETTLE:g} s above "
        f"{fmt(st.threshold)} rad ({fmt(math.degrees(st.threshold))}°) or a state that is not "
        f"finite; searched every 10 ms up to {st.limit_ms} ms, then every 1 ms in the first "
        "interval that fails): "
        + "; ".join(boundary_sentence(st, law) for law in PAPER_LAWS) + ".",
        "",
        " ".join(_trend(st, law) for law in PAPER_LAWS) + " The relay of the CSMC switches a "
        "delay after s crosses 0, so it rides a limit cycle that widens with the delay (fewer, "
        "equally large flips per second: less total variation, more error); the STA's "
        "command is continuous and its error stays small much longer. ",
        f"Computed in {st.wall_time:.0f} s.",
        "",
    ]
    for picture in pictures:
        lines += [f"![delay study]({picture})", ""]
    return lines
