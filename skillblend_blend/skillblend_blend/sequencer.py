"""Sequence generated skills into one trajectory (ROS-free orchestration).

Pieces in order: start configuration (at rest) -> skill 1 -> ... -> skill n -> end configuration
(at rest, optional). A step with a dwell or a gripper event ends at rest: the skill's tail is
brought to a stop at its last configuration (QP transition), held for the dwell, and the event
time is reported so the executor can pause there.

Each junction (piece A -> piece B) is closed, in order, by:
1. ``gmr_tolerance``: a GMR side bends toward the other inside its Σ(t) tube (gap never wider);
2. ``parabolic_blend``: an LSPB replacing ``blend_window`` samples each side, when the remaining
   gap is at most ``lspb_max_gap``;
3. ``qp_transition``: a minimum-acceleration QP from A's end (position, velocity) to B's start;
4. otherwise the plain rest-to-rest trapezoidal move (as the baseline does).
With ``time_parameterize`` the blends and transfers are as short as the limits allow; without
it they take at least as long as the baseline's trapezoidal move over the same gap.

The plain concatenation baseline: the skills as generated, joined by rest-to-rest
trapezoidal straight-line moves under the same limits (a velocity jump wherever a skill does
not start or end at rest), dwell holds and events at the same places.
"""
import dataclasses

import numpy as np

from skillblend_blend import gmr_tolerance, lspb, qp_transition
from skillblend_blend.time_parameterization import Limits, trapezoid_move

DEFAULT_BLEND_WINDOW = 20
#: How far (x blend_window) a stop or start blend at a moving skill end may grow: stopping from
#: |v| inside the LSPB's window takes about 4 |v| / a, e.g. 0.57 s (285 samples) from 0.6 rad/s
#: at the default 4.2 rad/s^2.
REST_BLEND_WINDOW_FACTOR = 32
GRIPPER_EVENTS = ('open', 'close')


class SequenceError(ValueError):
    """Bad input or a junction that cannot be closed inside the limits."""


@dataclasses.dataclass
class SkillTrajectory:
    """One generated step.

    Attributes
    ----------
    t : ndarray, shape (n,)
        [s], increasing.
    q : ndarray, shape (n, 6)
        [rad]
    covariance : ndarray, shape (n, 6, 6), optional
        GMR Σ(t) [rad^2]; None for DMP.
    name, method : str
    dwell : float
        Hold after the step [s].
    gripper : str
        '', 'open' or 'close' after the step.
    """

    t: np.ndarray
    q: np.ndarray
    covariance: np.ndarray | None = None
    name: str = ''
    method: str = ''
    dwell: float = 0.0
    gripper: str = ''


@dataclasses.dataclass
class SequenceOptions:
    """skillblend_msgs/msg/BlendOptions as a dataclass (0 = default for the numbers).

    All four method flags false means no joining method: every junction is the plain rest-to-rest
    move, i.e. the result equals the plain concatenation (the study's "no blend" case).
    """

    parabolic_blend: bool = True
    blend_window: int = 0
    gmr_tolerance: bool = True
    qp_transition: bool = True
    time_parameterize: bool = True
    velocity_scale: float = 0.0
    acceleration_scale: float = 0.0
    lspb_max_gap: float = 0.15
    gmr_window: int = 150
    gmr_confidence: float = 0.95
    qp_solver: str = 'clarabel'
    qp_knot_dt: float = 0.02

    def resolved(self):
        """Copy with defaults filled in and values validated (raises SequenceError)."""
        out = dataclasses.replace(self)
        if out.blend_window < 0:
            raise SequenceError(f'blend_window must be >= 0 (0 = default {DEFAULT_BLEND_WINDOW})')
        out.blend_window = out.blend_window or DEFAULT_BLEND_WINDOW
        try:
            Limits.ur5e(out.velocity_scale, out.acceleration_scale)
        except ValueError as exc:
            raise SequenceError(str(exc)) from exc
        return out


