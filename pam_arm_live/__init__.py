"""The graph live in Foxglove: a bridge node for a running graph, and a bag served with
Foxglove's playback bar.

The names a user imports (``from pam_arm_live import BridgeNode, BagServer``):

- :class:`BridgeNode` (:mod:`~pam_arm_live.bridge`, ``pam-arm-bridge``): every topic of the
  graph over a Foxglove WebSocket server, every node's parameters, sim time, ``arm_markers``;
  its parameters are :class:`BridgeConfig` (:mod:`~pam_arm_live.config`);
- :class:`BagServer` (:mod:`~pam_arm_live.replay`, ``pam-arm replay --live``): a bag played to
  Foxglove, on the timeline of a :class:`Playhead` (:mod:`~pam_arm_live.playhead`);
- :func:`arm_parts` (:mod:`~pam_arm_live.markers`): the arm's shapes at q, q_d and ΔP, which
  :mod:`~pam_arm_live.marker_msgs` turns into a MarkerArray and
  :mod:`~pam_arm_live.side_view` into a figure.

The pure parts (config, playhead, markers) need no rclpy and no server: :class:`BridgeNode`
and :class:`BagServer` are imported only when first asked for, so that importing a pure part
pulls in neither.
"""

from pam_arm_live.config import BridgeConfig
from pam_arm_live.markers import arm_parts
from pam_arm_live.playhead import Playhead

__all__ = ["BridgeNode", "BagServer", "BridgeConfig", "Playhead", "arm_parts"]


def __getattr__(name: str):
    if name == "BridgeNode":
        from pam_arm_live.bridge import BridgeNode
        return BridgeNode
    if name == "BagServer":
        from pam_arm_live.replay import BagServer
        return BagServer
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
