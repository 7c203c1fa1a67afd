"""The Jazzy ``main`` every skillblend node uses: spin, exit 0 on SIGINT/SIGTERM without a traceback.

The stop signals are handled here, not by rclpy's own handlers: with those, about one stop in
twenty on a loaded 2-core machine left a node waiting in ``rcl_wait`` for good (the signal had
arrived; the executor was never woken), and ``skillblend up`` killed it after 10 s. Here a
Python handler only records the signal, and a timer on a steady clock wakes the executor every
STOP_CHECK; its callback ends the spin when a signal was recorded, and the main thread then
shuts down. Two ways that failed are avoided on purpose:

- shutting the context down inside the signal handler: a Python handler runs between any two
  bytecodes of the main thread, also inside ``Context.ok()``, which holds a non-reentrant lock
  that the shutdown then waits for forever (the admittance node deadlocked once);
- spinning in slices (``spin_once(timeout_sec)``): every wait then creates and destroys a timer,
  which cost the busy nodes (500 Hz topics) enough CPU to slow the study's executions by a third.
"""
import signal

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

#: Period of the stop check [s]: the bound on how late a stop signal ends the spin.
STOP_CHECK = 0.1
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _StopRequestedError(Exception):
    """Raised by the stop check's callback: the executor passes it out of ``spin``."""


def spin_node(node_factory, args=None, threads=1):
    """Create the node with ``node_factory()``, spin it until SIGINT or SIGTERM, clean up.

    ``threads`` > 1 spins a MultiThreadedExecutor (nodes whose service callbacks wait on
    other services need it, with reentrant callback groups).
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stopped = []

    def on_signal(signum, frame):
        stopped.append(signum)   # only recorded: see the module docstring

    def check_stop():
        if stopped:
            raise _StopRequestedError()

    previous = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS}
    node = None
    try:
        node = node_factory()
        node.create_timer(STOP_CHECK, check_stop, callback_group=MutuallyExclusiveCallbackGroup(),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else SingleThreadedExecutor()
        executor.add_node(node)
        if not stopped:
            executor.spin()
    except (_StopRequestedError, KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # The context went down while the executor was building its wait set ("the given
        # context is not valid"): a stop, not a failure.
        if rclpy.ok():
            raise
    finally:
        # As rclpy's own handler does, the context goes first: waits on it in other threads end,
        # and the node's last calls (call_while_up) know it is stopping.
        try:
            rclpy.try_shutdown()
        except RCLError:
            # another thread shut the context down between try_shutdown's check and its call
            pass
        if node is not None:
            shutdown = getattr(node, 'shutdown', None)
            if shutdown is not None:
                shutdown()
            node.destroy_node()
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
