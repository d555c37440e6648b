"""Which law on which rig: every law on the rig beyond the paper, scored on the truth.

Like every side study of the report: :func:`.study.run` → :class:`.study.Result` (its
``to_dict()`` goes into ``metrics.json``), :func:`.text.markdown` (the report's section),
:func:`.figures.figures` (its PNG files); :mod:`.workspace` holds where the valves can hold
the arm and the scenarios that stay there.
"""

__all__ = ["study", "text", "figures", "workspace"]
