"""What the bag tests share: bags written without ROS (CDR payloads, a 1 kHz run with
parameters) and mcap's own count of what a cut-off file holds, handed to tests as the
``samples`` fixture."""

from __future__ import annotations

import struct
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.typesys import Stores, get_typestore

from pam_arm_bag import BagWriter, Qos

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
FLOAT64 = "std_msgs/msg/Float64"
JOINT_STATE = "sensor_msgs/msg/JointState"
#: What Fast DDS discovery reports for a default rclpy publisher (history and depth unknown).
OFFERED = Qos(history="unknown", depth=0)


def cdr_float64(x: float) -> bytes:
    """std_msgs/Float64 as CDR (little-endian encapsulation header, then the double)."""
    return b"\x00\x01\x00\x00" + struct.pack("<d", x)


def joint_state(t_ns: int, q: float) -> bytes:
    msg = TYPESTORE.types[JOINT_STATE](
        header=TYPESTORE.types["std_msgs/msg/Header"](
            stamp=TYPESTORE.types["builtin_interfaces/msg/Time"](
                sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id=""),
        name=["elbow"], position=np.array([q]), velocity=np.array([2 * q]),
        effort=np.array([-q]))
    return bytes(TYPESTORE.serialize_cdr(msg, JOINT_STATE))


def write_run(folder: Path, n: int = 2500, **writer) -> BagWriter:
    """A bag with n Float64 and n JointState at 1 ms steps, an unused topic and parameters."""
    w = BagWriter(folder, **writer)
    w.add_topic("/delta_p", FLOAT64, [OFFERED])
    w.add_topic("/joint_states", JOINT_STATE, [OFFERED])
    w.add_topic("/never", FLOAT64, [OFFERED, OFFERED])
    w.add_parameters("/pam_arm_sim", {"dt": 0.001, "mode": "lockstep"}, 0, "start")
    for k in range(n):
        t = k * 1_000_000
        w.write("/delta_p", cdr_float64(0.5 * k), t, 10**18 + t, k + 1)
        w.write("/joint_states", joint_state(t, 0.001 * k), t, 10**18 + t, k + 1)
    w.add_parameters("/pam_arm_controller", {"law": "sta", "sta.gain": 2.0,
                                             "frequencies": [0.02, 0.05]}, n * 10**6, "change")
    return w


def messages_in_complete_chunks(path: Path) -> int:
    """Count with mcap's own stream reader what a reindex can recover: the messages of every
    chunk before the file is cut off."""
    n = 0
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    n += sum(isinstance(r, Message) for r in breakup_chunk(record))
        except Exception:  # the cut-off end
            pass
    return n


@pytest.fixture
def samples() -> SimpleNamespace:
    """The sample-bag helpers above: ``samples.write_run(folder)``, ``samples.FLOAT64``, ..."""
    return SimpleNamespace(TYPESTORE=TYPESTORE, FLOAT64=FLOAT64, JOINT_STATE=JOINT_STATE,
                           OFFERED=OFFERED, cdr_float64=cdr_float64, joint_state=joint_state,
                           write_run=write_run,
                           messages_in_complete_chunks=messages_in_complete_chunks)
