"""Sim time as integer nanoseconds, the one conversion every node and the offline simulator
share, so that they evaluate the reference at the very same floats. No ROS here: a stamp is
anything with ``sec`` and ``nanosec`` (builtin_interfaces/Time).
"""

from __future__ import annotations

__all__ = ["seconds", "stamp_to_ns", "ns_to_sec_nanosec"]

NS = 1_000_000_000


def seconds(t_ns: int) -> float:
    """Sim time [s] from integer nanoseconds."""
    return t_ns / 1e9


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time → integer nanoseconds."""
    return stamp.sec * NS + stamp.nanosec


def ns_to_sec_nanosec(t_ns: int) -> tuple[int, int]:
    """Integer nanoseconds → (sec, nanosec) of a builtin_interfaces/Time."""
    return divmod(t_ns, NS)
