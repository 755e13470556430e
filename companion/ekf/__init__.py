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

from .attitude import AttitudeEkf
from .component import EKF_CHANNELS, EkfComponent
from .config import EkfConfig
from .delayed import DelayedAttitudeEstimator
from .dynamics import DynamicsDetector
from .gnss_validation import GnssValidator
from .position import PositionEkf

__all__ = ["AttitudeEkf", "DelayedAttitudeEstimator", "DynamicsDetector", "EKF_CHANNELS",
           "EkfComponent", "EkfConfig", "GnssValidator", "PositionEkf"]
