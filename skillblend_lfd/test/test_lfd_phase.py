"""Phase, medoid, DTW alignment and idle trimming against known constructions."""
import numpy as np

from skillblend_lfd.phase import dtw_path, dtw_phase, medoid, phase
from skillblend_lfd.trim import idle_bounds


def curve(s):
    return np.column_stack([np.sin(2 * s), s ** 2, np.cos(3 * s)])


def test_phase_runs_from_zero_to_one():
    assert np.allclose(phase(np.array([2.0, 2.5, 4.0])), [0, 0.25, 1])


def test_medoid_is_the_central_demo():
    t = np.linspace(0, 1, 100)
    demos = [(t, curve(t) + d) for d in (0.0, 0.1, 0.2, 0.3, 1.0)]
    assert medoid(demos) == 2


def test_dtw_recovers_a_known_time_warp():
    t = np.linspace(0, 2, 500)
    s = t / t[-1]
    warp = s ** 1.6                              # the demo runs slow first, then catches up
    est = dtw_phase(t, curve(warp), t, curve(s))
    assert np.abs(est - warp).max() < 0.02
    assert np.all(np.diff(est) >= 0) and est[0] == 0 and est[-1] == 1


def test_dtw_path_of_identical_sequences_is_the_diagonal():
    a = curve(np.linspace(0, 1, 50))
    assert np.array_equal(dtw_path(a, a), np.column_stack([np.arange(50), np.arange(50)]))


def test_idle_start_and_end_are_found_and_reported():
    t = np.arange(1000) * 0.002
    y = np.zeros((1000, 2))
    move = np.linspace(0, 1, 600)
    y[200:800, 0] = 0.5 * move
    y[800:, 0] = 0.5
    r = idle_bounds(t, y, threshold=1e-3, margin=0.0)
    assert abs(r.start - 200) <= 2 and abs(r.stop - 800) <= 2
    assert abs(r.removed_start - 0.4) < 0.01 and abs(r.removed_end - 0.4) < 0.01
    still = idle_bounds(t, np.zeros((1000, 2)))
    assert (still.start, still.stop, still.removed_start) == (0, 1000, 0.0)
