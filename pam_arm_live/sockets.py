"""Who is connected to a server's port, from the kernel's table of TCP sockets. No rclpy here.

foxglove-sdk 0.30 tells a server listener of subscriptions, not of connections: a Foxglove
client that has connected but subscribed to nothing is seen only by the kernel.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["established_connections"]

#: The kernel's TCP tables (IPv4, IPv6): one socket a line, ``local_address`` as HEXIP:HEXPORT.
TCP_TABLES = (Path("/proc/net/tcp"), Path("/proc/net/tcp6"))
_ESTABLISHED = "01"  # the ``st`` column of include/net/tcp_states.h


def established_connections(port: int, tables=TCP_TABLES) -> int | None:
    """TCP connections established to local ``port`` on this host's network namespace (the
    clients of a server listening there); None where the tables cannot be read (not Linux).
    """
    count, found = 0, False
    for table in tables:
        try:
            lines = table.read_text().splitlines()[1:]
        except OSError:
            continue
        found = True
        for line in lines:
            fields = line.split()
            if len(fields) > 3 and fields[3] == _ESTABLISHED \
                    and int(fields[1].rpartition(":")[2], 16) == port:
                count += 1
    return count if found else None
