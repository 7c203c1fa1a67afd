"""skillblend_lfd: DMP and GMM/GMR skills learned from demonstration (the ROS-free core)."""
from skillblend_lfd.cartesian_dmp import CartesianDMP, QuaternionDMP, fit_cartesian_dmp, fit_quaternion_dmp
from skillblend_lfd.dmp import DMP, fit_dmp
from skillblend_lfd.gmm import GMM, fit_gmm, fit_gmm_bic
from skillblend_lfd.gmr import GMR

__all__ = ['DMP', 'fit_dmp', 'CartesianDMP', 'QuaternionDMP', 'fit_cartesian_dmp', 'fit_quaternion_dmp',
           'GMM', 'fit_gmm', 'fit_gmm_bic', 'GMR']
