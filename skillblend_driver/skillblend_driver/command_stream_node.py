"""Streamed commands of a node (the driver's /cmd_twist) on a small executor thread of their own.

Why: the driver's executor also serves an action server and a dozen services; rclpy rebuilds that
wait set in Python for every dispatch, which delayed 100 Hz twists by 2-6 ms (median; up to 30 ms)
on this 2-core machine, while a node with only the command subscriptions receives them in < 1 ms.
The twist watchdog counts from receipt, so that delay was stop latency.
"""
import threading

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


class CommandStreamNode:
    """A hidden helper node ``_<parent>_commands`` with subscriptions spun in a daemon thread.

    Topic names are resolved by ``parent`` (its namespace and remappings apply); the helper ignores
    the global arguments so that a ``__node:=`` remap renames only the parent.
    """

    def __init__(self, parent, subscriptions):
        """``subscriptions``: iterable of (message type, topic, callback, QoS depth)."""
        self.node = rclpy.create_node(f'_{parent.get_name()}_commands', namespace=parent.get_namespace(),
                                      context=parent.context, use_global_arguments=False,
                                      start_parameter_services=False)
        for msg_type, topic, callback, depth in subscriptions:
            self.node.create_subscription(msg_type, parent.resolve_topic_name(topic), callback, depth)
        self._context = parent.context
        self.executor = SingleThreadedExecutor(context=parent.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=f'{parent.get_name()}_commands', daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass
        except RCLError:
            # SIGINT's handler shut the context down while spin_once built its wait set.
            if self._context.ok():
                raise

    def shutdown(self):
        """Stop the thread and destroy the helper node. Safe to call twice."""
        if self.node is None:
            return
        self.executor.shutdown(timeout_sec=1.0)
        self._thread.join(timeout=2.0)
        self.node.destroy_node()
        self.node = None
