"""Keep a graph to itself: a DDS domain no other cooperating process on this machine uses.

No ROS here. Tests, benchmarks and batch jobs (``pam-arm demo``) claim a domain with
:func:`claim_domain` before rclpy starts; an interactive ``pam-arm run`` uses the
environment as ROS users set it (``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE``).
"""

from __future__ import annotations

import atexit
import fcntl
import os
import tempfile
from pathlib import Path

__all__ = ["claim_domain"]

# Fast DDS maps domain d to UDP ports 7400 + 250·d (+ offsets): ids up to 101 stay below
# the Linux ephemeral range. 0 is the default every stranger uses, so it is left alone.
_DOMAINS = range(1, 102)
_held: list = []


@atexit.register
def _release() -> None:
    for handle in _held:
        handle.close()


def claim_domain(first: int | None = None) -> int:
    """Claim a free domain id for the life of this process and export it, with discovery
    limited to this machine, into ``os.environ`` (so child processes inherit it).

    A domain is held by an exclusive lock on a file in the temp folder; the lock goes with
    the process, so a crashed run frees its domain. Raises RuntimeError when all are taken.

    Parameters
    ----------
    first : int, optional
        Where the search starts in the pool of ids 1-101: the id ``first % 101 + 1`` is tried
        first, then the next ones, wrapping around; None = the process id, so that concurrent
        processes start apart.
    """
    folder = Path(tempfile.gettempdir()) / "pam-arm-domains"
    folder.mkdir(exist_ok=True)
    start = (os.getpid() if first is None else first) % len(_DOMAINS)
    for i in range(len(_DOMAINS)):
        domain = _DOMAINS[(start + i) % len(_DOMAINS)]
        handle = open(folder / f"{domain}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _held.append(handle)
        os.environ.update(isolated_environment(domain))
        return domain
    raise RuntimeError(f"no free ROS domain id in {_DOMAINS.start}..{_DOMAINS.stop - 1}")


def isolated_environment(domain: int) -> dict[str, str]:
    """The environment variables that put a process on ``domain``, on this machine only."""
    return {"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
