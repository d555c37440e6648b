"""The umbrella command ``pam-arm`` (:func:`main`) and what it is made of: the graph in one
process or as processes (:mod:`pam_arm.graph`), the parameter and lifecycle clients, the
ready-made parameter files of the paper's runs (:mod:`pam_arm.scenario_files`)."""

from pam_arm.cli import main

__all__ = ["main"]
