"""skillblend_lfd: DMP and GMM/GMR skills learned from demonstration (the ROS-free core)."""
import os

# Single-threaded OpenBLAS unless the user says otherwise: the products here are thin (K x 36 by
# 36 x n), and OpenBLAS' spinning thread pool on the shared 2-core machines made EM 25x slower.
# Effective only if numpy is not imported yet (true for the lfd executable and bench scripts).
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

from skillblend_lfd.cartesian_dmp import CartesianDMP, QuaternionDMP, fit_cartesian_dmp, fit_quaternion_dmp
from skillblend_lfd.dmp import DMP, fit_dmp
from skillblend_lfd.gmm import GMM, fit_gmm, fit_gmm_bic
from skillblend_lfd.gmr import GMR

__all__ = ['DMP', 'fit_dmp', 'CartesianDMP', 'QuaternionDMP', 'fit_cartesian_dmp', 'fit_quaternion_dmp',
           'GMM', 'fit_gmm', 'fit_gmm_bic', 'GMR']
