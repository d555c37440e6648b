"""The paper reproduced: :mod:`.study` (the runs the report rests on, measured),
:mod:`.claims` (each claim with its verdict), :mod:`.figures` (like the paper's Figs. 4-24),
:mod:`.report` (:func:`reproduce`: the report folder), :mod:`.sections` (the side studies as
sections of it) and :mod:`.studies` (delay, robustness maps, rig).
"""

__all__ = ["reproduce"]


def __getattr__(name: str):
    # Loaded when asked for: the report imports matplotlib and every side study.
    if name == "reproduce":
        from pam_arm_analysis.paper.report import reproduce

        return reproduce
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
