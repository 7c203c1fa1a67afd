"""GMR-tolerance gap closing: bend a GMR skill's end (or start) toward its neighbour, inside Σ(t).

GMR gives at every sample the conditional covariance Σ(t) of the demonstrations around the
mean. To close a gap d = target - q[end], the last ``window`` samples move by

    delta_k = alpha * w_k * d,      w_k = smoothstep (quintic, 0 -> 1 toward the junction)

i.e. each sample moves along the one direction d. Along a fixed direction the whitened offset
sqrt(delta^T Σ^-1 delta) of a Gaussian is a standard normal, so the offset is inside the
demonstrations' ``confidence`` band (two-sided) when delta^T Σ^-1 delta <= c = χ²_1(confidence)
(:func:`tube_bound`: 3.84 for 95 %, i.e. 1.96 σ along d; χ² with 6 dof, 12.6 = 3.55 σ, would be
the bound for an offset in an arbitrary direction of all six joints). alpha is the largest in
[0, 1] that keeps every moved sample inside: alpha = min(1, min_k sqrt(c / (w_k^2 d^T Σ_k^-1 d))). Because
w has zero first and second derivatives at both ends of the window, the moved part joins the
untouched rest smoothly and the junction velocity is unchanged. Samples outside the window are
not touched (bit-identical), and the residual gap is (1 - alpha) |d| <= |d|: never wider.
"""
import dataclasses

import numpy as np
from scipy.stats import chi2


@dataclasses.dataclass
class GapClosing:
    """Result of :func:`close_gap`.

    Attributes
    ----------
    q : ndarray, shape (n, dof)
        The skill with its junction window moved [rad].
    alpha : float
        Fraction of the gap closed, 0..1.
    gap_before, gap_after : float
        Euclidean joint-space gap to the target before and after [rad].
    window : int
        Samples moved.
    """

    q: np.ndarray
    alpha: float
    gap_before: float
    gap_after: float
    window: int


def tube_bound(confidence):
    """Squared Mahalanobis bound of an offset along one direction: χ²_1(confidence) [1].

    Parameters
    ----------
    confidence : float
        In (0, 1), e.g. 0.95 -> 3.841 (1.96 σ along the direction).
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError('confidence must be in (0, 1)')
    return float(chi2.ppf(confidence, 1))


def inside_tube(offset, covariance, confidence):
    """True when ``offset`` (dof,) [rad] from the mean is inside the band of :func:`tube_bound`.

    Parameters
    ----------
    offset : ndarray, shape (dof,)
        [rad]
    covariance : ndarray, shape (dof, dof)
        Σ at that sample [rad^2].
    confidence : float
    """
    m2 = float(offset @ np.linalg.solve(covariance, offset))
    return m2 <= tube_bound(confidence) * (1 + 1e-9)


def smoothstep(x):
    """Quintic 0 -> 1 on [0, 1] with zero first and second derivatives at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x ** 3 * (10 - 15 * x + 6 * x ** 2)


def close_gap(q, covariance, target, at='end', window=100, confidence=0.95, dt=None, velocity_limit=None,
              acceleration_limit=None):
    """Move the ``window`` samples at one end of a GMR skill toward ``target`` inside its tube.

    Parameters
    ----------
    q : array_like, shape (n, dof)
        GMR mean trajectory [rad].
    covariance : array_like, shape (n, dof, dof)
        Σ(t) at each sample [rad^2], symmetric positive definite.
    target : array_like, shape (dof,)
        Configuration the end should approach (the neighbour's start or end) [rad].
    at : {'end', 'start'}
        Which end of the skill meets the neighbour.
    window : int
        Samples that may move (shortened to the skill's length).
    confidence : float
        Probability of the band each moved sample stays in along d (:func:`tube_bound`).
    dt : float, optional
        Sample period [s]; with the limits below, alpha is also lowered (bisection) until the
        moved window's finite-difference velocity/acceleration stay inside them (or what the
        skill itself already had there, if it was above).
    velocity_limit, acceleration_limit : ndarray, shape (dof,), optional
        [rad/s], [rad/s^2].

    Returns
    -------
    GapClosing
    """
    q = np.asarray(q, dtype=float)
    cov = np.asarray(covariance, dtype=float)
    target = np.asarray(target, dtype=float)
    n, dof = q.shape
    if cov.shape != (n, dof, dof):
        raise ValueError(f'covariance must have shape {(n, dof, dof)}, got {cov.shape}')
    if at not in ('end', 'start'):
        raise ValueError("at must be 'end' or 'start'")
    if not (0.0 < confidence < 1.0):
        raise ValueError('confidence must be in (0, 1)')
    out = q.copy()
    end = -1 if at == 'end' else 0
    d = target - q[end]
    gap = float(np.linalg.norm(d))
    w_len = int(min(max(window, 1), n))
    if gap == 0.0:
        return GapClosing(out, 1.0, 0.0, 0.0, w_len)
    # w: 0 at the far end of the window, 1 at the junction sample.
    w = smoothstep(np.arange(1, w_len + 1) / w_len)
    idx = np.arange(n - w_len, n) if at == 'end' else np.arange(w_len - 1, -1, -1)
    sigma = cov[idx]
    m2 = np.einsum('i,kij,j->k', d, np.linalg.inv(sigma), d)  # d^T Σ_k^-1 d
    bound = tube_bound(confidence)
    with np.errstate(divide='ignore'):
        limits = np.where(w * np.sqrt(m2) > 0, np.sqrt(bound / (w ** 2 * m2)), np.inf)
    alpha = float(min(1.0, limits.min()))
    if dt is not None and (velocity_limit is not None or acceleration_limit is not None):
        alpha = _limit_alpha(q, idx, w, d, alpha, dt, velocity_limit, acceleration_limit)
    out[idx] = q[idx] + alpha * w[:, None] * d
    return GapClosing(out, alpha, gap, float(np.linalg.norm(target - out[end])), w_len)


def _limit_alpha(q, idx, w, d, alpha, dt, vmax, amax):
    """Largest alpha' <= alpha keeping the moved window (and its joins) inside the limits."""
    lo_i, hi_i = max(idx.min() - 2, 0), min(idx.max() + 3, len(q))
    base = q[lo_i:hi_i]
    shift = np.zeros_like(base)
    shift[idx - lo_i] = w[:, None] * d

    def peaks(a):
        x = base + a * shift
        v = np.abs(np.diff(x, axis=0)).max(axis=0) / dt
        acc = np.abs(np.diff(x, n=2, axis=0)).max(axis=0) / dt ** 2 if len(x) > 2 else np.zeros(len(d))
        return v, acc

    v0, a0 = peaks(0.0)
    vcap = None if vmax is None else np.maximum(vmax, v0)
    acap = None if amax is None else np.maximum(amax, a0)

    def ok(a):
        v, acc = peaks(a)
        return (vcap is None or np.all(v <= vcap)) and (acap is None or np.all(acc <= acap))

    if ok(alpha):
        return alpha
    lo, hi = 0.0, alpha
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo
