"""The contract every analytical-redundancy estimator follows.

An estimator declares the health-monitored ``sensors`` and the ``signals`` it reads,
and ``estimate(inputs)`` returns an :class:`Estimate` (value in SI/radians and a
1-σ uncertainty) or ``None`` when an input or a validity condition is missing; the
reason for the last ``None`` is kept in ``reason`` for the diagnostics.

Inputs come in one :class:`Inputs` snapshot per epoch that the frontend fills: a
field is ``None`` when the signal is absent, stale, or its sensor is not usable, so
an estimator never sees a failed sensor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import itemgetter
from typing import Optional, Tuple

from ..channels import Channel
from ..physics import G0


class Estimate(tuple):
    """``(value, sigma)``: the estimate and its 1-σ uncertainty, same unit."""

    __slots__ = ()

    def __new__(cls, value: float, sigma: float):
        return tuple.__new__(cls, (value, sigma))

    # C-level getters: read ~400 times per slow epoch by the selection
    value = property(itemgetter(0), doc="The estimate.")
    sigma = property(itemgetter(1), doc="Its 1-σ uncertainty.")


#: ``Estimate(v, s)`` without the Python-level ``__new__`` frame (hot paths)
_new_estimate = tuple.__new__


@dataclass
class Inputs:
    """Everything the estimators may read at one epoch (``None`` = not available).

    Rates are ``(value, standard_error)`` from :class:`~.signals.WindowDerivative`.
    ``roll``/``pitch`` are the frontend's best values so far (this epoch's chosen
    value once decided, else the previous epoch's), so chains work without the AHRS.
    """

    now: float
    specific_force: Optional[Tuple[float, float, float]] = None  # body FRD, m/s²
    gyro: Optional[Tuple[float, float, float]] = None  # p, q, r rad/s
    tas: Optional[float] = None
    ias: Optional[float] = None
    tas_rate: Optional[Tuple[float, float]] = None
    climb_rate: Optional[Tuple[float, float]] = None  # dH/dt from baro, m/s
    gps_speed: Optional[float] = None
    gps_course: Optional[float] = None
    gps_vel_ne: Optional[Tuple[float, float]] = None
    #: GNSS vertical velocity (down, m/s), for the zero-sideslip heading (companion/sideslip.py)
    gps_vel_d: Optional[float] = None
    #: how old the GPS fix behind gps_* is at ``now`` (s, ≥ 0): the fix is held between updates
    gps_age_s: float = 0.0
    course_rate: Optional[Tuple[float, float]] = None
    #: horizontal inertial acceleration from GPS velocity (a_N, a_E, standard error)
    gps_accel_ne: Optional[Tuple[float, float, float]] = None
    mag_field: Optional[Tuple[float, float, float]] = None
    #: how old the compass sample behind mag_field is at ``now`` (s, ≥ 0)
    mag_age_s: float = 0.0
    mag_heading_rate: Optional[Tuple[float, float]] = None
    #: how far behind ``now`` the compass heading rate belongs (s, ≥ 0:
    #: WindowDerivative.eval_time)
    mag_heading_rate_lag_s: float = 0.0
    #: how old the gyro sample behind ``gyro`` is at ``now`` (s, ≥ 0)
    gyro_age_s: float = 0.0
    #: declination of the in-flight compass calibration (None until it is ready)
    mag_declination: Optional[float] = None
    #: compass heading σ implied by the calibration's residual (None: uncalibrated)
    mag_heading_sigma: Optional[float] = None
    #: True while an in-flight compass calibration is still learning
    mag_calibrating: bool = False
    aoa: Optional[float] = None  # measured angle of attack (AOA_SSA), if any
    alpha: Optional[float] = None  # best angle of attack (measured, else §2.2's model)
    roll: Optional[float] = None
    pitch: Optional[float] = None
    #: the hardware AHRS attitude while it is fresh and usable (learning reference)
    ahrs_roll: Optional[float] = None
    ahrs_pitch: Optional[float] = None
    ahrs_heading: Optional[float] = None
    #: wind learned while GPS, airspeed and heading were good (m/s, N and E)
    wind_ne: Optional[Tuple[float, float]] = None
    #: heading from a provider that does not use GPS (for §2.6), radians, and its σ
    heading_no_gps: Optional[float] = None
    heading_no_gps_sigma: float = 0.0
    #: σ of the roll/pitch that levelled the compass (0 when it was the AHRS), and
    #: tan of the magnetic inclination (how roll errors leak into the heading)
    level_sigma: float = 0.0
    tan_inclination: float = 2.0
    g: float = G0


class Estimator:
    """Base class: subclasses set the class attributes and implement ``compute``."""

    name: str = "estimator"
    channel: Channel
    #: health-monitored sensors it needs (``frame.usable`` names)
    sensors: Tuple[str, ...] = ()
    #: the input signals it reads (documentation and diagnostics)
    signals: Tuple[str, ...] = ()

    def __init__(self, config) -> None:
        self.config = config
        self.reason = "not run yet"

    def estimate(self, x: Inputs) -> Optional[Estimate]:
        try:
            result = self.compute(x)
        except (ValueError, ZeroDivisionError, OverflowError, TypeError) as exc:
            # Bad input never crashes the pipeline; the reason goes to diagnostics.
            self.reason = f"error: {exc}"
            return None
        if result is None:
            return None
        value, sigma = result
        if not (math.isfinite(value) and math.isfinite(sigma)):
            self.reason = "non-finite result"
            return None
        self.reason = ""
        return _new_estimate(Estimate, (value, sigma))

    def compute(self, x: Inputs) -> Optional[Tuple[float, float]]:  # pragma: no cover
        raise NotImplementedError

    def missing(self, why: str) -> None:
        """Record why there is no estimate and return ``None``."""
        self.reason = why
        return None


def turn_model_sigma(x: Inputs, phi: float) -> float:
    """1-σ model error of a coordinated-turn roll (§2.3 eq. 11, §2.4 eq. 13), rad.

    Both read the turn's horizontal acceleration a_h (V·ψ̇ or V_GS·dΨ_G/dt) as
    g·tanΦ, which holds only with no lateral specific force. With gravity in body
    axes (pitch ≈ 0) f_y = a_h cosΦ − g sinΦ, so a_h/g = tanΦ + f_y/(g cosΦ) and the
    estimators' error is dΦ = cos²Φ · f_y/(g cosΦ) = f_y cosΦ / g (derived here; a
    skidding turn, e.g. after a rudder failure, gives several degrees that the
    input-noise σ does not show). 0 without a usable accelerometer."""
    if x.specific_force is None:
        return 0.0
    return abs(x.specific_force[1]) * math.cos(phi) / x.g


def lag_sigma(x: Inputs, lag_s: float, max_roll_rate: float) -> float:
    """1-σ error of a roll whose input is ``lag_s`` old (a rate regressed over a
    window, a held sample), rad: the roll moved by ``p·lag`` since (with
    Φ = atan(ψ̇·V/g), dΦ/dt = p in a coordinated roll-in, so a turn rate lagging by
    δt gives the roll of δt ago — §2.5's line fit lags by half its 1.5 s window at
    any compass rate, and a 1-2 Hz sample is held up to 0.5-1 s more: 20-40° at the
    0.7 rad/s the estimators accept). The gyro sample's own age is added to the lag
    as a margin, not derived: an old p misstates the rate (by ṗ·age), it does not
    lengthen the lag; it only makes σ larger, where the inputs are sparse. Without
    a usable gyro p is only known to be below the accepted ``max_roll_rate``."""
    if lag_s <= 0.0:
        return 0.0
    if x.gyro is None:
        return max_roll_rate * lag_s
    return abs(x.gyro[0]) * (lag_s + x.gyro_age_s)


def rss(*terms: float) -> float:
    """Root sum of squares of independent 1-σ terms."""
    return math.sqrt(sum([t * t for t in terms]))
