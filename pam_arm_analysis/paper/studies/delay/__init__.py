"""A transport delay on the ΔP link, against the two laws: where each law stops tracking.

Like every side study of the report: :func:`.study.run` → :class:`.study.Result` (its
``to_dict()`` goes into ``metrics.json``), :func:`.text.markdown` (the report's section),
:func:`.figures.figures` (its PNG files).
"""

__all__ = ["study", "text", "figures"]
