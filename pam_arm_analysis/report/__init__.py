"""``pam-arm report``: any recorded runs measured, side by side, and drawn. No ROS here."""

from pam_arm_analysis.report.build import ReportError, report
from pam_arm_analysis.report.measures import RunMeasures, Value, measure

__all__ = ["report", "ReportError", "measure", "RunMeasures", "Value"]
