"""The Jazzy ``main`` every skillblend node uses: spin, exit 0 on SIGINT/SIGTERM without a traceback.

The stop signals are handled here, not by rclpy's own handlers: with those, about one stop in
twenty on a loaded 2-core machine left a node waiting in ``rcl_wait`` for good (the signal had
arrived; the executor was never woken), and ``skillblend up`` killed it after 10 s. Here a
Python handler records the signal and the executor is spun in slices of at most SPIN_SLICE, so
the main thread sees a stop within one slice whatever the executor does, and shuts down itself.
"""
import signal

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

#: Longest wait of one executor slice [s]: the bound on how late a stop signal is seen.
SPIN_SLICE = 0.1
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def spin_node(node_factory, args=None, threads=1):
    """Create the node with ``node_factory()``, spin it until SIGINT or SIGTERM, clean up.

    ``threads`` > 1 spins a MultiThreadedExecutor (nodes whose service callbacks wait on
    other services need it, with reentrant callback groups).
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stopped = []

    def on_signal(signum, frame):
        # Only recorded: a Python handler runs between any two bytecodes of the main thread,
        # also inside rclpy's Context.ok(), which holds a non-reentrant lock that shutting the
        # context down here would wait for forever (seen once in `make test`).
        stopped.append(signum)

    previous = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS}
    node = None
    try:
        node = node_factory()
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else SingleThreadedExecutor()
        executor.add_node(node)
        while not stopped and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_SLICE)
        # As rclpy's own handler does: the context goes first, so waits on it in other threads
        # end, and the node's last calls (call_while_up) know it is stopping.
        rclpy.try_shutdown()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # The context went down while the executor was building its wait set ("the given
        # context is not valid"): a stop, not a failure.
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
            # another thread shut the context down between try_shutdown's check and its call
            pass
        for s, handler in previous.items():
            signal.signal(s, handler)
    return 0


def call_while_up(node, function, *args):
    """``function(*args)``; a failure once ``node``'s context has been shut down is ignored.

    A node's last words on exit (a zero twist, a zero wrench, an action result) race the
    shutdown after SIGINT/SIGTERM: the context can go between a check and the call, which then
    raises.
    """
    try:
        return function(*args)
    except Exception:  # RCLError, or InvalidHandle once the node is being destroyed
        if node.context.ok():
            raise
        return None
