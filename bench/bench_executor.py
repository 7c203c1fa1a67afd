"""CPU per received message: a SubscriberNode helper against the node's own executor.

A publisher process sends /joint_states-like messages (sensor_msgs/JointState, 6 joints) at
500 Hz, the driver's control rate. This process subscribes, for 5 s each, on

- the named reference: a SingleThreadedExecutor spinning the subscribing node (what a node's
  ``spin_node`` uses), and
- a :class:`skillblend_driver.subscriber_node.SubscriberNode` helper (rclpy's event executor),

and prints the process CPU per message for each, their ratio, and the messages received
(all of them are expected: the target is a ratio <= 0.6 with nothing lost).
Usage: tools/env.sh python bench/bench_executor.py
"""
import os
import resource
import signal
import subprocess
import sys
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from skillblend_driver.subscriber_node import SubscriberNode

TOPIC = '/bench_executor_stream'
RATE = 500.0
WINDOW = 5.0


def publish(seconds):
    """The publisher process: JointState at RATE for ``seconds``."""
    signal.signal(signal.SIGTERM, lambda *_: os._exit(0))  # terminate() ends it quietly
    rclpy.init()
    node = rclpy.create_node('bench_executor_publisher')
    pub = node.create_publisher(JointState, TOPIC, 10)
    msg = JointState(name=[f'j{i}' for i in range(6)], position=[0.0] * 6, velocity=[0.0] * 6)
    start, k = time.monotonic(), 0
    while time.monotonic() - start < seconds:
        k += 1
        msg.position[0] = float(k)
        pub.publish(msg)
        time.sleep(max(0.0, start + k / RATE - time.monotonic()))


def cpu():
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def measure(count, warm_up=1.0):
    """(CPU seconds, messages) over WINDOW after ``warm_up``; ``count`` is the callback's list."""
    time.sleep(warm_up)
    c0, n0 = cpu(), len(count)
    time.sleep(WINDOW)
    return cpu() - c0, len(count) - n0


def on_executor(parent):
    count, stop = [], threading.Event()
    parent.create_subscription(JointState, TOPIC, count.append, 10)
    wake = parent.create_guard_condition(lambda: None)
    executor = SingleThreadedExecutor()
    executor.add_node(parent)

    def spin():  # as spin_node: no timeout, a guard condition ends the wait
        while not stop.is_set():
            executor.spin_once()

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    result = measure(count)
    stop.set()
    wake.trigger()
    thread.join()
    executor.shutdown()
    return result


def on_helper(parent):
    count = []
    with SubscriberNode(parent, [(JointState, TOPIC, count.append, 10)], 'bench'):
        return measure(count)


def main():
    publisher = subprocess.Popen([sys.executable, __file__, 'publish', str(4 * WINDOW)])
    try:
        rclpy.init()
        reference_node = rclpy.create_node('bench_executor_reference')
        helper_parent = rclpy.create_node('bench_executor_parent')
        reference, helper = on_executor(reference_node), on_helper(helper_parent)
    finally:
        publisher.terminate()
        publisher.wait()
    expected = RATE * WINDOW
    rows = [('reference SingleThreadedExecutor', *reference), ('SubscriberNode (event executor)', *helper)]
    for name, seconds, n in rows:
        print(f'{name:34s} {n:5d} of ~{expected:.0f} messages, {seconds / max(n, 1) * 1e6:6.0f} us CPU each')
    ratio = (helper[0] / max(helper[1], 1)) / (reference[0] / max(reference[1], 1))
    print(f'ratio helper / reference CPU per message: {ratio:.2f} (target <= 0.6)')
    lost = expected - helper[1]
    ok = ratio <= 0.6 and lost <= 0.02 * expected
    print('OK' if ok else 'MISSED')
    return 0 if ok else 1


if __name__ == '__main__':
    if sys.argv[1:2] == ['publish']:
        publish(float(sys.argv[2]))
    else:
        sys.exit(main())
