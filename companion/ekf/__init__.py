"""Independent AHRS: the dual-structure EKF of the Alam thesis (ch. 5 §2.1.2,
Appendix A.2) with dynamics detection and delayed-accelerometer fusion (ch. 8).

Modules, one job each:

* :mod:`.attitude` — Euler-angle + gyro-bias EKF (eq. 15-19)
* :mod:`.dynamics` — dynamics detector gating the accelerometer (eq. 20-22)
* :mod:`.position` — NED position / body velocity / accel-bias EKF (eq. 23-26)
* :mod:`.gnss_validation` — quadratic-fit GNSS outlier rejection (eq. 27-28)
* :mod:`.delayed` — delayed estimator + real-time propagation (eq. 8.1-8.3)
* :mod:`.component` — the pipeline component writing ``ekf_*`` channels
* :mod:`.synthetic` — synthetic flights with known truth (tests, benchmarks)
"""

from ..lazy_names import lazy_getattr

#: public name -> module; loaded on first use (PEP 562) so that reading the config
#: (``companion.ekf.config``) does not import filterpy and scipy.stats
_LAZY = {"AttitudeEkf": ".attitude", "EKF_CHANNELS": ".component", "EkfComponent": ".component",
         "EkfConfig": ".config", "DelayedAttitudeEstimator": ".delayed",
         "DynamicsDetector": ".dynamics", "GnssValidator": ".gnss_validation",
         "PositionEkf": ".position"}

__all__ = sorted(_LAZY)

__getattr__ = lazy_getattr(__name__, _LAZY)
