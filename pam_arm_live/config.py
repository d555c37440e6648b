"""The bridge's parameters (``pam_arm_bridge``), as a schema: no rclpy here.

The ROS names are the contract of docs/contracts.md. A topic's rate limit is the per-topic
decimation of what goes to Foxglove: a browser drawing plots does not need the loop's 1 kHz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pam_arm_common.schema import Config, parameter

__all__ = ["BridgeConfig", "parse_rate", "rate_for"]


#: The lowest rate a topic may be decimated to [Hz] (one message in 1000 s; a slower one
#: would overflow the period in ns); 0 means every message.
MIN_RATE = 1e-3


def parse_rate(entry: str) -> tuple[str, float]:
    """``"/joint_states=250"`` → ``("/joint_states", 250.0)``; ValueError when malformed."""
    topic, sep, value = entry.rpartition("=")
    if not sep or not topic.strip():
        raise ValueError(f"{entry!r} is not TOPIC=HZ")
    rate = float(value)
    if not (rate == 0 or MIN_RATE <= rate < math.inf):
        raise ValueError(f"{entry!r}: the rate must be 0 or from {MIN_RATE:g} on, finite")
    return topic.strip(), rate


def _rates_ok(entries: tuple) -> bool:
    try:
        for entry in entries:
            parse_rate(entry)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class BridgeConfig(Config):
    """The bridge node's parameters."""

    host: str = parameter("127.0.0.1", "address the Foxglove WebSocket server binds to",
                          read_only=True)
    port: int = parameter(8765, "TCP port of the server; 0 = any free port (logged)",
                          low=0, high=65535, read_only=True)
    max_rate: float = parameter(100.0, "most messages a second forwarded per topic [Hz], on "
                                "wall time; 0 = every message", low=0.0,
                                rule=lambda r: r == 0 or r >= MIN_RATE,
                                rule_text=f"0, or at least {MIN_RATE:g}")
    topic_rates: tuple = parameter((), "per-topic exceptions to max_rate, as TOPIC=HZ (0 = "
                                   "every message), e.g. /controller_state=1000",
                                   item=str, rule=_rates_ok,
                                   rule_text=f"each entry TOPIC=HZ with HZ 0 or at least "
                                             f"{MIN_RATE:g}")
    markers_rate: float = parameter(30.0, "rate of arm_markers [Hz], on wall time",
                                    low=0.0, low_open=True, high=1000.0, read_only=True)


def rate_for(config: BridgeConfig, topic: str) -> float:
    """The rate limit [Hz] of ``topic`` (a fully qualified name); 0 = none."""
    for entry in config.topic_rates:
        name, rate = parse_rate(entry)
        if name == topic:
            return rate
    return config.max_rate
