"""Force/torque pipeline for hand-guiding: bias, tool gravity, low-pass, dead band + log law.

All wrenches are (6,) arrays [N, N m], force then torque, in the base frame, taken about the
flange origin: the wrench the environment (a person, the tool's weight) applies to the flange.

Order of the stages (:meth:`FtFilter.apply`):

0. A zeroing of the sensor itself (the driver's ``zero_ft_sensor`` while teaching) is followed:
   the reading then drops within one sample to about zero whatever the load, which a hand cannot
   do (:func:`sensor_was_zeroed`); the bias is taken again from that reading, so no phantom force
   equal to the resting reading remains. Only looked for when that phantom would pass the dead
   band (a resting reading beyond it): a simulated hand may step its force, but then the bias is
   small and left alone.

1. ``w1 = raw - bias - gravity(pose)``. ``bias`` is set on enable (:meth:`FtFilter.zero`) so that
   the compensated reading is zero at the enable pose; ``gravity`` is the tool's weight
   ``m g`` at its centre of gravity ``c`` (flange frame): force ``(0, 0, -m g)`` and torque
   ``(R c) x force``, which changes with the flange orientation ``R``.
2. Optional first-order low-pass, ``y += α (w1 - y)`` with ``α = dt / (τ + dt)``,
   ``τ = 1 / (2π f_c)``; ``f_c = 0`` turns it off.
3. Dead band and log law, per component (the reference study's filter, written here as):
   ``y = 0`` if ``|x| <= d``, else ``y = sign(x) · k · ln(1 + (|x| - d) / s)``.
   With ``k = s`` the slope at the band edge is 1, so small pushes pass nearly linearly and
   large ones are compressed (a 30 N push with d = 2.5 N, k = s = 10 N gives 13.2 N).
"""
import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

GRAVITY = 9.80665  # [m/s^2]


def dead_band_log(x, dead_band, gain, scale):
    """The dead-band/log-law map ``sign(x) k ln(1 + max(|x| - d, 0) / s)``, elementwise.

    Parameters
    ----------
    x : array_like
        Input (any shape) [N] or [N m].
    dead_band, gain, scale : float or array_like broadcastable to ``x``
        d (>= 0), k (> 0), s (> 0) in the units of ``x``.
    """
    x = np.asarray(x, dtype=float)
    excess = np.maximum(np.abs(x) - dead_band, 0.0)
    return np.sign(x) * gain * np.log1p(excess / scale)


def tool_gravity_wrench(mass, cog, quaternion):
    """Wrench [N, N m] (6,) the tool's weight applies at the flange, base frame.

    Parameters
    ----------
    mass : float
        Tool mass [kg].
    cog : array_like, shape (3,)
        Centre of gravity in the flange frame [m].
    quaternion : array_like, shape (4,)
        Flange orientation (x, y, z, w) in the base frame.
    """
    force = np.array([0.0, 0.0, -float(mass) * GRAVITY])
    arm = Rotation.from_quat(quaternion).apply(np.asarray(cog, dtype=float))
    return np.concatenate([force, np.cross(arm, force)])


def sensor_was_zeroed(previous, raw, rest, dead_band_force, dead_band_torque):
    """True if ``raw`` looks like the first reading after the sensor was zeroed.

    A zeroing makes the raw reading about zero whatever the load, so the compensated wrench
    becomes ``-rest`` (the phantom). That matters only if ``rest`` exceeds the dead band on some
    axis; then the signature is: every component of ``raw`` inside the dead band around zero,
    and some component changed by more than its dead band since ``previous`` (a step no hand
    makes in one sample).

    Parameters
    ----------
    previous, raw : array_like, shape (6,)
        Consecutive raw readings [N, N m].
    rest : array_like, shape (6,)
        The raw reading the filter takes as zero now (bias plus the tool's weight) [N, N m].
    dead_band_force, dead_band_torque : float
        [N], [N m].
    """
    previous = np.asarray(previous, dtype=float).reshape(6)
    raw = np.asarray(raw, dtype=float).reshape(6)
    band = np.array([dead_band_force] * 3 + [dead_band_torque] * 3)
    if not np.any(np.abs(np.asarray(rest, dtype=float).reshape(6)) > band):
        return False   # the phantom would be inside the dead band: nothing to follow
    return bool(np.all(np.abs(raw) <= band) and np.any(np.abs(raw - previous) > band))