@dataclasses.dataclass
class Junction:
    """How one junction was closed.

    Attributes
    ----------
    index : int
        Junction number (0 = start configuration -> first skill).
    before, after : str
        Names of the pieces.
    gap : float
        max |joint| gap at the junction as generated [rad].
    residual : float
        max |joint| gap left after GMR-tolerance closing (what the blend/transfer bridged) [rad].
    method : str
        'lspb', 'qp_transition', 'trapezoid' or 'none', prefixed 'gmr_tolerance+' when it moved samples.
    duration : float
        Time of the bridging part [s] (blend or transfer, excluding kept skill samples).
    detail : str
    """

    index: int
    before: str
    after: str
    gap: float
    residual: float
    method: str
    duration: float
    detail: str = ''


@dataclasses.dataclass
class GripperEvent:
    """A gripper command at a rest point: ``index`` into the trajectory samples, time [s]."""

    index: int
    time: float
    action: str


@dataclasses.dataclass
class SequenceResult:
    """Blended and plain trajectories (uniform ``dt``), junction report and gripper events."""

    t: np.ndarray
    q: np.ndarray
    plain_t: np.ndarray
    plain_q: np.ndarray
    junctions: list
    events: list
    plain_events: list
    junction_times: list
    plain_junction_times: list
    dt: float


def sequence(skills, start, end=None, options=None, dt=0.002):
    """Join ``skills`` from ``start`` (and to ``end``) into one smooth trajectory and the baseline.

    Parameters
    ----------
    skills : list of SkillTrajectory
        Generated steps, in order.
    start : array_like, shape (6,)
        Start configuration, at rest [rad].
    end : array_like, shape (6,), optional
        End configuration, at rest [rad] (None = end at the last skill, brought to rest).
    options : SequenceOptions, optional
    dt : float
        Output sample period [s]; skills are resampled to it when their timing differs.

    Returns
    -------
    SequenceResult

    Raises
    ------
    SequenceError
        Bad input (empty, wrong sizes, NaN, out of limits, bad options) or an unclosable junction.
    """
    opts = (options or SequenceOptions()).resolved()
    limits = Limits.ur5e(opts.velocity_scale, opts.acceleration_scale)
    if not skills:
        raise SequenceError('no steps to sequence')
    if not (np.isfinite(dt) and dt > 0):
        raise SequenceError('dt must be positive')
    start = _configuration(start, 'start configuration', limits)
    end = None if end is None or len(end) == 0 else _configuration(end, 'end configuration', limits)
    pieces = [_Piece(start[None, :], 'start', rest=True)]
    for i, skill in enumerate(skills):
        q = _resample(skill, dt, i, limits)
        cov = None if skill.covariance is None else _resample_cov(skill, dt, len(q))
        if skill.gripper not in ('',) + GRIPPER_EVENTS:
            raise SequenceError(f"step {i}: gripper must be '', 'open' or 'close', not {skill.gripper!r}")
        if not (np.isfinite(skill.dwell) and skill.dwell >= 0):
            raise SequenceError(f'step {i}: dwell must be >= 0 s')
        pieces.append(_Piece(q, skill.name or f'step {i}', cov=cov))
        stop = skill.dwell > 0 or skill.gripper or (i == len(skills) - 1 and end is None)
        if stop:
            hold = max(int(round(skill.dwell / dt)), 0)
            pieces.append(_Piece(np.repeat(q[-1:], hold + 1, axis=0), f'{pieces[-1].name} rest', rest=True,
                                 event=skill.gripper))
    if end is not None:
        pieces.append(_Piece(end[None, :], 'end', rest=True))
    blended, junctions, events, jt = _join(pieces, opts, limits, dt, blended=True)
    if any((opts.parabolic_blend, opts.gmr_tolerance, opts.qp_transition, opts.time_parameterize)):
        # Against the UR5e limits themselves: skills keep their taught accelerations, which may
        # exceed the planning scales; the joins between them are planned inside the scales.
        _check_limits(blended, dt, Limits.ur5e(1.0, 1.0))
    plain, _, plain_events, pjt = _join(pieces, opts, limits, dt, blended=False)
    t = np.arange(len(blended)) * dt
    pt = np.arange(len(plain)) * dt
    return SequenceResult(t, blended, pt, plain, junctions, events, plain_events, jt, pjt, dt)


