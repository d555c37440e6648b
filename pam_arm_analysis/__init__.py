"""pam-arm's analysis: the closed loop offline, runs read back from bags, their metrics,
sweeps and tuning, and the paper's report. No ROS here but in :func:`read_run`.

    from pam_arm_analysis import Scenario, metrics, simulate

    run = simulate(Scenario.paper("sta", "steps"))
    print(metrics.compute(run).rms_error)

The rooms: :mod:`.loop` (the scenarios, the offline loop and its batches, runs from bags, the
metrics), :mod:`.sweeps` (``pam-arm sweep`` and ``pam-arm tune``), :mod:`.paper` (the paper's
report and its side studies). Importing this package loads numpy and the project's models
only: :func:`read_run` (rclpy) and :func:`reproduce` (matplotlib) are imported when first used.
"""

from pam_arm_analysis.loop import metrics
from pam_arm_analysis.loop.scenarios import PAPER_SCENARIOS, Scenario
from pam_arm_analysis.loop.simulate import BatchResult, Run, simulate, simulate_batch

__all__ = ["Scenario", "PAPER_SCENARIOS", "Run", "simulate", "simulate_batch", "BatchResult",
           "metrics", "read_run", "reproduce"]


def __getattr__(name: str):
    # The two names whose modules import rclpy or matplotlib, loaded only when asked for.
    if name == "read_run":
        from pam_arm_analysis.loop.runs import read_run

        return read_run
    if name == "reproduce":
        from pam_arm_analysis.paper.report import reproduce

        return reproduce
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
