"""The levels of ``pam_arm_common.diagnostics``, written without ROS, are those of
``diagnostic_msgs/DiagnosticStatus``: a report's level goes into the message as it is."""

from diagnostic_msgs.msg import DiagnosticStatus

from pam_arm_common.diagnostics import ERROR, LEVELS, OK, STALE, WARN, Report


def test_the_levels_are_diagnostic_status_s():
    assert (OK, WARN, ERROR, STALE) == (DiagnosticStatus.OK, DiagnosticStatus.WARN,
                                        DiagnosticStatus.ERROR, DiagnosticStatus.STALE)
    assert [LEVELS[level] for level in (OK, WARN, ERROR, STALE)] == ["OK", "WARN", "ERROR",
                                                                      "STALE"]


def test_a_report_keeps_the_worst_level_and_its_reason():
    report = Report()
    report.worse(WARN, "late")
    report.worse(OK, "fine")
    assert (report.level, report.message) == (WARN, "late")
    report.worse(ERROR, "stopped")
    assert (report.level, report.message) == (ERROR, "stopped")
