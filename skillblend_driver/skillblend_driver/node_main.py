"""The Jazzy ``main`` every skillblend node uses: spin, exit 0 on SIGINT without a traceback."""
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor


def spin_node(node_factory, args=None, threads=1):
    """Create the node with ``node_factory()``, spin it, clean up.

    ``threads`` > 1 spins a MultiThreadedExecutor (nodes whose service callbacks wait on
    other services need it, with reentrant callback groups).
    """
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        if threads > 1:
            executor = MultiThreadedExecutor(num_threads=threads)
            executor.add_node(node)
            executor.spin()
        else:
            rclpy.spin(node)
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
            # SIGINT's handler shut the context down between try_shutdown's check and its call.
            pass
    return 0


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
