"""How the report writes numbers, names and tables: significant digits, the laws' labels,
degrees, markdown tables, progress lines. No ROS here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from pam_arm_common.names import LAWS

__all__ = ["Progress", "quiet", "ticker", "LABEL", "DEG", "fmt", "table"]

#: Where the report's progress lines go (e.g. ``print``).
Progress = Callable[[str], None]

#: The laws as the report names them.
LABEL = {law: law.upper() for law in LAWS}
#: Degrees per radian.
DEG = 180.0 / math.pi


def quiet(message: str) -> None:
    """A :data:`Progress` that says nothing: the default of every ``progress``."""
    del message


def ticker(progress: Progress, what: str, every: float = 1.0) -> Callable[[int, int], None]:
    """A ``progress(k, n)`` for the simulators that tells ``progress`` how far ``what`` is,
    at most once per ``every`` seconds of wall time, so that short runs stay quiet.
    """
    last = [time.perf_counter()]

    def tick(k: int, n: int) -> None:
        now = time.perf_counter()
        if now - last[0] >= every:
            last[0] = now
            progress(f"{what}: {100 * k // n:3d} %")

    return tick


def fmt(x: float, digits: int = 3) -> str:
    """A number with ``digits`` significant digits, without exponent where readable."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if x == 0.0:
        return "0"
    if 1e-3 <= abs(x) < 1e5:
        decimals = max(0, digits - 1 - int(math.floor(math.log10(abs(x)))))
        return f"{x:.{decimals}f}"
    return f"{x:.{digits - 1}e}"


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A markdown table, as lines; a ``|`` inside a cell is escaped."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |"
              for row in rows]
    return lines
