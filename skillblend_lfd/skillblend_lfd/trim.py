"""Explicit trimming of the stationary start and end of a demonstration."""
from dataclasses import dataclass

import numpy as np

#: Default motion threshold: a sample moves once it is this far from the resting pose [rad] or [m].
DEFAULT_THRESHOLD = 2e-3
#: Default rest kept at each end [s].
DEFAULT_MARGIN = 0.05


@dataclass
class TrimResult:
    """Kept slice ``[start, stop)`` of a demo and the idle time removed at each end [s]."""

    start: int
    stop: int
    removed_start: float
    removed_end: float


def idle_bounds(t, y, threshold=DEFAULT_THRESHOLD, margin=DEFAULT_MARGIN):
    """Find the moving part of a demo.

    The idle start ends at the first sample whose max-abs deviation from the first sample exceeds
    ``threshold``; the idle end likewise from the last sample. ``margin`` [s] of rest is kept at each
    end so the trimmed demo still starts and ends at (near) zero velocity.

    Parameters
    ----------
    t : ndarray, shape (n,)
        [s]
    y : ndarray, shape (n, D)

    Returns
    -------
    TrimResult
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = len(t)
    moved_from_start = np.max(np.abs(y - y[0]), axis=1) > threshold
    moved_from_end = np.max(np.abs(y - y[-1]), axis=1) > threshold
    if not moved_from_start.any():
        return TrimResult(0, n, 0.0, 0.0)   # never moves: nothing sensible to trim
    dt = (t[-1] - t[0]) / max(n - 1, 1)
    keep = int(round(margin / dt)) if dt > 0 else 0
    first = max(int(np.argmax(moved_from_start)) - 1 - keep, 0)
    last = min(n - int(np.argmax(moved_from_end[::-1])) + keep, n)
    if last - first < 3:
        return TrimResult(0, n, 0.0, 0.0)
    return TrimResult(first, last, float(t[first] - t[0]), float(t[-1] - t[last - 1]))
