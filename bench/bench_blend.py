"""skillblend_blend benchmarks, each against its reference measured in the same run.

1. QP transition solve time (home -> Up_B start, 1.26 rad on wrist 3, moving end): our
   formulation through qpsolvers (Clarabel default, OSQP eps 1e-6 + polish) vs cvxpy on the SAME
   problem (same matrices), at the service's knot spacing (0.02 s) and at every sample (0.002 s).
   Targets: >= 5x faster than cvxpy, <= 10 ms.
2. Service latency of a 6-step sequence (Up_B, Down_B x 3, home -> ... -> home, GMR and DMP):
   real lfd + blend node processes, skills learned from the real demos; the sequencer core alone
   is timed too. Target <= 0.5 s.
3. Time parameterisation: our TOPP forward/backward pass vs toppra (TOPPRA, same path, same
   limits): duration ratio and wall time.
4. The reference sequence's peak |qdd| and duration per acceleration_scale, blended vs plain
   concatenation at the same scale (the default 0.3 meets the issue's 70 % target; 0.5 does not).
Usage: tools/env.sh python bench/bench_blend.py
"""
import os
import pathlib
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'test'))
import ros_testing  # noqa: E402  (environment defaults and NodeProcess)

from skillblend_blend.qp_transition import constraint_violation, first_problem, solve_transition  # noqa: E402
from skillblend_blend.time_parameterization import Limits, min_transition_time, topp_retime  # noqa: E402
from skillblend_driver import ur5e  # noqa: E402

warnings.filterwarnings('ignore')
DT = 0.002
UP_B_START = np.array([0.30, -1.67, 1.56, -1.43, -1.60, -2.83])


def best_of(fn, n=5):
    times = []
    out = None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), float(np.median(times)), out


def compare_solvers(problem, h):
    """Time qpsolvers (Clarabel, OSQP) and cvxpy on one problem; print the ratios."""
    import cvxpy as cp
    import qpsolvers

    P, c, G, hv, A, b, lb, ub = problem
    nvar = P.shape[0]
    results = {}
    for solver, kw in (('clarabel', {}), ('osqp', dict(eps_abs=1e-6, eps_rel=1e-6, polishing=True,
                                                          max_iter=200000))):
        if solver == 'osqp' and h < 0.01:
            continue  # seconds per solve at 0.002 s (see the issue); not repeated here
        results[solver] = best_of(lambda s=solver, k=kw: qpsolvers.solve_qp(P, c, G, hv, A, b, lb, ub, solver=s,
                                                                             verbose=False, **k), 3)
    # cvxpy as a user would call it for each new transition: build the problem and solve (its
    # default solver, and Clarabel as ours), so canonicalisation is part of its cost.
    names = {}
    for label, kw in (('cvxpy', {}), ('cvxpy+clar', {'solver': 'CLARABEL'})):
        def run_cvxpy(kw=kw, label=label):
            xv = cp.Variable(nvar)
            box = [] if lb is None else [xv >= lb, xv <= ub]
            prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(xv, cp.psd_wrap(P)) + c @ xv),
                              [G @ xv <= hv, A @ xv == b] + box)
            prob.solve(**kw)
            names[label] = prob.solver_stats.solver_name
            return xv.value
        results[label] = best_of(run_cvxpy, 3)
    print(f'knots every {h * 1e3:.0f} ms: {nvar} variables, {G.shape[0]} inequalities '
          f'(cvxpy default solver: {names["cvxpy"]})')
    ref, ref_clar = results['cvxpy'][0], results['cvxpy+clar'][0]
    for name, (best, med, x) in results.items():
        obj = 0.5 * x @ (P @ x) if x is not None else float('nan')
        print(f'  {name:10s} best {best * 1e3:8.1f} ms  median {med * 1e3:8.1f} ms  objective {obj:.6e}  '
              f'cvxpy/this {ref / best:6.1f}x  cvxpy+clarabel/this {ref_clar / best:5.1f}x')


def bench_qp():
    print('\n--- 1. QP transition: qpsolvers vs cvxpy, same problem')
    limits = Limits.ur5e()
    q0, v0, q1 = ur5e.HOME, np.zeros(6), UP_B_START
    v1 = np.array([0.05, -0.02, 0.0, 0.03, 0.0, -0.04])
    T = min_transition_time(q0, v0, q1, v1, limits)
    # the first QP solve_transition makes, with its knots at most 20 ms apart, and at every sample
    for h in (0.02, DT):
        compare_solvers(first_problem(q0, v0, q1, v1, limits, DT, knot_dt=h), h)
    # the full call as the service makes it (knots, spline, checks)
    best, med, tr = best_of(lambda: solve_transition(q0, v0, q1, v1, limits, DT), 5)
    print(f'solve_transition (service settings): best {best * 1e3:.1f} ms, median {med * 1e3:.1f} ms, '
          f'{len(tr.q)} samples, {tr.t[-1]:.3f} s (bound {T:.3f} s), check: '
          f'{constraint_violation(tr.q, q0, v0, q1, v1, DT, limits) or "all constraints met"}')