@dataclasses.dataclass
class _Piece:
    q: np.ndarray
    name: str
    rest: bool = False
    cov: np.ndarray | None = None
    event: str = ''


def _configuration(q, what, limits):
    q = np.asarray(q, dtype=float).reshape(-1)
    if q.shape != (6,):
        raise SequenceError(f'{what} must have 6 values, got {q.shape[0]}')
    if not np.all(np.isfinite(q)):
        raise SequenceError(f'{what} contains NaN or inf')
    if np.any(q < limits.lower) or np.any(q > limits.upper):
        raise SequenceError(f'{what} is outside the UR5e joint limits')
    return q


def _resample(skill, dt, i, limits):
    t = np.asarray(skill.t, dtype=float)
    q = np.asarray(skill.q, dtype=float)
    if q.ndim != 2 or q.shape[1] != 6 or len(t) != len(q) or len(q) < 2:
        raise SequenceError(f'step {i} ({skill.name}): expected at least 2 samples of 6 joints')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise SequenceError(f'step {i} ({skill.name}): trajectory contains NaN or inf')
    if np.any(np.diff(t) <= 0):
        raise SequenceError(f'step {i} ({skill.name}): times must increase')
    if np.any(q < limits.lower) or np.any(q > limits.upper):
        raise SequenceError(f'step {i} ({skill.name}): trajectory leaves the UR5e joint limits')
    if np.allclose(np.diff(t), dt, rtol=0, atol=1e-9):
        return q.copy()
    n = int(round((t[-1] - t[0]) / dt)) + 1
    tn = t[0] + np.arange(n) * dt
    return np.stack([np.interp(tn, t, q[:, j]) for j in range(6)], axis=1)


def _resample_cov(skill, dt, n):
    cov = np.asarray(skill.covariance, dtype=float)
    if cov.shape != (len(skill.t), 6, 6):
        raise SequenceError(f'{skill.name}: covariance must be n x 6 x 6')
    if len(skill.t) == n:
        return cov
    idx = np.clip(np.round(np.linspace(0, len(skill.t) - 1, n)).astype(int), 0, len(skill.t) - 1)
    return cov[idx]


def _end_velocity(q, dt, at):
    if len(q) < 2:
        return np.zeros(q.shape[1])
    return (q[-1] - q[-2]) / dt if at == 'end' else (q[1] - q[0]) / dt


def _join(pieces, opts, limits, dt, blended):
    """Concatenate pieces, closing each junction; returns (q, junctions, events, junction_times)."""
    out = pieces[0].q.copy()
    junctions, events, junction_times = [], [], []
    prev_cov = pieces[0].cov
    for k in range(1, len(pieces)):
        piece = pieces[k]
        nxt = piece.q.copy()
        gap = float(np.abs(nxt[0] - out[-1]).max())
        if blended:
            out, nxt, junction, bridge_start = _close(out, prev_cov, piece, nxt, gap, k - 1, pieces, opts, limits, dt)
            junctions.append(junction)
        else:
            if gap > 1e-12:
                _, move = trapezoid_move(out[-1], nxt[0], limits, dt)
                out = np.vstack([out, move[1:-1]])
            bridge_start = len(out)
        junction_times.append(bridge_start * dt)
        offset = len(out)
        out = np.vstack([out, nxt])
        prev_cov = piece.cov
        if piece.event:
            # the rest piece's first sample is the stop point
            events.append(GripperEvent(offset, offset * dt, piece.event))
    return out, junctions, events, junction_times


