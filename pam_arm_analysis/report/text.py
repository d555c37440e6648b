"""The words of ``pam-arm report``: one table with a column per run, the best of each metric
in bold, ratios to the first run, the steps' responses, and the figures. No ROS here.
"""

from __future__ import annotations

from pam_arm_analysis.formatting import fmt, table
from pam_arm_analysis.report.figures import FIGURES
from pam_arm_analysis.report.measures import METRICS, STEP_METRICS, RunMeasures, Value

__all__ = ["markdown", "best"]


def best(runs: list[RunMeasures], key: str) -> str | None:
    """The name of the run with the lowest value of metric ``key``; None with a single run,
    when no run has a value, or when every run has the same (no run is better); a tie for
    the lowest goes to the first.
    """
    have = [(m.values[key].value, i) for i, m in enumerate(runs) if m.values[key].value is not None]
    if len(runs) < 2 or not have or (len(have) == len(runs)
                                     and len({value for value, _ in have}) == 1):
        return None
    return runs[min(have)[1]].name


def _cell(value: Value, first: Value | None, bold: bool) -> str:
    if value.value is None:
        return f"— ({value.why})"
    text = fmt(value.value)
    if first is not None and first.value:
        text += f" (×{fmt(value.value / first.value, 2)})"
    return f"**{text}**" if bold else text


def _metrics_table(runs: list[RunMeasures]) -> list[str]:
    header = ["metric", "unit"] + [m.name for m in runs]
    rows = []
    for key, (label, unit) in METRICS.items():
        winner = best(runs, key)
        first = runs[0].values[key] if len(runs) > 1 else None
        rows.append([label, unit] + [
            _cell(m.values[key], first if i else None, m.name == winner)
            for i, m in enumerate(runs)])
    return table(header, rows)


def _steps_table(m: RunMeasures) -> list[str]:
    header = ["segment from [s]", "move [rad]"] + [
        f"{label} [{unit}]" for label, unit in STEP_METRICS.values()]
    rows = [[fmt(step.time), fmt(step.size)] + [
        _cell(step.values[key], None, False) for key in STEP_METRICS] for step in m.steps]
    return table(header, rows)


def _run_lines(m: RunMeasures) -> list[str]:
    lines = [f"### {m.name}", "",
             f"- bag: `{m.source}`",
             f"- {fmt(m.duration)} s from t = {fmt(m.start)} s; errors scored on the "
             f"{'true q (plant_state)' if m.scored_on == 'truth' else 'measured q (joint_states)'}"
             "; "
             f"settled window from t = {fmt(m.settle)} s"]
    lines += [f"- note: {note}" for note in m.notes]
    return lines + ["", *_steps_table(m), ""]


def markdown(runs: list[RunMeasures], pictures: list[str]) -> str:
    """The report as Markdown: the side-by-side table, each run's steps, the figures."""
    names = ", ".join(m.name for m in runs)
    lines = [f"# Report: {names}", ""]
    if len(runs) > 1:
        lines += [f"Lower is better for every metric; the best of each is in **bold**, and "
                  f"(×r) is the ratio to the first run, {runs[0].name}.", ""]
    lines += [*_metrics_table(runs), "", "## Runs", ""]
    for m in runs:
        lines += _run_lines(m)
    lines += ["## Figures", ""]
    for stem in pictures:
        lines += [f"### {FIGURES[stem]}", "", f"![{FIGURES[stem]}]({stem}.png)", ""]
    return "\n".join(lines)

