"""The report's section on the robustness maps, as Markdown made from their cells (every
count, range and comparison is computed here from the study's
:class:`~pam_arm_analysis.paper.studies.robustness.study.Result`, so other data give another
text). No ROS here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pam_arm_analysis.formatting import LABEL, fmt
from pam_arm_analysis.paper.studies.robustness.study import (
    EQ30_BOUNDS,
    W_MIN,
    Definition,
    Result,
    eq30_holds,
)
from pam_arm_analysis.paper.study import paper_sta
from pam_arm_common.names import PLANT_NODE
from pam_arm_sim.plant import PlantConfig

__all__ = ["markdown", "tracking_sentence", "reach", "band_sentence", "rows_sentence",
           "comparison_sentence", "sensitivity_sentence", "eq30_sentence"]

UNCERTAINTY = f"{PLANT_NODE}:uncertainty"


def _cell(d: Definition, i: int, j: int) -> str:
    return f"{d.x.say(d.x.values[j])}, {d.y.say(d.y.values[i])}"


def _extremes(d: Definition, data: np.ndarray) -> str:
    """"from A mrad (where) to B mrad (where)" over the finite cells of ``data`` [rad]."""
    finite = np.where(np.isfinite(data), data, np.nan)
    if not np.isfinite(finite).any():
        return "not finite in any cell"
    lo = np.unravel_index(np.nanargmin(finite), data.shape)
    hi = np.unravel_index(np.nanargmax(finite), data.shape)
    return (f"from {fmt(data[lo] * 1e3)} mrad ({_cell(d, *lo)}) to {fmt(data[hi] * 1e3)} mrad "
            f"({_cell(d, *hi)})")


def tracking_sentence(rm: Result, d: Definition) -> str:
    """How many cells of each law track, and the range of each law's median error."""
    parts = []
    for law, m in rm.maps[d.name].items():
        tracks = rm.tracks(m)
        lost = int(np.sum(~np.isfinite(m.worst)))
        diverged = f", {lost} with a run that is not finite" if lost else ""
        parts.append(f"the {LABEL[law]} tracks in {int(tracks.sum())} of {tracks.size} cells"
                     f"{diverged}, its median RMS e {_extremes(d, m.median)}")
    return _sentence(parts)


def _reach(rm: Result, d: Definition, law: str) -> int:
    """How many columns, from the first, track at every y."""
    return _leading(np.all(rm.tracks(rm.maps[d.name][law]), axis=0))


def _leading(flags: np.ndarray) -> int:
    """How many of ``flags``, from the first, are all true."""
    return len(flags) if flags.all() else int(np.argmin(flags))


def reach(rm: Result, d: Definition, law: str) -> str:
    """How far along x ``law`` tracks at every y, as a clause made from the cells."""
    n, xs, label = _reach(rm, d, law), d.x.values, LABEL[law]
    if n == len(xs):
        return f"the {label} tracks at every {d.y.name} and {d.x.name} of the map"
    if n == 0:
        return f"the {label} fails at some {d.y.name} of the map already at {d.x.say(xs[0])}"
    return (f"the {label} tracks at every {d.y.name} of the map up to {d.x.say(xs[n - 1])}, "
            f"not at {d.x.value(xs[n])}")


def _sentence(clauses) -> str:
    text = "; ".join(clauses)
    return text[0].upper() + text[1:] + "."


def _band(d: Definition, ok: np.ndarray) -> str:
    """The y values of one column that track, in words."""
    at = np.flatnonzero(ok)
    if len(at) == 0:
        return f"at no {d.y.name}"
    if len(at) == len(ok):
        return f"at every {d.y.name}"
    if len(at) == 1:
        return f"only at {d.y.say(d.y.values[at[0]])}"
    if at[-1] - at[0] == len(at) - 1:
        return (f"at {d.y.name} {d.y.tick(d.y.values[at[0]])} to "
                f"{d.y.value(d.y.values[at[-1]])}")
    return f"at {d.y.name} " + ", ".join(d.y.value(d.y.values[i]) for i in at)