@dataclasses.dataclass
class FtFilterParams:
    """Filter settings.

    Attributes
    ----------
    dead_band_force, dead_band_torque : float
        d [N], [N m].
    log_gain_force, log_scale_force : float
        k, s of the log law for forces [N].
    log_gain_torque, log_scale_torque : float
        k, s for torques [N m].
    lowpass_cutoff : float
        f_c [Hz]; 0 = no low-pass.
    tool_mass : float
        [kg].
    tool_cog : ndarray, shape (3,)
        [m], flange frame.
    """

    dead_band_force: float = 2.5
    dead_band_torque: float = 0.05
    log_gain_force: float = 10.0
    log_scale_force: float = 10.0
    log_gain_torque: float = 0.5
    log_scale_torque: float = 0.5
    lowpass_cutoff: float = 0.0
    tool_mass: float = 0.0
    tool_cog: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        for name in ('dead_band_force', 'dead_band_torque', 'lowpass_cutoff', 'tool_mass'):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f'ft filter parameter {name} must be >= 0 and finite, got {value}')
        for name in ('log_gain_force', 'log_scale_force', 'log_gain_torque', 'log_scale_torque'):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f'ft filter parameter {name} must be positive, got {value}')
        self.tool_cog = np.asarray(self.tool_cog, dtype=float).reshape(3)


class FtFilter:
    """Stateful F/T pipeline (bias and low-pass memory); see the module docstring.

    Parameters
    ----------
    params : FtFilterParams
    """

    def __init__(self, params=None):
        self.params = params or FtFilterParams()
        self.bias = np.zeros(6)
        self._lowpass = None
        self._previous = None
        #: How many sensor zeroings :meth:`apply` followed.
        self.sensor_zeroings = 0

    def gravity(self, quaternion):
        """Tool gravity wrench [N, N m], shape (6,), base frame, at flange orientation ``quaternion`` (x, y, z, w)."""
        if self.params.tool_mass == 0.0:
            return np.zeros(6)  # no tool configured: skip the rotation (this runs at 500 Hz)
        return tool_gravity_wrench(self.params.tool_mass, self.params.tool_cog, quaternion)

    def compensate(self, raw, quaternion):
        """Raw reading minus bias and tool weight, (6,) [N, N m]."""
        return np.asarray(raw, dtype=float).reshape(6) - self.bias - self.gravity(quaternion)

    def zero(self, raw, quaternion):
        """Set the bias so that ``raw`` at this orientation reads zero; clears the low-pass memory."""
        self.bias = np.asarray(raw, dtype=float).reshape(6) - self.gravity(quaternion)
        self._lowpass = None
        self._previous = np.asarray(raw, dtype=float).reshape(6).copy()

    def apply(self, raw, quaternion, dt):
        """Filtered wrench (6,) [N, N m] for one raw sample taken ``dt`` [s] after the previous one."""
        raw = np.asarray(raw, dtype=float).reshape(6)
        p = self.params
        rest = self.bias + self.gravity(quaternion)
        if self._previous is not None and sensor_was_zeroed(self._previous, raw, rest, p.dead_band_force,
                                                            p.dead_band_torque):
            self.zero(raw, quaternion)
            self.sensor_zeroings += 1
        self._previous = raw.copy()
        w = self.compensate(raw, quaternion)
        fc = self.params.lowpass_cutoff
        if fc > 0.0:
            if self._lowpass is None:
                self._lowpass = w
            else:
                alpha = dt / (1.0 / (2.0 * np.pi * fc) + dt)
                self._lowpass = self._lowpass + alpha * (w - self._lowpass)
            w = self._lowpass
        return np.concatenate([
            dead_band_log(w[:3], p.dead_band_force, p.log_gain_force, p.log_scale_force),
            dead_band_log(w[3:], p.dead_band_torque, p.log_gain_torque, p.log_scale_torque),
        ])
