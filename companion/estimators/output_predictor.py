"""The fast path's virtual attitude between two slow epochs (the "output predictor").

The core runs two loops, as autopilots do (docs/architecture.md "Two rates"): the
frontend chooses one provider per quantity at the slow rate (``[core] slow_rate_hz``,
10 Hz by default), while ATTITUDE goes out at every primary-IMU epoch. Between two
slow epochs each axis of the virtual attitude (roll, pitch, heading) follows the rule
fixed at the last slow epoch by what was selected there:

* ``"ekf"`` — the independent EKF, passed through (not blended): the EKF's own
  attitude at this IMU sample (it runs at every sample), exactly what a slow epoch
  would output now;
* ``"ahrs"`` — the autopilot's AHRS, passed through: its last sample carried
  forward with the gyro by the frontend's :class:`~.ahrs_provider.AhrsTracker`,
  again what a slow epoch would output now;
* ``"predict"`` — an analytical estimator or a blend (neither is computed between
  slow epochs): the last slow value carried forward by the gyro since that epoch,
  through the Euler kinematics of Kosacki & Tomczyk eq. (1) integrated over each IMU
  interval (the same integrator as the AHRS tracker). A gyro bias b adds at most
  b·T over one slow period T (0.01 rad/s × 0.1 s = 0.06°); the next slow epoch
  replaces the prediction by the providers' own value.

An ``"ekf"``/``"ahrs"`` axis whose source has no value now (EKF output too old, AHRS
older than its max age) falls back to ``"predict"``. With the gyro unusable at the
last slow epoch, or roll/pitch unknown there (eq. 1 needs both), the slow values are
held. An axis without a value at the last slow epoch has none until the next one.
"""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

from .ahrs_provider import AhrsTracker

AXES = ("roll", "pitch", "heading")
Attitude = Tuple[Optional[float], Optional[float], Optional[float]]


class OutputPredictor:
    """Virtual roll/pitch/heading at IMU epochs between slow epochs (rules above)."""

    def __init__(self, max_age_s: float = 1.0):
        # the slow value is the "AHRS sample" this tracker carries forward
        self._track = AhrsTracker(max_age_s=max_age_s, propagate=True)
        self.modes: Tuple[Optional[str], ...] = (None, None, None)
        self._known = (False, False, False)
        self._use_gyro = False
        #: the AHRS tracker's gyro setting at the last slow epoch ("ahrs" axes)
        self.ahrs_use_gyro = False
        self.on_gyro = self._track.on_gyro  # (the method below, one call less per sample)

    def on_gyro(self, t: float, gyro) -> None:
        """Every primary-IMU gyro sample (body rates, rad/s)."""
        self._track.on_gyro(t, gyro)

    def rebase(self, t: float, attitude: Attitude, modes: Sequence[Optional[str]],
               gyro_ok: bool, ahrs_use_gyro: bool) -> None:
        """A slow epoch's virtual attitude and the rule per axis until the next one."""
        roll, pitch, heading = attitude
        self.modes = tuple(modes)
        self._known = (roll is not None, pitch is not None, heading is not None)
        self._use_gyro = gyro_ok and roll is not None and pitch is not None
        self.ahrs_use_gyro = ahrs_use_gyro
        self._track.on_attitude(t, roll or 0.0, pitch or 0.0, heading or 0.0)

    def predict(self, now: float, ekf: Attitude, ahrs: Optional[Attitude]) -> Attitude:
        """(roll, pitch, heading) at ``now``: ``ekf`` = the EKF's attitude now (None
        where it has none), ``ahrs`` = the propagated AHRS now (or None)."""
        carried = None
        out = []
        for i, known in enumerate(self._known):
            if not known:
                out.append(None)
                continue
            mode = self.modes[i]
            value = ekf[i] if mode == "ekf" else (ahrs[i] if mode == "ahrs" and ahrs else None)
            if value is None:
                if carried is None:
                    carried = self._track.current(now, use_gyro=self._use_gyro) or (None,) * 3
                value = carried[i]
            out.append(value)
        return out[0], out[1], out[2]


def provider_mode(source: Optional[str], value: Optional[float],
                  passthrough: dict) -> Optional[str]:
    """The fast-path rule for one axis: ``source`` if it was passed through as is
    (its own value is the output: ``passthrough[source] == value``), else "predict"."""
    if value is None:
        return None
    if source in passthrough and passthrough[source] == value:
        return source
    return "predict"