def band_sentence(rm: Result, d: Definition) -> str:
    """Which y track in the first and the last column, for each law."""
    clauses = []
    for j in (0, len(d.x.values) - 1):
        laws = [f"the {LABEL[law]}{' tracks' if k == 0 else ''} {_band(d, rm.tracks(m)[:, j])}"
                for k, (law, m) in enumerate(rm.maps[d.name].items())]
        clauses.append(f"at {d.x.say(d.x.values[j])} " + ", ".join(laws))
    return _sentence(clauses)


def rows_sentence(rm: Result, d: Definition, law: str) -> str:
    """From which y on every cell of ``law`` tracks (the rows from the top down)."""
    n = _leading(np.all(rm.tracks(rm.maps[d.name][law]), axis=1)[::-1])
    ys, label = d.y.values, LABEL[law]
    if n == len(ys):
        return f"Every cell tracks, whatever {d.x.name} and {d.y.name}."
    if n == 0:
        return f"Even at {d.y.say(ys[-1])} the {label} fails at some {d.x.name}."
    return (f"Every cell with {d.y.name} ≥ {d.y.value(ys[len(ys) - n])} tracks, whatever "
            f"{d.x.name}; at {d.y.say(ys[len(ys) - n - 1])} some do not.")


def comparison_sentence(rm: Result, d: Definition) -> str:
    """In how many cells the STA's median error is below the CSMC's, and by how much."""
    a, b = rm.maps[d.name]["csmc"].median, rm.maps[d.name]["sta"].median
    both = np.isfinite(a) & np.isfinite(b) & (a > 0) & (b > 0)
    below = int(np.sum(b[both] < a[both]))
    ratio = float(np.median(a[both] / b[both])) if both.any() else float("nan")
    return (f"The STA's median RMS e is below the CSMC's in {below} of {a.size} cells; over the "
            f"cells, the CSMC's is ×{fmt(ratio)} the STA's at the median.")


def _spread(data: np.ndarray, axis: int) -> float:
    """The largest max/min of the finite positive cells along ``axis`` (1: along a row)."""
    ratios = []
    for line in np.moveaxis(data, axis, -1):
        ok = line[np.isfinite(line) & (line > 0)]
        if len(ok) > 1:
            ratios.append(ok.max() / ok.min())
    return max(ratios) if ratios else float("nan")


def sensitivity_sentence(rm: Result, d: Definition, law: str) -> str:
    """Which axis moves ``law``'s median error more."""
    m = rm.maps[d.name][law]
    along_x, along_y = _spread(m.median, 1), _spread(m.median, 0)
    more = d.x.name if along_x > along_y else d.y.name
    return (f"At a fixed {d.y.name} the {LABEL[law]}'s median error changes by up to "
            f"×{fmt(along_x)} across the {d.x.name} values, at a fixed {d.x.name} by up to "
            f"×{fmt(along_y)} across the {d.y.name} values: {more} matters more.")


def eq30_sentence(rm: Result, d: Definition) -> str:
    """Where eq. 30 holds on the λ × W map, and which cells track on either side of it."""
    m = rm.maps[d.name]["sta"]
    holds = np.array([[eq30_holds(lam, w) for w in d.x.values] for lam in d.y.values])
    tracks = rm.tracks(m)
    bounds = ", ".join(f"{k} = {v:g}" for k, v in
                       zip(("Φ", "Γm", "ΓM"), (EQ30_BOUNDS[n] for n in
                                               ("phi", "gamma_min", "gamma_max"))))
    text = (f"Eq. 30 as printed ({bounds}) holds in {int(holds.sum())} of {holds.size} cells "
            f"(right of W = Φ/Γm = {W_MIN:.3f} and on or above the curve λ = λ_min(W)), "
            f"{int(np.sum(tracks & holds))} of which track; {int(np.sum(tracks & ~holds))} of "
            f"the {int(np.sum(~holds))} cells that break it track anyway (the conditions are "
            "sufficient, not necessary)")
    paper = paper_sta()
    if paper.gain in d.y.values and paper.integral_gain in d.x.values:
        i, j = d.y.values.index(paper.gain), d.x.values.index(paper.integral_gain)
        verdict = "tracks" if tracks[i, j] else "does not track"
        text += (f"; the paper's λ = {paper.gain:g}, W = {paper.integral_gain:g} {verdict} "
                 f"(worst draw {fmt(m.worst[i, j] * 1e3)} mrad)")
    return text + "."


