"""The umbrella command ``pam-arm`` (:func:`main`) and what it is made of: the graph in one
process or as processes (:mod:`pam_arm.graph`), the parameter and lifecycle clients, the
ready-made parameter files of the paper's runs (:mod:`pam_arm.scenario_files`).
"""

__all__ = ["main"]


def __getattr__(name: str):
    # On first use, not on import: ``python -m pam_arm.cli`` imports this package first, and
    # runpy warns about a module imported before it is run.
    if name == "main":
        from pam_arm.cli import main

        return main
    raise AttributeError(f"module 'pam_arm' has no attribute {name!r}")
