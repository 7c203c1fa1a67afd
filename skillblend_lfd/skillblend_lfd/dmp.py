"""Joint-space dynamic movement primitive (Ijspeert et al. formulation).

Notation (per dimension, time t [s], temporal scale tau [s])::

    tau * dz/dt = alpha_y * (beta_y * (g - y) - z) + f(x)
    tau * dy/dt = z
    tau * dx/dt = -alpha_x * x                         (x(0) = 1)
    f(x) = sum_i w_i phi_i(x) / sum_i phi_i(x) * x * s,   phi_i = exp(-h_i (x - c_i)^2)

with the spatial scale ``s = g - y0``. A dimension whose demo has ``|g - y0|`` small (under
half its range, or under 0.05 rad/m: a joint that goes out and comes back, or barely moves)
would get a vanishing or exploding forcing term for a new goal; for those the scale is frozen to
the demo's range (``scale_mode`` False), so the shape is reproduced as demonstrated and only the
attractor moves with a new start/goal.

Rollout: x(t) is closed form, so f(t) is a known input and the (y, z) system is linear time
invariant. It is integrated exactly per sample (zero-order hold of f at the interval midpoint,
matrix exponential of the 2x2 system), with the forced part computed by ``scipy.signal.lfilter``
over all dimensions at once: no Python loop per step.

References
----------
A. J. Ijspeert, J. Nakanishi, H. Hoffmann, P. Pastor, S. Schaal, "Dynamical movement primitives:
learning attractor models for motor behaviors", Neural Computation 25(2), 2013.
"""
from dataclasses import dataclass

import numpy as np
from scipy import signal

DEFAULT_ALPHA_Y = 48.0
DEFAULT_BETA_Y = 12.0
DEFAULT_ALPHA_X = -np.log(0.01)
DEFAULT_N_BASIS = 10
#: A demo dimension uses goal scaling only if |g - y0| >= this fraction of its range ...
GOAL_SCALING_MIN_RATIO = 0.5
#: ... and |g - y0| >= this amplitude [rad] or [m]. Below it a goal shift of a few tenths would
#: multiply the forcing term many times over (measured on the real Up_B/Down_B demos: with
#: 1e-3 a 0.1 rad goal shift left 0.11 rad end error; with 0.05 the worst over all 49 demos and
#: shifts of +-0.1/0.2 rad is 0.01 rad end error and a path deviation of 1.24x the shift).
GOAL_SCALING_MIN_AMPLITUDE = 0.05


def basis_centers_widths(n_basis, alpha_x):
    """Centres c_i in phase x, equally spaced in time, and widths h_i, shapes (n_basis,)."""
    c = np.exp(-alpha_x * np.linspace(0.0, 1.0, n_basis))
    if n_basis == 1:
        return c, np.ones(1)
    d = np.diff(c)
    h = 1.0 / np.concatenate([d, d[-1:]]) ** 2
    return c, h


def forcing_features(x, centers, widths):
    """Normalised basis activations times x, shape (n, n_basis), for phases ``x`` (n,)."""
    phi = np.exp(-widths * (x[:, None] - centers) ** 2)
    return phi / np.maximum(phi.sum(axis=1, keepdims=True), 1e-300) * x[:, None]


def spatial_scale(y0, goal, demo_range):
    """Per-dimension spatial scale and whether it follows g - y0, shapes (D,).

    Parameters
    ----------
    y0, goal, demo_range : ndarray, shape (D,)
        Demo start, end and range (max - min).
    """
    amp = goal - y0
    use_goal = (np.abs(amp) >= GOAL_SCALING_MIN_RATIO * demo_range) & (np.abs(amp) >= GOAL_SCALING_MIN_AMPLITUDE)
    frozen = np.where(demo_range > 1e-9, demo_range, 1.0)
    return np.where(use_goal, amp, frozen), use_goal


