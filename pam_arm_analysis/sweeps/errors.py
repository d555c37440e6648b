"""The errors of sweeps and tunings: one base class, :class:`SweepError`, so that a caller
(the command line) catches them all in one place. No ROS here.
"""

from __future__ import annotations

__all__ = ["SweepError", "SpecError", "OutputError", "SchedulerError", "ExtraMissing"]


class SweepError(Exception):
    """Base of every error a sweep or a tuning raises on purpose; the message says what is
    wrong and, where it can, what to do.
    """


class SpecError(SweepError, ValueError):
    """A spec (or an option of the command) that cannot run; the message starts with the
    offending key.
    """


class OutputError(SweepError, RuntimeError):
    """The output folder holds something a sweep or a tuning must not overwrite."""


class SchedulerError(SweepError, OSError):
    """The Dask scheduler given cannot be reached (nothing listens at the address, or it does
    not answer in time): not a mistake in the spec, but the place it was to run.
    """


class ExtraMissing(SweepError, ImportError):
    """A module of the ``sweep`` extra is not installed."""