def _close(out, prev_cov, piece, nxt, gap, index, pieces, opts, limits, dt):
    before_name, after_name = pieces[index].name, piece.name
    method_prefix = ''
    detail = []
    # 1. GMR tolerance: only on skill samples, only when it helps.
    if opts.gmr_tolerance and gap > 1e-9:
        if prev_cov is not None and len(out) >= len(prev_cov) and not pieces[index].rest:
            n_skill = len(prev_cov)
            res = gmr_tolerance.close_gap(out[-n_skill:], prev_cov, nxt[0], 'end', opts.gmr_window,
                                          opts.gmr_confidence, dt, limits.velocity, limits.acceleration)
            if res.alpha > 0:
                out = np.vstack([out[:-n_skill], res.q])
                method_prefix = 'gmr_tolerance+'
                detail.append(f'{before_name} end closed {res.alpha:.0%}')
        if piece.cov is not None and not piece.rest:
            res = gmr_tolerance.close_gap(nxt, piece.cov, out[-1], 'start', opts.gmr_window, opts.gmr_confidence,
                                          dt, limits.velocity, limits.acceleration)
            if res.alpha > 0:
                nxt = res.q
                method_prefix = 'gmr_tolerance+'
                detail.append(f'{after_name} start closed {res.alpha:.0%}')
    residual = float(np.abs(nxt[0] - out[-1]).max())
    # The baseline's duration over the residual gap: the floor when not time-parameterising.
    floor = 0.0
    if not opts.time_parameterize and residual > 1e-12:
        floor = trapezoid_move(out[-1], nxt[0], limits, dt)[0][-1]
    errors = []
    if opts.parabolic_blend and residual <= opts.lspb_max_gap and not (residual <= 1e-9 and _at_rest_join(out, nxt)):
        try:
            jb = lspb.junction_blend(out, nxt, dt, opts.blend_window, limits, gap_time=floor)
            joined_before = np.vstack([out[:jb.n_keep_before], jb.blend.q[1:-1]])
            junction = Junction(index, before_name, after_name, gap, residual, method_prefix + 'lspb',
                                jb.blend.t[-1], '; '.join(detail + [f'window {jb.window}']))
            return joined_before, nxt[jb.n_skip_after:], junction, jb.n_keep_before
        except lspb.BlendError as exc:
            errors.append(f'lspb: {exc}')
    if residual <= 1e-9 and _at_rest_join(out, nxt):
        return out, nxt[1:], Junction(index, before_name, after_name, gap, residual, method_prefix + 'none', 0.0,
                                      '; '.join(detail)), len(out)
    v0, v1 = _end_velocity(out, dt, 'end'), _end_velocity(nxt, dt, 'start')
    if opts.qp_transition:
        # Like the LSPB, the transition replaces up to blend_window skill samples each side
        # (never samples of a rest piece), so it starts before the skill ends instead of after.
        wa = 0 if pieces[index].rest else min(opts.blend_window, (len(out) - 1) // 2)
        wb = 0 if piece.rest else min(opts.blend_window, (len(nxt) - 1) // 2)
        qa, qb = out[:len(out) - wa], nxt[wb:]
        try:
            tr = qp_transition.solve_transition(qa[-1], _end_velocity(qa, dt, 'end'), qb[0],
                                                _end_velocity(qb, dt, 'start'), limits, dt,
                                                knot_dt=opts.qp_knot_dt, solver=opts.qp_solver,
                                                min_duration=floor)
            junction = Junction(index, before_name, after_name, gap, residual, method_prefix + 'qp_transition',
                                tr.t[-1], '; '.join(detail + [f'window {max(wa, wb)}, {tr.attempts} solve(s), '
                                                              f'{tr.solve_time * 1e3:.1f} ms']))
            return np.vstack([qa, tr.q[1:-1]]), qb, junction, len(qa)
        except qp_transition.TransitionError as exc:
            errors.append(f'qp_transition: {exc}')
    if errors and np.abs(v0).max() + np.abs(v1).max() > 1e-6:
        raise SequenceError(f'junction {index} ({before_name} -> {after_name}) cannot be closed inside the '
                            f'limits: {"; ".join(errors)}')
    if residual <= 1e-12:
        return out, nxt[1:], Junction(index, before_name, after_name, gap, residual, 'none', 0.0), len(out)
    t_move, move = trapezoid_move(out[-1], nxt[0], limits, dt)
    if opts.parabolic_blend and np.abs(v0).max() + np.abs(v1).max() > 1e-6:
        # A rest-to-rest transfer between moving skill ends would leave a velocity jump at each
        # end. Blend (LSPB) the skill's end to rest at its own last configuration, transfer,
        # and blend from rest into the next skill: the stop and start blends never compete with
        # the transfer's acceleration (blending into the accelerating transfer cannot meet it).
        try:
            head, windows = out, []
            if np.abs(v0).max() > 1e-6:
                stop = lspb.junction_blend(out, out[-1:], dt, opts.blend_window, limits,
                                           max_window_factor=REST_BLEND_WINDOW_FACTOR)
                head = np.vstack([out[:stop.n_keep_before], stop.blend.q[1:]])
                windows.append(stop.window)
            tail = nxt
            if np.abs(v1).max() > 1e-6:
                go = lspb.junction_blend(nxt[:1], nxt, dt, opts.blend_window, limits,
                                         max_window_factor=REST_BLEND_WINDOW_FACTOR)
                tail = np.vstack([go.blend.q[:-1], nxt[go.n_skip_after:]])
                windows.append(go.window)
            t_move, move = trapezoid_move(head[-1], tail[0], limits, dt)
            junction = Junction(index, before_name, after_name, gap, residual, method_prefix + 'lspb+trapezoid',
                                t_move[-1], '; '.join(detail + errors + [f'stop/start windows {windows}']))
            keep = len(head) if np.abs(v0).max() <= 1e-6 else stop.n_keep_before
            return np.vstack([head, move[1:-1]]), tail, junction, keep
        except lspb.BlendError as exc:
            errors.append(f'lspb to and from rest: {exc}')
    junction = Junction(index, before_name, after_name, gap, residual, method_prefix + 'trapezoid', t_move[-1],
                        '; '.join(detail + errors))
    return np.vstack([out, move[1:-1]]), nxt, junction, len(out)


def _check_limits(q, dt, limits, tolerance=1.02):
    """Raise SequenceError if the blended samples leave the given velocity/acceleration limits.

    The last line of defence: a joining method that is not applicable must fail the request with a
    reason, never return a trajectory the driver would reject. ``tolerance`` allows the
    finite-difference rounding of a profile that rides exactly on a limit.
    """
    qd = np.diff(q, axis=0) / dt
    qdd = np.diff(qd, axis=0) / dt
    for name, value, limit in (('velocity', qd, limits.velocity), ('acceleration', qdd, limits.acceleration)):
        ratio = np.abs(value) / limit
        if len(ratio) and ratio.max() > tolerance:
            i, j = np.unravel_index(np.argmax(ratio), ratio.shape)
            raise SequenceError(f'the blended trajectory exceeds the UR5e {name} limit at t = {i * dt:.3f} s '
                                f'(joint {j}: {ratio.max():.2f} x the UR5e limit); enable qp_transition or '
                                f'lower the scales')


def _at_rest_join(a, b):
    """Both sides at rest at the same configuration: nothing to blend."""
    return (len(a) < 2 or np.allclose(a[-1], a[-2], atol=1e-12)) and (len(b) < 2 or np.allclose(b[0], b[1], atol=1e-12))
