"""The project's vocabulary, written once: node, topic and joint names, the laws, the time
modes, the reference profiles, and the labelled fields of ``controller_state``.

Every node, the command line's choices, the launcher, the study, the figures and the bag
reader take their names from here, so that a name changes in one place. Node and topic
names are a contract (docs/contracts.md): other tools find the graph by them.
"""

from __future__ import annotations

__all__ = [
    "PLANT_NODE", "REFERENCE_NODE", "CONTROLLER_NODE", "RECORDER_NODE", "BRIDGE_NODE",
    "LOOP_NODES", "JOINT_STATES", "REFERENCE", "DELTA_P", "CONTROLLER_STATE", "PLANT_STATE",
    "CLOCK", "TOPIC_TYPES", "ARM_MARKERS", "FRAME", "JOINT", "LAWS", "PAPER_LAWS",
    "VELOCITY_SOURCES", "MODES",
    "REALTIME", "LOCKSTEP", "PROFILES", "STATE_FIELDS", "PLANT_STATE_FIELDS", "UNKNOWN_NODE",
    "run_name",
]

# Default node names (a node started with ``-r __node:=...`` takes another).
PLANT_NODE = "pam_arm_sim"
REFERENCE_NODE = "pam_arm_reference"
CONTROLLER_NODE = "pam_arm_controller"
RECORDER_NODE = "pam_arm_recorder"
BRIDGE_NODE = "pam_arm_bridge"
#: The three nodes of the closed loop, in the order the launcher starts them.
LOOP_NODES = (REFERENCE_NODE, CONTROLLER_NODE, PLANT_NODE)

# Topics. Relative, so that ``-r __ns:=/arm2`` moves an arm; /clock is absolute (ROS's own).
JOINT_STATES = "joint_states"
REFERENCE = "reference"
DELTA_P = "delta_p"
CONTROLLER_STATE = "controller_state"
PLANT_STATE = "plant_state"
CLOCK = "/clock"
#: The message type of each topic of the loop, as ROS names it (docs/contracts.md,
#: "Topics"): the nodes make their endpoints with these, the recorder subscribes them early.
TOPIC_TYPES = {
    JOINT_STATES: "sensor_msgs/msg/JointState",
    REFERENCE: "trajectory_msgs/msg/JointTrajectory",
    DELTA_P: "std_msgs/msg/Float64",
    CONTROLLER_STATE: "std_msgs/msg/Float64MultiArray",
    PLANT_STATE: "std_msgs/msg/Float64MultiArray",
    CLOCK: "rosgraph_msgs/msg/Clock",
}
#: The bridge's drawing of the arm (visualization_msgs/MarkerArray), in frame FRAME.
ARM_MARKERS = "arm_markers"
FRAME = "base"

#: The node name rmw gives an endpoint whose node it does not know yet (discovery in
#: progress): not a node of the graph, and never one to ask or to refuse.
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"

#: The arm's one joint, in JointState.name and JointTrajectory.joint_names.
JOINT = "elbow"

#: The paper's two laws: CSMC (eq. 26) and super-twisting (eq. 29).
PAPER_LAWS = ("csmc", "sta")
#: Every law the controller offers (``law`` parameter): the paper's two and the
#: adaptive-gain super-twisting of Shtessel, Taleb & Plestan (2012). A law's index here is
#: its code in ``controller_state``'s ``law`` field.
LAWS = PAPER_LAWS + ("asta",)
#: Where the controller takes q̇ from (``velocity_source``): the JointState (the paper), or a
#: robust exact differentiator of the measured q.
VELOCITY_SOURCES = ("measured", "differentiator")

REALTIME = "realtime"
LOCKSTEP = "lockstep"
#: The plant's time modes (``mode`` parameter); every other node follows the plant's.
MODES = (REALTIME, LOCKSTEP)

#: Reference profiles (``profile`` parameter): eq. 32's sum of sines, and steps.
PROFILES = ("sines", "steps")

#: Labels of ``controller_state`` (std_msgs/Float64MultiArray), in order: the time of the
#: state answered [s], e [rad], ė [rad/s], s [rad/s], u_eq and u_sw [rad/s²], ΔP [kPa], the
#: STA integral z [rad/s²], the law in force (its index in :data:`LAWS`), the reference q_d
#: [rad], its age when used [s], the count of input messages refused so far, and the mean
#: switching term ū_sw [rad/s²] (an estimate of −Δf, handed to a new law at a switch).
STATE_FIELDS = (
    "t", "e", "e_dot", "s", "u_eq", "u_sw", "delta_p", "sta_z", "law", "q_d",
    "reference_age", "rejected", "u_sw_mean",
)

#: Labels of ``plant_state`` (std_msgs/Float64MultiArray), in order: the time of the state
#: [s], the true q [rad] and q̇ [rad/s] (``joint_states`` carries what the sensors measure),
#: the command ΔP_c held over the step just ended before the clip at ``delta_p_limit`` and
#: the applied ΔP_a acting at t [kPa] (the clipped command, lagged when
#: ``pressure_time_constant`` > 0), the muscle pressures P_b = P0b − ΔP_a and
#: P_t = P0t + ΔP_a [kPa] (eq. 8-9 as corrected in docs/paper.md), and 1 when the clip was
#: active over that step, else 0.
PLANT_STATE_FIELDS = (
    "t", "q", "q_dot", "delta_p_commanded", "delta_p_applied", "p_bicep", "p_tricep",
    "saturated",
)


def run_name(law: str, profile: str) -> str:
    """The name of a paper run, e.g. ``sta_steps``: its bag folder and parameter file."""
    return f"{law}_{profile}"
