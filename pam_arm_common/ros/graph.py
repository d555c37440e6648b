"""Questions to the ROS graph: whether a publisher reaches its subscribers, and nodes named as
users write them.
"""

from __future__ import annotations

from collections.abc import Iterable

from rclpy.node import Node

__all__ = ["matched", "node_key", "reaches_all"]


def matched(node: Node, publisher, needs: tuple[str, str] | None = None) -> bool:
    """Whether ``publisher`` reaches every subscriber of its topic that the graph shows, at
    least one, and (if given) the node ``needs`` = (namespace, name) among them.

    What a sample published now is sure to reach: a reliable writer delivers to the readers
    it has matched, so the first message of a lockstep run waits for this.
    """
    topic = publisher.topic_name
    subscribers = node.get_subscriptions_info_by_topic(topic)
    if not subscribers or publisher.get_subscription_count() < len(subscribers):
        return False
    return needs is None or any((s.node_namespace, s.node_name) == needs for s in subscribers)


def node_key(node: Node, name: str) -> tuple[str, str]:
    """(namespace, name) of a node named as users write it: relative names are in ``node``'s
    namespace, as topic names are.
    """
    if name.startswith("/"):
        namespace, _, base = name.rpartition("/")
        return namespace or "/", base
    return node.get_namespace(), name


def reaches_all(node: Node, publisher, names: Iterable[str]) -> bool:
    """Whether ``publisher`` is matched to every subscriber its topic shows, and the nodes
    ``names`` (a ``wait_for``) are among them: what a first message needs to reach them.
    """
    keys = [node_key(node, n) for n in names]
    return matched(node, publisher) and all(matched(node, publisher, needs=k) for k in keys)
