"""Sim speed in fast mode: the SimBackend control loop against raw mj_step on the same model.

Measures, for 5 s of simulated time each, while tracking a smooth joint trajectory:
- raw ``mujoco.mj_step`` on the cell model (the named reference: MuJoCo itself),
- the backend loop the driver runs each period: ``read_state`` + ``servo_j`` + ``wait_period``,
and prints steps/s, real-time factor (sim time / wall time; 1.0 = 500 Hz) and their ratio.
Usage: tools/env.sh python bench/bench_sim.py [sim_seconds]
"""
import sys
import time

import mujoco
import numpy as np

from skillblend_driver import ur5e
from skillblend_sim.sim_backend import SimBackend


def trajectory(n, period):
    t = np.arange(1, n + 1) * period
    return ur5e.HOME + 0.5 * np.sin(2 * np.pi * t / (n * period))[:, None] * np.array([1, -0.5, 0.8, 1, 1, 1])


def bench_raw(n):
    backend = SimBackend()
    m, d = backend.model, backend.data
    qs = trajectory(n, m.opt.timestep)
    act = backend._act
    start = time.perf_counter()
    for q in qs:
        d.ctrl[act] = q
        mujoco.mj_step(m, d)
    return time.perf_counter() - start


def bench_backend(n):
    backend = SimBackend()
    backend.connect()
    qs = trajectory(n, backend.period)
    errors = np.empty(n)
    start = time.perf_counter()
    for k, q in enumerate(qs):
        state = backend.read_state()
        backend.servo_j(q)
        backend.wait_period()
        errors[k] = np.abs(state.q - q).max()
    return time.perf_counter() - start, errors


def main(argv):
    seconds = float(argv[1]) if len(argv) > 1 else 5.0
    period = ur5e.CONTROL_PERIOD
    n = int(seconds / period)
    raw = bench_raw(n)
    loop, _ = bench_backend(n)
    print(f'sim time per run: {seconds:.1f} s = {n} steps of {period * 1e3:.0f} ms')
    print(f'reference raw mj_step:            {n / raw:9.0f} steps/s   RTF {seconds / raw:6.2f}')
    print(f'backend read_state+servo_j+wait:  {n / loop:9.0f} steps/s   RTF {seconds / loop:6.2f}')
    print(f'ratio backend / raw mj_step:      {raw / loop:9.2f}')
    print(f'real-time capable (RTF >= 1):     {"yes" if seconds / loop >= 1.0 else "NO"}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
