"""Subscriptions of a node on a small helper node with an executor thread of its own.

Three reasons to keep subscriptions off a node's main executor:

- **Latency** (the driver's /cmd_twist): the driver's executor also serves an action server and a
  dozen services; rclpy rebuilds that wait set in Python for every dispatch, which delayed 100 Hz
  twists by 2-6 ms (median; up to 30 ms, measured on 2 cores), while a node with only the command
  subscriptions receives them in < 1 ms. The twist watchdog counts from receipt, so such a delay
  is stop latency: twists must reach it in well under a control period.
- **CPU at 500 Hz** (the admittance node's and the recorder's streams, the operator's pose): the
  helper spins rclpy's event executor (``rclpy.experimental.EventsExecutor``, in C++), which
  dispatches a message for about a third of what a SingleThreadedExecutor's Python wait-set
  bookkeeping costs (``bench/bench_executor.py``). With the streams on their nodes' own
  executors, teaching on 2 cores held the simulated cell at about half of real time.
- **Subscriptions that come and go** (the operator's /tcp_pose, one per demo): destroying a
  subscription while a MultiThreadedExecutor waits in another thread kills that executor's spin
  (Jazzy rclpy: ``InvalidHandle`` from the subscription's QoS event handler in ``add_to_wait_set``).
  A helper is destroyed only after its own executor has stopped, so nothing races.

The thread checks a stop flag between ``spin_once`` calls rather than being stopped by
``Executor.shutdown``, which in Jazzy does not wait for a ``spin_once`` in progress. Jazzy's event
executor has no guard conditions and its ``wake`` does not end a ``spin_once``, so each waits at
most :data:`SPIN_TIMEOUT` (a timeout there is a C++ timer, not rclpy's per-wait Python one): a
helper stops within that time.
"""
import threading

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor

#: [s] longest wait of one spin_once of the helper, so the longest a stop waits for it.
SPIN_TIMEOUT = 0.05


class SubscriberNode:
    """A hidden helper node ``_<parent>_<suffix>`` with subscriptions spun in a daemon thread.

    Topic names are resolved by ``parent`` (its namespace and remappings apply); the helper ignores
    the global arguments so that a ``__node:=`` remap renames only the parent.
    """

    def __init__(self, parent, subscriptions, suffix):
        """``subscriptions``: iterable of (message type, topic, callback, QoS depth or profile[, raw]).

        ``raw`` true hands the callback the serialised message (bytes), as ``create_subscription``.
        """
        name = f'_{parent.get_name()}_{suffix}'
        self.node = rclpy.create_node(name, namespace=parent.get_namespace(), context=parent.context,
                                      use_global_arguments=False, start_parameter_services=False)
        for msg_type, topic, callback, qos, *raw in subscriptions:
            self.node.create_subscription(msg_type, parent.resolve_topic_name(topic), callback, qos,
                                          raw=bool(raw and raw[0]))
        self._context = parent.context
        self._stop = threading.Event()
        self.executor = EventsExecutor(context=parent.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=name, daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            while not self._stop.is_set() and self._context.ok():
                self.executor.spin_once(timeout_sec=SPIN_TIMEOUT)
        except ExternalShutdownException:
            pass
        except RCLError:
            # SIGINT's handler shut the context down while spin_once built its wait set.
            if self._context.ok():
                raise

    def shutdown(self):
        """Stop the thread, then destroy the helper node. Safe to call twice."""
        if self.node is None:
            return
        self._stop.set()
        self._thread.join()
        self.executor.shutdown()
        self.node.destroy_node()
        self.node = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown()
