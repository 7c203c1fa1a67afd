"""Time -> phase (0..1 per demo), resampling on a phase grid, and the medoid of a demo set."""
import numpy as np


def phase(t):
    """Phase of each sample, 0 at the first and 1 at the last, for times ``t`` (n,) [s]."""
    t = np.asarray(t, dtype=float)
    span = t[-1] - t[0]
    if not span > 0:
        raise ValueError('a demo needs increasing times to define a phase')
    return (t - t[0]) / span


def resample(t, y, n_points):
    """Linear interpolation of ``y`` (n, D) at ``n_points`` equally spaced phases; returns (n_points, D)."""
    s = phase(t)
    grid = np.linspace(0.0, 1.0, n_points)
    y = np.asarray(y, dtype=float)
    return np.column_stack([np.interp(grid, s, y[:, d]) for d in range(y.shape[1])])


def medoid(demos, n_points=200):
    """Index of the demo with the least summed phase-aligned RMS distance to the others.

    Parameters
    ----------
    demos : sequence of (t (n_i,), y (n_i, D))
    """
    Y = np.stack([resample(t, y, n_points) for t, y in demos])                    # (m, n_points, D)
    diff = Y[:, None] - Y[None, :]
    dist = np.sqrt(np.mean(diff ** 2, axis=(2, 3)))
    return int(np.argmin(dist.sum(axis=1)))