def _setting(rm: Result, d: Definition) -> str:
    u = d.plant.get("uncertainty", PlantConfig().uncertainty)
    if UNCERTAINTY in (d.x.key, d.y.key):
        centre = "(1 + uncertainty)·Table 3"
    else:
        centre = "Table 3" if u == 0 else f"(1 + {u:g})·Table 3"
    laws = " and ".join(LABEL[law] for law in rm.maps[d.name])
    return (f"{laws}; {d.x.name} (across) × {d.y.name} (up), {len(d.x.values)} × "
            f"{len(d.y.values)} cells "
            f"of {rm.draws} runs whose δ_i are drawn within ±{100 * rm.spread:g} % around "
            f"{centre}; computed in {rm.wall_time[d.name]:.0f} s.")


def _findings(rm: Result, d: Definition) -> list[str]:
    if d.eq30:
        return [tracking_sentence(rm, d), rows_sentence(rm, d, "sta"), eq30_sentence(rm, d),
                sensitivity_sentence(rm, d, "sta")]
    out = [tracking_sentence(rm, d)]
    if all(_reach(rm, d, law) for law in rm.maps[d.name]):
        out.append(_sentence(reach(rm, d, law) for law in rm.maps[d.name]))
    else:  # some law fails already in the first column: say which y track at either end
        out.append(band_sentence(rm, d))
    if set(rm.maps[d.name]) == {"csmc", "sta"}:
        out.append(comparison_sentence(rm, d))
    return out


def markdown(rm: Result, pictures: Sequence[str] = ()) -> list[str]:
    """The report's section on the maps, as lines of Markdown; ``pictures``: the figure files
    that :func:`~pam_arm_analysis.paper.studies.robustness.figures.figures` wrote (a map whose
    file is not among them is shown without its figure).
    """
    runs = sum(int(m.runs.sum()) for maps in rm.maps.values() for m in maps.values())
    lines = [
        "## Robustness maps",
        "",
        f"{len(rm.definitions)} sweeps (`pam_arm_analysis.paper.studies.robustness`, run by "
        f"the machinery of `pam-arm sweep` on {rm.workers} local "
        f"process{'es' if rm.workers > 1 else ''}, "
        f"seed {rm.seed}, {runs} runs in "
        f"{sum(rm.wall_time.values()):.0f} s), each a grid of two parameters, everything else "
        "as in the paper's runs. The sines of eq. 32 run for "
        + (f"{rm.duration:g} s instead of the paper's 100 s, to fit the demo's time"
           if rm.duration < 100.0 else f"{rm.duration:g} s")
        + f"; RMS e over t ≥ {rm.settle:g} s. Each map shows the median and the worst draw of "
        "every cell; each run draws its own δ_i (a generator per run, spawned from the seed), "
        "so neighbouring cells differ by their draws too. A cell *tracks* when its worst "
        "draw's RMS e is at most "
        f"{fmt(rm.threshold * 1e3)} mrad (the delay study's threshold; edged in white on the "
        "maps). Every cell's median and worst are in `metrics.json` "
        "(`robustness_maps`).",
        "",
    ]
    for d in rm.definitions:
        lines += [f"### {d.title}", "", _setting(rm, d), "", " ".join(_findings(rm, d)), ""]
        if d.picture in pictures:
            lines += [f"![{d.title}]({d.picture})", ""]
    return lines
