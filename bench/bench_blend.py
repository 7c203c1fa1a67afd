"""skillblend_blend benchmarks, each printed as ratios against a reference measured in the same run.

1. Jerk-limited transfers (Ruckig, the default join) against the QP transition with jerk
   objective on the same boundary states: the large transfers of the object-B task (home ->
   Up_B, Down_B -> Up_B, Down_B -> home), duration and wall time; Ruckig's jerk stays inside
   its limit, the QP's does not (it has no jerk constraint), both counted.
1b. The QP join inside the GMR tube (join='qp_tube') against Ruckig over the same windows of
   the real GMR junction Down_B -> Up_B: duration ratio, wall time, limit violations and
   replaced samples outside the tube counted (targets: 0 violations, 0 outside for the QP).
2. Retiming along a path (skillblend_blend.retime: jerk-constrained path speed by sequential
   LPs, post-check) against toppra alone (TOPP-RA, jerk unbounded) on the same path and limits
   (each skill's own peak |q̈| and its 50 Hz peak jerk capped at RETIME_JERK, as the sequencer
   retimes it): duration ratio and limit violations counted (targets: 0 for ours, against v, a
   and a jerk bound of the limit or the skill's own at taught timing, whichever is higher;
   toppra alone is counted for v, a only). A jerk limit costs time: ours is the longer one.
3. The object-B sequence home -> Up_B (dwell 1, close) -> Down_B -> Up_B (dwell 1, open) ->
   Down_B -> home, skills learned from the real recordings through the lfd core (trim_idle),
   DMP-only, GMR-only and mixed, side by side with plain concatenation (jerk-limited
   rest-to-rest moves under the same v, a, j), at default options, 50 Hz finite differences.
   Targets: peak |q̈| <= 1.8 rad/s^2, RMS ||jerk|| <= 3.2 rad/s^3, duration <= plain; with
   retime_skills (each skill along its path, each free-space join where it makes the plan
   shortest within the corner tolerance) the whole plan, dwells included, >= 25 % shorter than
   at taught timing at the same smoothness targets (and each skill on its own: section 2,
   ret/taught). Each skill's own figures are printed too (their smoothness is the learning's).
4. Service latency of the same sequence through real lfd and blend node processes (one run
   of each node, servers waited for before the first call). Target: median <= 0.5 s.
Usage: tools/env.sh python bench/bench_blend.py
"""
import dataclasses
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

from skillblend_blend import jerk_limited, qp_transition, retime  # noqa: E402
from skillblend_blend.metrics import SMOOTHNESS_RATE, compute_metrics  # noqa: E402
from skillblend_blend.sequencer import SequenceOptions, SkillTrajectory, retime_limits, sequence  # noqa: E402
from skillblend_blend.time_parameterization import Limits  # noqa: E402
from skillblend_driver import ur5e  # noqa: E402

warnings.filterwarnings('ignore')
DT = 0.002
TASK = [('Up_B', 1.0, 'close'), ('Down_B', 0.0, ''), ('Up_B', 1.0, 'open'), ('Down_B', 0.0, '')]
PLANS = {'dmp': ('dmp',) * 4, 'gmr': ('gmr',) * 4, 'mixed': ('dmp', 'gmr', 'gmr', 'dmp')}
TARGET_PEAK, TARGET_RMS_JERK, TARGET_RETIME = 1.8, 3.2, 0.75
#: toppra's grid [s of taught time]: 50 points per taught second
TOPPRA_GRID_DT = 0.02


def best_of(fn, n=3):
    times, out = [], None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def m50(t, q):
    return compute_metrics(t, q, rate=SMOOTHNESS_RATE)