@dataclass
class DMP:
    """A fitted joint DMP. Arrays: ``weights`` (n_basis, D); ``y0``, ``goal``, ``scale`` (D,)."""

    weights: np.ndarray
    y0: np.ndarray
    goal: np.ndarray
    scale: np.ndarray
    scale_mode: np.ndarray
    tau: float
    dt: float
    alpha_y: float = DEFAULT_ALPHA_Y
    beta_y: float = DEFAULT_BETA_Y
    alpha_x: float = DEFAULT_ALPHA_X

    @property
    def n_dims(self):
        return self.weights.shape[1]

    @property
    def n_basis(self):
        return self.weights.shape[0]

    def to_arrays(self):
        """Dict of plain ndarrays (for npz storage)."""
        return {
            'weights': self.weights, 'y0': self.y0, 'goal': self.goal, 'scale': self.scale,
            'scale_mode': self.scale_mode.astype(bool),
            'params': np.array([self.tau, self.dt, self.alpha_y, self.beta_y, self.alpha_x]),
        }

    @classmethod
    def from_arrays(cls, a):
        """Inverse of :meth:`to_arrays`; raises ValueError on wrong shapes, dtypes or non-finite values."""
        w = _check(a, 'weights', 2)
        D = w.shape[1]
        vec = {k: _check(a, k, 1, (D,)) for k in ('y0', 'goal', 'scale')}
        mode = np.asarray(a['scale_mode'])
        if mode.shape != (D,) or mode.dtype != bool:
            raise ValueError(f'scale_mode must be bool of shape ({D},), got {mode.dtype} {mode.shape}')
        p = _check(a, 'params', 1, (5,))
        if p[0] <= 0 or p[1] <= 0:
            raise ValueError('tau and dt must be positive')
        return cls(w, vec['y0'], vec['goal'], vec['scale'], mode, float(p[0]), float(p[1]),
                   float(p[2]), float(p[3]), float(p[4]))

    def rollout(self, start=None, goal=None, duration=None, dt=None, start_velocity=None):
        """Generate a trajectory.

        Parameters
        ----------
        start, goal : array_like, shape (D,), optional
            New start and goal; default as demonstrated.
        duration : float, optional
            New duration tau [s]; default as demonstrated.
        dt : float, optional
            Sample period [s]; default the demo's.
        start_velocity : array_like, shape (D,), optional
            Initial velocity [unit/s]; default zero (start at rest).

        Returns
        -------
        t : ndarray, shape (n,)
        y, yd, ydd : ndarray, shape (n, D)
            Position, velocity [unit/s] and acceleration [unit/s^2]; t[-1] == duration.
        """
        y0 = self.y0 if start is None else np.asarray(start, dtype=float)
        g = self.goal if goal is None else np.asarray(goal, dtype=float)
        tau = self.tau if duration is None else float(duration)
        dt = self.dt if dt is None else float(dt)
        v0 = np.zeros(self.n_dims) if start_velocity is None else np.asarray(start_velocity, dtype=float)
        if y0.shape != (self.n_dims,) or g.shape != (self.n_dims,):
            raise ValueError(f'start and goal need {self.n_dims} values')
        if not (tau > 0 and dt > 0):
            raise ValueError('duration and dt must be positive')
        n = max(int(round(tau / dt)), 1) + 1
        t = np.linspace(0.0, tau, n)
        h = t[1] - t[0]
        scale = np.where(self.scale_mode, g - y0, self.scale)
        centers, widths = basis_centers_widths(self.n_basis, self.alpha_x)

        def forcing(tt):
            return forcing_features(np.exp(-self.alpha_x * tt / tau), centers, widths) @ self.weights * scale

        # Error e = y - g obeys  e'' + c e' + k e = f / tau^2  (LTI, f a known input).
        k = self.alpha_y * self.beta_y / tau ** 2
        c = self.alpha_y / tau
        A = np.array([[0.0, 1.0], [-k, -c]])
        E0, E1 = _expm2_coefficients(A, t)   # expm(A t) = E0 I + E1 A
        e0, de0 = y0 - g, v0
        e_free = (E0 + E1 * A[0, 0])[:, None] * e0 + (E1 * A[0, 1])[:, None] * de0
        de_free = (E1 * A[1, 0])[:, None] * e0 + (E0 + E1 * A[1, 1])[:, None] * de0
        # Exact ZOH discretisation; input held at the midpoint value (second-order accurate).
        Ad, Bd, *_ = signal.cont2discrete((A, np.array([[0.0], [1.0]]), np.eye(2), np.zeros((2, 1))), h)
        # u[j] acts on the interval (t_j, t_j+1); the filter output j is the state at t_j.
        u = forcing(t + 0.5 * h) / tau ** 2
        forced = []
        for row in (0, 1):
            num, den = signal.ss2tf(Ad, Bd, np.eye(2)[row:row + 1], np.zeros((1, 1)))
            forced.append(signal.lfilter(num[0], den, u, axis=0))
        e = e_free + forced[0]
        de = de_free + forced[1]
        dde = forcing(t) / tau ** 2 - k * e - c * de
        return t, e + g, de, dde


