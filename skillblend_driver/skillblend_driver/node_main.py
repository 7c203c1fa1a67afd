"""The Jazzy ``main`` every skillblend node uses: spin, exit 0 on SIGINT/SIGTERM without a traceback.

rclpy's own signal handler shuts the context down and wakes the executors. About one stop in
twenty on a loaded 2-core machine left a node waiting in ``rcl_wait`` for good anyway (py-spy:
the main thread idle in the wait), and ``skillblend up`` killed it after 10 s. A daemon thread
therefore watches the context and, once it is down, wakes the executor every STOP_CHECK until
the spin has ended. (Handling the signals in Python instead cost the busy nodes CPU in their
hot path or deadlocked on rclpy's context lock; the watch is off that path.)
"""
import threading
import time

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor

#: Period of the context watch [s]: the bound on how late a missed wake-up is made good.
STOP_CHECK = 0.1


def spin_node(node_factory, args=None, threads=1):
    """Create the node with ``node_factory()``, spin it until SIGINT or SIGTERM, clean up.

    ``threads`` > 1 spins a MultiThreadedExecutor (nodes whose service callbacks wait on
    other services need it, with reentrant callback groups).
    """
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else SingleThreadedExecutor()
        executor.add_node(node)
        threading.Thread(target=_wake_once_down, args=(executor,), name='wake_once_down', daemon=True).start()
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # SIGINT/SIGTERM's handler shut the context down while a MultiThreadedExecutor was
        # building its wait set ("the given context is not valid"): a stop, not a failure.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            shutdown = getattr(node, 'shutdown', None)
            if shutdown is not None:
                shutdown()
            node.destroy_node()
        try:
            rclpy.try_shutdown()
        except RCLError:
            # SIGINT's handler shut the context down between try_shutdown's check and its call
            pass
    return 0


def _wake_once_down(executor):
    """Wait for the default context to go down, then wake ``executor`` every STOP_CHECK."""
    while rclpy.ok():
        time.sleep(STOP_CHECK)
    while True:   # a daemon: ends with the process
        try:
            executor.wake()
        except Exception:  # the executor is being torn down: nothing left to wake
            return
        time.sleep(STOP_CHECK)


def call_while_up(node, function, *args):
    """``function(*args)``; a failure after SIGINT/SIGTERM shut ``node``'s context down is ignored.

    A node's last words on exit (a zero twist, a zero wrench, an action result) race the signal
    handler: the context can go between a check and the call, which then raises.
    """
    try:
        return function(*args)
    except Exception:  # RCLError, or InvalidHandle once the node is being destroyed
        if node.context.ok():
            raise
        return None