def violations(q, dt, limits, jerk=True):
    """Samples beyond v, a (and j) limits, finite differences at dt (relative slack 1e-6)."""
    v = np.diff(q, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    n = int((np.abs(v) > limits.velocity * (1 + 1e-6)).sum() + (np.abs(a) > limits.acceleration * (1 + 1e-6)).sum())
    if jerk:
        n += int((np.abs(np.diff(a, axis=0) / dt) > limits.jerk * (1 + 1e-6)).sum())
    return n


def learn_skills():
    """Up_B and Down_B by DMP and GMR from the real recordings, through the lfd core (trim_idle)."""
    from skillblend_lfd.bag_io import Demo
    from skillblend_lfd.importer import load_recording
    from skillblend_lfd.learn import LearnOptions, learn

    skills = {}
    for name in ('Up_B', 'Down_B'):
        demos = []
        for folder in sorted((ros_testing.SHARED_DEMOS / name).iterdir()):
            if folder.is_dir():
                t, q, pos, quat, _, _ = load_recording(folder)
                demos.append(Demo(t, q, tuple(ur5e.JOINT_NAMES), t, pos, quat, skill=name, demo_id=folder.name,
                                  path=str(folder)))
        for method in ('dmp', 'gmr'):
            g = learn(demos, LearnOptions(method=method, trim_idle=True)).model.generate(dt=DT)
            skills[name, method] = SkillTrajectory(g.t, g.q, g.cov, name, method)
    return skills


def task_steps(skills, methods):
    steps = []
    for (name, dwell, gripper), method in zip(TASK, methods):
        s = skills[name, method]
        steps.append(SkillTrajectory(s.t, s.q, s.covariance, name, method, dwell, gripper))
    return steps


def bench_transfers(skills):
    print('\n--- 1. Jerk-limited transfers: Ruckig vs the QP transition (jerk objective), same boundary states')
    limits = Limits.ur5e()
    ends = {k: (jerk_limited.boundary_state(s.q, DT, 'start'), jerk_limited.boundary_state(s.q, DT, 'end'))
            for k, s in skills.items()}
    rest = (ur5e.HOME, np.zeros(6), np.zeros(6))
    cases = [('home -> Up_B (gmr)', rest, ends['Up_B', 'gmr'][0]),
             ('Down_B (dmp) -> Up_B (dmp)', ends['Down_B', 'dmp'][1], ends['Up_B', 'dmp'][0]),
             ('Down_B (gmr) -> Up_B (gmr)', ends['Down_B', 'gmr'][1], ends['Up_B', 'gmr'][0]),
             ('Down_B (gmr) -> home', ends['Down_B', 'gmr'][1], rest)]
    print(f'{"transfer":28s} {"T ruckig":>8s} {"T qp":>7s} {"qp/ruck":>7s} {"ms ruck":>8s} {"ms qp":>8s} '
          f'{"qp/ruck":>8s} {"viol ruck":>9s} {"viol qp":>8s}')
    for label, a, b in cases:
        wr, mv = best_of(lambda a=a, b=b: jerk_limited.move(*a, *b, limits, DT))
        wc, _ = best_of(lambda a=a, b=b: jerk_limited.plan(*a, *b, limits, DT))
        try:
            wq, tr = best_of(lambda a=a, b=b: qp_transition.solve_transition(a[0], a[1], b[0], b[1], limits, DT,
                                                                             objective='jerk'), 1)
            tq, vq = tr.t[-1], violations(tr.q, DT, limits)
        except qp_transition.TransitionError as exc:
            wq, tq, vq = float('nan'), float('nan'), f'({exc})'[:20]
        print(f'{label:28s} {mv.duration:8.3f} {tq:7.3f} {tq / mv.duration:7.3f} {wr * 1e3:8.2f} {wq * 1e3:8.1f} '
              f'{wq / wr:8.0f} {violations(mv.q, DT, jerk_limited.boundary_limits(limits, a, b)):9d} {vq!s:>8s}   '
              f'(Ruckig calculation alone {wc * 1e3:.3f} ms)')
    print('(the QP bounds v and a only: shorter where it may jerk, its violations are jerk samples; each move is '
          'checked against the limits raised to its boundary states, as jerk_limited.plan does)')


def bench_tube(skills):
    print('\n--- 1b. The QP join inside the GMR tube vs Ruckig over the same windows (Down_B gmr -> Up_B gmr)')
    from scipy.stats import chi2

    from skillblend_blend import qp_tube
    limits = Limits.ur5e()
    a, b = skills['Down_B', 'gmr'], skills['Up_B', 'gmr']
    r2 = chi2.ppf(0.95, 6)
    print(f'{"window":>6s} {"T ruckig":>8s} {"T tube":>7s} {"tube/ruck":>9s} {"ms ruck":>8s} {"ms tube":>8s} '
          f'{"viol ruck":>9s} {"viol tube":>9s} {"out of tube: ruck":>17s} {"tube":>5s}')
    for w in (0, 50, 150):
        sa = jerk_limited.boundary_state(a.q[:len(a.q) - w], DT, 'end')
        sb = jerk_limited.boundary_state(b.q[w:], DT, 'start')
        wa, wb = a.q[len(a.q) - w - 1:], b.q[:w + 1]
        ca, cb = a.covariance[len(a.q) - w - 1:], b.covariance[:w + 1]
        wr, mv = best_of(lambda sa=sa, sb=sb: jerk_limited.move(*sa, *sb, limits, DT))
        wt, tj = best_of(lambda sa=sa, sb=sb, wa=wa, wb=wb, ca=ca, cb=cb: qp_tube.solve(
            sa, sb, wa, wb, limits, DT, ca, cb, first_duration=None), 1)
        lim = jerk_limited.boundary_limits(limits, sa, sb)

        def outside(q, w=w, wa=wa, wb=wb, ca=ca, cb=cb):
            n = 0
            for part, mu, cov in ((q[:len(wa)], wa, ca), (q[len(q) - len(wb):], wb, cb)):
                d = part - mu
                n += int((np.einsum('ki,kij,kj->k', d, np.linalg.inv(cov), d) > r2 * (1 + 1e-6)).sum())
            return n if w else 0
        print(f'{w:6d} {mv.duration:8.3f} {tj.duration:7.3f} {tj.duration / mv.duration:9.3f} {wr * 1e3:8.2f} '
              f'{wt * 1e3:8.0f} {violations(mv.q, DT, lim):9d} {violations(tj.q, DT, lim):9d} '
              f'{outside(mv.q):17d} {outside(tj.q):5d}')
    print('(window: replaced samples each side; out of tube: replaced samples outside the chi2_6(0.95) ellipsoid '
          'of their GMR sample; Ruckig is time-optimal without a path constraint)')


def bench_retime(skills):
    import toppra
    import toppra.algorithm
    import toppra.constraint

    print('\n--- 2. Retiming along the same path: retime (jerk-limited LP) vs toppra alone (jerk unbounded)')
    toppra.setup_logging('WARNING')
    limits = Limits.ur5e()
    s = np.linspace(0, 1, 4001)[:, None]
    x = s - np.sin(2 * np.pi * s) / (2 * np.pi)
    paths = {'curved path (8 s taught)': ur5e.HOME + np.hstack([0.8 * x, 0.3 * np.sin(np.pi * x), -0.5 * x ** 2,
                                                                 0.2 * x, 0 * x, 0.6 * x])}
    paths.update({f'{k[0]} {k[1]} (real)': sk.q for k, sk in skills.items()})
    print(f'{"path":26s} {"taught":>7s} {"retime":>7s} {"toppra":>7s} {"ret/toppra":>10s} {"ret/taught":>10s} '
          f'{"viol ret":>8s} {"viol toppra (v,a)":>17s}')
    for label, q in paths.items():
        taught = (len(q) - 1) * DT
        # the limits the sequencer retimes this skill under: its own peak |qdd| and jerk
        limits = retime_limits(q, DT, Limits.ur5e(), SequenceOptions())
        # toppra's reference on the same geometric path, parameterised by arc length
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        keep = np.concatenate([[True], np.diff(arc) > 1e-9])
        spline = toppra.SplineInterpolator(arc[keep], q[keep])
        grid = np.linspace(0, arc[keep][-1], max(int(np.ceil(taught / TOPPRA_GRID_DT)), 3) + 1)
        inst = toppra.algorithm.TOPPRA(
            [toppra.constraint.JointVelocityConstraint(np.stack([-limits.velocity, limits.velocity], 1)),
             toppra.constraint.JointAccelerationConstraint(np.stack([-limits.acceleration, limits.acceleration], 1))],
            spline, gridpoints=grid, parametrizer='ParametrizeConstAccel')
        traj = inst.compute_trajectory(0, 0)
        tt = np.arange(0, traj.duration, DT)
        vt = violations(traj(tt), DT, limits, jerk=False) if traj is not None else -1
        try:
            qr, _ = retime.retime(q, DT, limits)
            tr = (len(qr) - 1) * DT
            # retime's contract: v, a limits; jerk the limit or the skill's own at taught timing
            # (toppra alone is measured against the same v, a)
            own = np.abs(np.diff(q, n=3, axis=0)).max(axis=0) / DT ** 3
            contract = dataclasses.replace(limits, jerk=np.maximum(limits.jerk, own))
            target = '' if label.startswith('curved') else f'  ({"ok" if tr / taught <= TARGET_RETIME else "MISSED"})'
            print(f'{label:26s} {taught:7.3f} {tr:7.3f} {traj.duration:7.3f} {tr / traj.duration:10.3f} '
                  f'{tr / taught:10.3f} {violations(qr, DT, contract):8d} {vt:17d}{target}')
        except retime.RetimeError as exc:
            print(f'{label:26s} {taught:7.3f} {"-":>7s} {traj.duration:7.3f}  not retimed: {exc}; toppra '
                  f'violations {vt}')


def bench_sequence(skills):
    print('\n--- 3. Object-B sequence, default options (jerk-limited joins), 50 Hz finite differences')
    limits = Limits.ur5e()
    print(f'limits: v {limits.velocity[0]:.2f} rad/s, a {limits.acceleration[0]:.2f} rad/s^2, '
          f'j {limits.jerk[0]:.2f} rad/s^3')
    print('skills on their own, taught timing:')
    for (name, method), s in skills.items():
        m = m50(s.t, s.q)
        print(f'  {name:7s} {method:4s} T {m.duration:5.2f} s  peak |qdd| {m.peak_acceleration.max():5.2f}  '
              f'RMS jerk {m.rms_jerk:6.2f}')
    print(f'{"plan":6s} {"":9s} {"T [s]":>7s} {"peak|qdd|":>9s} {"RMS jerk":>8s} {"max dv":>7s} {"T/plain":>7s} '
          f'{"core s":>6s}  targets')
    for plan, methods in PLANS.items():
        steps = task_steps(skills, methods)
        wall, r = best_of(lambda steps=steps: sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(), DT))
        b, p = m50(r.t, r.q), m50(r.plain_t, r.plain_q)
        rows = [('blended', b), ('plain', p)]
        try:
            rt = sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(retime_skills=True), DT)
            rows.append(('retimed', m50(rt.t, rt.q)))
        except ValueError as exc:
            print(f'{plan:6s} retimed: {exc}')
        for label, m in rows:
            ok = ''
            if label != 'plain':
                ok = ', '.join([f'peak {"ok" if m.peak_acceleration.max() <= TARGET_PEAK else "MISSED"}',
                                f'jerk {"ok" if m.rms_jerk <= TARGET_RMS_JERK else "MISSED"}',
                                f'T {"ok" if m.duration <= p.duration else "MISSED"}'])
            if label == 'retimed':
                ratio = m.duration / b.duration
                ok += f', vs taught {ratio:.3f} {"ok" if ratio <= TARGET_RETIME else "MISSED"} (<= {TARGET_RETIME})'
            core = wall if label == 'blended' else 0.0
            print(f'{plan:6s} {label:9s} {m.duration:7.2f} {m.peak_acceleration.max():9.2f} {m.rms_jerk:8.2f} '
                  f'{m.max_velocity_jump:7.3f} {m.duration / p.duration:7.3f} {core:6.3f}  {ok}')
        # where the roughness is: RMS jerk of the skill pieces vs the joins, in the blended plan
        marks = np.zeros(len(r.t), bool)
        for j, t0 in zip(r.junctions, r.junction_times):
            i0 = int(round(t0 / DT))
            marks[i0:i0 + int(round(j.duration / DT)) + 1] = True
        jt = np.diff(r.q[::10], n=3, axis=0) / 0.02 ** 3
        in_join = marks[::10][1:-2]
        print(f'{plan:6s} RMS jerk in the joins {rms_norm(jt[in_join]):.2f}, in the skills and holds '
              f'{rms_norm(jt[~in_join]):.2f} rad/s^3 ({in_join.mean():.0%} of the time in joins)')
    print('jerk_scale sweep (T blended / T plain, RMS jerk, peak |qdd|):')
    for js in (0.02, 0.03, 0.04, 0.06):
        cells = []
        for plan, methods in PLANS.items():
            r = sequence(task_steps(skills, methods), ur5e.HOME, ur5e.HOME, SequenceOptions(jerk_scale=js), DT)
            m, p = m50(r.t, r.q), m50(r.plain_t, r.plain_q)
            cells.append(f'{plan} {m.duration / p.duration:.3f}, {m.rms_jerk:.2f}, {m.peak_acceleration.max():.2f}')
        print(f'  j {js * ur5e.JERK_LIMITS[0]:.2f} rad/s^3: ' + ' | '.join(cells))