def bench_topp():
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    print('\n--- 3. Time parameterisation: ours vs toppra, same path and limits')
    ta.setup_logging('WARNING')
    limits = Limits.ur5e()
    s = np.linspace(0, 1, 100)[:, None]
    path = ur5e.HOME + np.hstack([0.8 * s, 0.3 * np.sin(np.pi * s), -0.5 * s ** 2, 0.2 * s,
                                  0.1 * np.sin(2 * np.pi * s), 1.26 * s])
    best, _, (t, q) = best_of(lambda: topp_retime(path, limits, DT, margin=0.0), 3)
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    spline = ta.SplineInterpolator(ss, path, bc_type='natural')
    vlim = np.stack([-limits.velocity, limits.velocity], axis=1)
    alim = np.stack([-limits.acceleration, limits.acceleration], axis=1)

    def run_toppra():
        inst = algo.TOPPRA([constraint.JointVelocityConstraint(vlim), constraint.JointAccelerationConstraint(alim)],
                           spline, gridpoints=ss, parametrizer='ParametrizeConstAccel')
        return inst.compute_trajectory()

    tbest, _, traj = best_of(run_toppra, 3)
    print(f'ours:   duration {t[-1]:.4f} s in {best * 1e3:.1f} ms ({len(path)} grid points)')
    print(f'toppra: duration {traj.duration:.4f} s in {tbest * 1e3:.1f} ms')
    print(f'duration ours/toppra {t[-1] / traj.duration:.4f}; wall time toppra/ours {tbest / best:.2f}x')


def bench_service():
    print('\n--- 2. Service latency, 6-step sequence (real lfd + blend processes)')
    import rclpy

    from skillblend_msgs.msg import BlendOptions, SkillStep
    from skillblend_msgs.srv import LearnSkill, SequenceSkills

    demos = ros_testing.SHARED_DEMOS
    if not (demos / 'Up_B').is_dir():
        print(f'real demos not found at {demos}: skipped')
        return
    tmp = pathlib.Path(tempfile.mkdtemp(prefix='bench_blend_'))
    exe = ROOT / 'install' / 'skillblend_lfd' / 'lib' / 'skillblend_lfd' / 'skillblend-import'
    for skill in ('Up_B', 'Down_B'):
        subprocess.run([str(exe), str(demos / skill), str(tmp / 'data')], check=True, capture_output=True)
    lfd = ros_testing.NodeProcess('skillblend_lfd', 'lfd', {'skill_dir': str(tmp / 'skills'),
                                                             'data_dir': str(tmp / 'data')}, log_dir=tmp)
    blend = ros_testing.NodeProcess('skillblend_blend', 'blend', log_dir=tmp)
    rclpy.init()
    node = rclpy.create_node(f'bench_blend_{os.getpid()}')
    try:
        def call(client, req, timeout=180):
            if not client.wait_for_service(timeout_sec=30):
                raise RuntimeError(f'{client.srv_name} not available')
            fut = client.call_async(req)
            rclpy.spin_until_future_complete(node, fut, timeout_sec=timeout)
            return fut.result()

        learn = node.create_client(LearnSkill, '/lfd/learn_skill')
        seq = node.create_client(SequenceSkills, '/blend/sequence_skills')
        for skill in ('Up_B', 'Down_B'):
            for method in ('dmp', 'gmr'):
                r = call(learn, LearnSkill.Request(skill=skill, method=method, demos=[skill], trim_idle=True))
                assert r.success, r.message
        # The full method (all-false BlendOptions would be the plain concatenation).
        FULL = BlendOptions(parabolic_blend=True, gmr_tolerance=True, qp_transition=True, time_parameterize=True)
        def latency(method, label):
            steps = [SkillStep(skill=s, method=method) for s in ['Up_B', 'Down_B'] * 3]
            req = SequenceSkills.Request(steps=steps, start_configuration=ur5e.HOME.tolist(),
                                         end_configuration=ur5e.HOME.tolist(), options=FULL)
            times = []
            for _ in range(5):
                t0 = time.perf_counter()
                res = call(seq, req)
                times.append(time.perf_counter() - t0)
                assert res.success, res.message
            print(f'{method} [{label}]: 6 steps, plan {res.metrics.n_points} samples ({res.metrics.duration:.2f} s), '
                  f'message {len(res.trajectory.points)} points: latency best {min(times):.3f} s, median '
                  f'{np.median(times):.3f} s (target 0.5 s: {"met" if np.median(times) <= 0.5 else "NOT met"})')
            return float(np.median(times))

        default = {m: latency(m, 'default trajectory_dt 0.01 s') for m in ('gmr', 'dmp')}
        # Reference, same run: the plan returned at every 2 ms sample (trajectory_dt 0).
        blend.stop()
        print_split(blend)
        blend = ros_testing.NodeProcess('skillblend_blend', 'blend', {'trajectory_dt': 0.0}, log_dir=tmp)
        full = latency('gmr', 'reference: trajectory_dt 0, every 2 ms sample')
        print(f'gmr latency ratio default / every-sample reference: {default["gmr"] / full:.2f}')
        # the core alone on the same skills, for the split between generation/transport and sequencing
        from skillblend_blend.sequencer import SequenceOptions, sequence
        from skillblend_msgs.srv import GenerateSkill
        gen = node.create_client(GenerateSkill, '/lfd/generate_skill')
        t0 = time.perf_counter()
        skills = [as_skill(call(gen, GenerateSkill.Request(skill=s, method='gmr', dt=DT)), s, 'gmr')
                  for s in ['Up_B', 'Down_B'] * 3]
        t_gen = time.perf_counter() - t0
        best, med, _ = best_of(lambda: sequence(skills, ur5e.HOME, ur5e.HOME, SequenceOptions(), DT), 5)
        print(f'gmr: 6 generate calls from this process {t_gen:.3f} s; sequencer core best {best:.3f} s, '
              f'median {med:.3f} s')
        sweep_scales(lambda s, m: call(gen, GenerateSkill.Request(skill=s, method=m, dt=DT)))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        print(f'lfd exit {lfd.stop()}, blend exit {blend.stop()}')
        print_split(blend)