def fit_dmp(t, y, n_basis=DEFAULT_N_BASIS, alpha_y=DEFAULT_ALPHA_Y, beta_y=DEFAULT_BETA_Y,
            alpha_x=DEFAULT_ALPHA_X, regularization=1e-9):
    """Least-squares DMP weights from one demonstration.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s], increasing, uniformly spaced.
    y : ndarray, shape (n, D)
        Demonstrated positions.
    n_basis : int
        Number of basis functions N.

    Returns
    -------
    DMP
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or t.shape != (y.shape[0],):
        raise ValueError(f'expected t (n,) and y (n, D), got {t.shape} and {y.shape}')
    if y.shape[0] < max(3, n_basis):
        raise ValueError(f'a demo with {y.shape[0]} samples is too short for {n_basis} basis functions')
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(t))):
        raise ValueError('demo contains NaN or inf')
    if n_basis < 1:
        raise ValueError('n_basis must be >= 1')
    dt = float(np.mean(np.diff(t)))
    if dt <= 0:
        raise ValueError('demo times must increase')
    tau = float(t[-1] - t[0])
    yd = np.gradient(y, dt, axis=0)
    ydd = np.gradient(yd, dt, axis=0)
    y0, g = y[0].copy(), y[-1].copy()
    scale, mode = spatial_scale(y0, g, np.ptp(y, axis=0))
    f_target = tau ** 2 * ydd - alpha_y * (beta_y * (g - y) - tau * yd)
    centers, widths = basis_centers_widths(n_basis, alpha_x)
    F = forcing_features(np.exp(-alpha_x * (t - t[0]) / tau), centers, widths)
    # One ridge-regularised normal-equation solve for all dimensions.
    G = F.T @ F
    G[np.diag_indices_from(G)] += regularization * np.trace(G) / n_basis
    weights = np.linalg.solve(G, F.T @ (f_target / scale))
    return DMP(weights, y0, g, scale, mode, tau, dt, alpha_y, beta_y, alpha_x)


def _expm2_coefficients(A, t):
    """Coefficients with expm(A t) = E0(t) I + E1(t) A for a real 2x2 ``A`` (Putzer), shapes (n,)."""
    tr, det = np.trace(A), np.linalg.det(A)
    disc = tr * tr / 4.0 - det
    lam = tr / 2.0
    if abs(disc) < 1e-12 * max(1.0, tr * tr):
        ex = np.exp(lam * t)
        return ex * (1.0 - lam * t), ex * t
    s = np.sqrt(complex(disc))
    l1, l2 = lam + s, lam - s
    e1, e2 = np.exp(l1 * t), np.exp(l2 * t)
    E1 = (e1 - e2) / (l1 - l2)
    E0 = (l1 * e2 - l2 * e1) / (l1 - l2)
    return E0.real, E1.real


def _check(a, key, ndim, shape=None):
    if key not in a:
        raise ValueError(f'missing array {key!r}')
    v = np.asarray(a[key])
    if v.dtype.kind != 'f' or v.ndim != ndim or (shape is not None and v.shape != shape):
        raise ValueError(f'array {key!r} has dtype {v.dtype} shape {v.shape}, expected float {shape or ndim}')
    if not np.all(np.isfinite(v)):
        raise ValueError(f'array {key!r} contains NaN or inf')
    return v.astype(float)
