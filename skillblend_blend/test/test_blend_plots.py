"""plots writes a PNG of the requested size with one column per trajectory."""
import matplotlib.image as mpimg
import numpy as np

from skillblend_blend.plots import plot_profiles


def test_png_written(tmp_path):
    t = np.arange(0, 2, 0.002)
    q = np.sin(t[:, None] * np.arange(1, 7))
    out = plot_profiles([('blended', t, q), ('plain', t, q * 0.5)], tmp_path / 'p.png', [[0.5, 1.0], [1.2]],
                        title='x', dpi=50)
    img = mpimg.imread(out)
    assert img.shape[0] == 300 and img.shape[1] == 550  # 11 x 6 in at 50 dpi