def as_skill(response, name, method):
    """A GenerateSkill response as the sequencer's SkillTrajectory (covariance for GMR)."""
    from skillblend_blend.sequencer import SkillTrajectory
    from skillblend_driver.conversions import joint_trajectory_to_arrays

    t, q, _, _ = joint_trajectory_to_arrays(response.trajectory)
    cov = np.asarray(response.covariance).reshape(len(q), 6, 6) if len(response.covariance) else None
    return SkillTrajectory(t, q, cov, name, method)


def sweep_scales(generate):
    """Reference sequence (home, Up_B, Down_B, Up_B, Down_B, home) per acceleration_scale.

    Reference: the plain concatenation at the same scale (same run, same skills). Time-optimal
    transfers put the blended peak at the acceleration limit in use, so the peak ratio follows
    the scale; the issue's targets are ratio <= 0.3 and duration no longer.
    """
    from skillblend_blend.metrics import compute_metrics
    from skillblend_blend.sequencer import SequenceOptions, sequence

    print('\n--- 4. Peak |qdd| and duration vs acceleration_scale (reference: plain concatenation, same scale)')
    skills = {(s, m): as_skill(generate(s, m), s, m) for s in ('Up_B', 'Down_B') for m in ('dmp', 'gmr')}
    print(f'{"scale":>6s} {"plan":5s} {"peak blended":>12s} {"peak plain":>10s} {"ratio":>6s} '
          f'{"T blended":>9s} {"T plain":>8s} {"dT":>7s}')
    for scale in (0.2, 0.3, 0.4, 0.5, 0.7):
        for m in ('dmp', 'gmr'):
            steps = [skills[s, m] for s in ('Up_B', 'Down_B', 'Up_B', 'Down_B')]
            r = sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(acceleration_scale=scale), DT)
            b, p = compute_metrics(r.t, r.q), compute_metrics(r.plain_t, r.plain_q)
            pb, pp = max(b.peak_acceleration), max(p.peak_acceleration)
            print(f'{scale:6.2f} {m:5s} {pb:12.2f} {pp:10.2f} {pb / pp:6.3f} {b.duration:9.3f} {p.duration:8.3f} '
                  f'{b.duration - p.duration:+7.3f}')


def print_split(blend):
    """The blend node's own split of each request (generation, sequencing, response message)."""
    for line in blend.output().splitlines():
        if 'generate call' in line:
            print('  blend node:', line.split(']: ')[-1])


if __name__ == '__main__':
    bench_qp()
    bench_topp()
    bench_service()
