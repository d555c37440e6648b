"""The report's side studies as sections: how each is made, written and drawn into the
report. No ROS here.

Every side study has the same shape (:mod:`pam_arm_analysis.paper.studies`): ``study.run``
returns a ``Result`` with ``to_dict()``, ``text.markdown(result, pictures)`` writes its
section, ``figures.figures(result, folder)`` its PNG files. A :class:`Section` ties one into
:func:`~pam_arm_analysis.paper.report.reproduce`, which takes a list of them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from pam_arm_analysis.formatting import Progress
from pam_arm_analysis.paper.studies.delay import figures as delay_figures
from pam_arm_analysis.paper.studies.delay import study as delay_study
from pam_arm_analysis.paper.studies.delay import text as delay_text
from pam_arm_analysis.paper.studies.rig import figures as rig_figures
from pam_arm_analysis.paper.studies.rig import study as rig_study
from pam_arm_analysis.paper.studies.rig import text as rig_text
from pam_arm_analysis.paper.studies.robustness import figures as robustness_figures
from pam_arm_analysis.paper.studies.robustness import study as robustness_study
from pam_arm_analysis.paper.studies.robustness import text as robustness_text
from pam_arm_analysis.paper.study import Study

__all__ = ["Section", "DELAY", "MAPS", "RIG", "STUDIES"]


@dataclass(frozen=True)
class Section:
    """A side study as a section of the report: how it is made, written and drawn."""

    key: str  #: the result's entry in ``metrics.json``
    #: (study, progress) → the result: the study's run, given the report's own runs (a
    #: study may reuse the runs the report simulated)
    run: Callable[[Study, Progress], Any]
    markdown: Callable[[Any, Sequence[str]], list[str]]  #: (result, figure files) → lines
    figures: Callable[[Any, Path], list[str]]  #: (result, folder) → the files written
    result: Any = None  #: made already: taken as it is instead of running the study

    def made(self, result) -> Section:
        """The same section with its result made already (e.g. by a test)."""
        return replace(self, result=result)


def _delays(st: Study, progress: Progress) -> delay_study.Result:
    """The delay study, reusing the report's simulated undelayed runs for delay 0."""
    undelayed = {n: r for n, r in st.runs.items() if st.sources.get(n) == "simulated"}
    return delay_study.run(progress=progress, given=undelayed)


#: Transport delay of ΔP (about 20 s of runs).
DELAY = Section("delay_study", _delays, delay_text.markdown, delay_figures.figures)
#: Robustness maps (three sweeps, about 3 min on two cores; needs pyarrow, the ``sweep``
#: extra).
MAPS = Section("robustness_maps", lambda st, progress: robustness_study.run(progress=progress),
               robustness_text.markdown, robustness_figures.figures)
#: The rig beyond the paper (every law on every rig level, about two minutes of runs on two
#: cores).
RIG = Section("rig_study", lambda st, progress: rig_study.run(progress=progress),
              rig_text.markdown, rig_figures.figures)
#: The report's side studies, in its order.
STUDIES = (DELAY, MAPS, RIG)