def rms_norm(x):
    """RMS over samples of the row norm, 0 for no rows."""
    return float(np.sqrt(np.mean(np.sum(x ** 2, axis=1)))) if len(x) else 0.0


def bench_service():
    print('\n--- 4. Service latency, object-B sequence (real lfd + blend processes)')
    import rclpy

    from skillblend_msgs.msg import BlendOptions, SkillStep
    from skillblend_msgs.srv import LearnSkill, SequenceSkills

    demos = ros_testing.SHARED_DEMOS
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
        def call(client, req, timeout=300):
            ros_testing.wait_for_service(node, client, timeout=120)
            fut = client.call_async(req)
            rclpy.spin_until_future_complete(node, fut, timeout_sec=timeout)
            if fut.result() is None:
                raise RuntimeError(f'{client.srv_name} did not answer within {timeout} s')
            return fut.result()

        learn = node.create_client(LearnSkill, '/lfd/learn_skill')
        seq = node.create_client(SequenceSkills, '/blend/sequence_skills')
        for skill in ('Up_B', 'Down_B'):
            for method in ('dmp', 'gmr'):
                r = call(learn, LearnSkill.Request(skill=skill, method=method, demos=[skill], trim_idle=True))
                assert r.success, r.message
        full = BlendOptions(parabolic_blend=True, gmr_tolerance=True, qp_transition=True, time_parameterize=True)
        for plan, methods in PLANS.items():
            steps = [SkillStep(skill=s, method=m, dwell=d, gripper=g) for (s, d, g), m in zip(TASK, methods)]
            req = SequenceSkills.Request(steps=steps, start_configuration=ur5e.HOME.tolist(),
                                         end_configuration=ur5e.HOME.tolist(), options=full)
            times = []
            for _ in range(5):
                t0 = time.perf_counter()
                res = call(seq, req)
                times.append(time.perf_counter() - t0)
                assert res.success, res.message
            med = float(np.median(times))
            print(f'{plan:6s}: plan {res.metrics.duration:.2f} s, {len(res.trajectory.points)} points; latency best '
                  f'{min(times):.3f} s, median {med:.3f} s, median/target 0.5 s {med / 0.5:.2f} '
                  f'({"met" if med <= 0.5 else "NOT met"})')
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        print(f'lfd exit {lfd.stop()}, blend exit {blend.stop()}')
        # the node's own breakdown of each plan's last call (5 calls per plan, in PLANS order)
        lines = [line.split(']: ')[-1] for line in blend.output().splitlines() if 'generate call' in line]
        for plan, line in zip(PLANS, lines[4::5]):
            print(f'  blend node, {plan}: {line}')


if __name__ == '__main__':
    if not (ros_testing.SHARED_DEMOS / 'Up_B').is_dir():
        sys.exit(f'real demos not found at {ros_testing.SHARED_DEMOS}')
    t0 = time.perf_counter()
    learned = learn_skills()
    print(f'learned Up_B and Down_B by DMP and GMR through the lfd core in {time.perf_counter() - t0:.1f} s')
    bench_transfers(learned)
    bench_tube(learned)
    bench_retime(learned)
    bench_sequence(learned)
    bench_service()
