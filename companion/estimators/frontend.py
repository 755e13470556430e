"""The virtual-sensor frontend: run every estimator each epoch, pick per quantity.

Like ArduPilot's AP_AHRS frontend over its backends: every provider is updated at
every epoch (a fallback is always warm); :mod:`.inputs` turns the samples into one
:class:`~.base.Inputs` per epoch and :mod:`.selector` picks the provider per
quantity (configured order, health, switch-up hold, each switch announced once).

Dependency order inside one epoch (so chains work when the AHRS is gone):
pitch estimators → choose pitch → roll estimators (§2.3 uses this pitch) → choose
roll → heading (magnetometer tilt-compensated with them) → wind learning → §2.6.

Writes the public virtual channels of :mod:`companion.channels` (``roll``,
``pitch``, ``heading``, ``track``, ``groundspeed`` and the ``*_source`` labels),
one channel per estimator, and per-estimator uncertainty for the health monitor in
``frame.diagnostics["estimators"][name] = {"sigma_rad": …, "reason": …}``; what each
quantity's choice saw in ``frame.diagnostics["frontend_providers"]`` (value, σ used,
model σ) and, while the heading blend weighs the GNSS-velocity headings by their own
parts, those own σ in ``frame.diagnostics["frontend_own_sigma"]["heading"]`` (rad).

All of that runs at the core's slow epochs (``[core] slow_rate_hz``); at the fast
epochs in between, :meth:`VirtualSensorFrontend.fast_epoch` writes only the virtual
roll/pitch/heading, formed by :mod:`.output_predictor` under the rule fixed at the
last slow epoch (EKF or AHRS passed through, else the slow value carried forward by
the gyro).
"""

from __future__ import annotations

import math
from typing import Dict, Optional

from ..channels import Channel
from ..core import Component, EpochFrame, SensorCache
from ..channels import VIRTUAL_CHANNELS, VIRTUAL_LABELS
from .base import Estimate
from .config import EstimatorsConfig
from .gravity import PitchGravity, RollGravity
from .heading import HeadingGpsCourse, HeadingGpsWind, HeadingMag
from .inputs import InputBuilder
from .output_predictor import OutputPredictor, provider_mode
from .pitch_accel import PitchAccel
from .pitch_fpa_aoa import PitchFpaAoa
from .roll_mag_heading_rate import RollMagHeadingRate
from .roll_track_rate import RollTrackRate
from .roll_yaw_rate import RollYawRate
from .selector import LINEAR_QUANTITIES, SAME_SOURCE, ProviderSelector
from .error_correlation import ErrorCorrelation
from .sigma_scale import OwnSigmaCheck, SigmaCalibrator
from .wind import GroundspeedWind, TrackWind, WindLearner

QUANTITIES = ("roll", "pitch", "heading", "track", "groundspeed")
EXTRA_LABELS = ("track_source", "groundspeed_source")
WIND_CHANNELS = (
    Channel("wind_north", "m_s", "wind (towards) north, learned while GPS/airspeed/AHRS good (§2.6)",
            None, "e_wind_n"),
    Channel("wind_east", "m_s", "wind (towards) east, learned while GPS/airspeed/AHRS good (§2.6)",
            None, "e_wind_e"),
)
#: sensors that each non-estimator provider needs
_PROVIDER_SENSORS = {"ahrs": ("ahrs",), "gps": ("gps",), "ekf": ("imu", "accel", "gyro")}
#: ekf provider: channel written by companion.ekf earlier in the same epoch
_EKF_CHANNELS = {"roll": "ekf_roll", "pitch": "ekf_pitch", "heading": "ekf_yaw"}


class _StateKeys(dict):
    """provider -> ``"quantity:provider"``, each built once, on first use."""

    def __init__(self, quantity: str):
        super().__init__()
        self.quantity = quantity

    def __missing__(self, name: str) -> str:
        key = self[name] = f"{self.quantity}:{name}"
        return key


class VirtualSensorFrontend(Component):
    """Pipeline component: every analytical estimator each epoch, one chosen provider per quantity."""

    name = "estimators"
    labels = VIRTUAL_LABELS + EXTRA_LABELS

    def __init__(self, config: Optional[EstimatorsConfig] = None):
        self.cfg = c = config or EstimatorsConfig()
        self.pitch_fpa_aoa = PitchFpaAoa(c)
        self.pitch_accel = PitchAccel(c)
        # §2.2 first: its angle of attack refines §2.1's q·w term
        self.pitch_estimators = [self.pitch_fpa_aoa, self.pitch_accel, PitchGravity(c)]
        self.roll_estimators = [RollTrackRate(c), RollYawRate(c), RollMagHeadingRate(c),
                                RollGravity(c)]
        self.heading_gps_wind = HeadingGpsWind(c)
        self.heading_mag = HeadingMag(c)
        self.heading_estimators = [self.heading_gps_wind, self.heading_mag, HeadingGpsCourse(c)]
        self.track_wind = TrackWind(c)
        self.groundspeed_wind = GroundspeedWind(c)
        self.estimators = (self.pitch_estimators + self.roll_estimators
                           + self.heading_estimators + [self.track_wind, self.groundspeed_wind])
        self.channels = tuple(VIRTUAL_CHANNELS) + tuple(e.channel for e in self.estimators) \
            + WIND_CHANNELS
        sensors_of = {e.name: e.sensors for e in self.estimators}
        sensors_of.update(_PROVIDER_SENSORS)
        self.selector = ProviderSelector(
            {"roll": c.roll_providers, "pitch": c.pitch_providers,
             "heading": c.heading_providers, "track": c.track_providers,
             "groundspeed": c.groundspeed_providers},
            sensors_of, c.switch_up_hold_s, c.vote_k, c.vote_hold_s, c.vote_readmit_s, c.blend,
            c.blend_base, c.blend_ekf_quantities, c.ekf_correlated_providers,
            c.blend_checked_only and c.sigma_calibrate, SAME_SOURCE if c.vote_same_source_once else ())
        self.inputs = InputBuilder(c)
        self.wind = WindLearner(c)
        self.sigma_cal = SigmaCalibrator(c.sigma_cal_memory_s, c.sigma_cal_min_learn_s)
        self.own_sigma_check = OwnSigmaCheck(c.heading_own_sigma_check_s)
        self.error_corr = ErrorCorrelation(c.sigma_cal_memory_s, c.sigma_cal_min_learn_s)
        self.predictor = OutputPredictor()
        self.inputs.gyro_listener = self.predictor.on_gyro
        self.observe = self.inputs.observe  # (the method below, without its frame)
        self._sigma_keys: Dict[str, _StateKeys] = {}  # quantity -> provider -> "q:provider"
        self._ekf_yaw_converged = False  # its yaw built from the air velocity (this epoch)

    @property
    def orders(self):
        """The configured provider order per quantity."""
        return self.selector.orders

    @property
    def sensors_of(self):
        """Provider name -> the health-monitored sensors it needs."""
        return self.selector.sensors_of

    @property
    def switch_count(self) -> int:
        """Provider switches announced so far."""
        return self.selector.switch_count

    @property
    def bad_samples(self) -> int:
        """Samples whose decoding into inputs failed (counted, never fatal; the compass
        samples still pending since the last epoch are levelled first, as on arrival; so
        read it from the core's thread only)."""
        self.inputs.level_pending_compass()
        return self.inputs.bad_samples

    def observe(self, sample, cache: SensorCache) -> None:
        """Every sample: the input builder's (the primary gyro also reaches the output
        predictor through it). Bound as an instance attribute in ``__init__``: one
        call less per sample."""
        self.inputs.observe(sample, cache)

    def fast_epoch(self, frame: EpochFrame) -> None:
        """Fast path: the virtual roll/pitch/heading only (:mod:`.output_predictor`)."""
        v, now = frame.values, frame.time_s
        p = self.predictor
        ahrs = (self.inputs.ahrs.current(now, use_gyro=p.ahrs_use_gyro)
                if "ahrs" in p.modes else None)
        v["roll"], v["pitch"], v["heading"] = p.predict(
            now, (v.get("ekf_roll"), v.get("ekf_pitch"), v.get("ekf_yaw")), ahrs)

    # -------------------------------------------------------------------- epoch
    @staticmethod
    def _ekf_estimates(frame: EpochFrame) -> Dict[str, Optional[Estimate]]:
        """The independent EKF's attitude as providers (None where it has none)."""
        diag = frame.diagnostics.get("ekf") or {}
        sigma = diag.get("attitude_sigma_rad") or (None, None, None)
        out: Dict[str, Optional[Estimate]] = {}
        for i, (quantity, channel) in enumerate(_EKF_CHANNELS.items()):
            value = frame.values.get(channel)
            if quantity == "heading" and not diag.get("heading_initialized", False):
                value = None  # gyro-only yaw with no absolute reference yet
            s = sigma[i] if i < len(sigma) and sigma[i] is not None else 0.02
            out[quantity] = Estimate(value, s) if value is not None and math.isfinite(value) else None
        return out

    def _keys_of(self, quantity: str) -> "_StateKeys":
        """``{provider: "quantity:provider"}``, the σ-scale state keys (filled on demand)."""
        keys = self._sigma_keys.get(quantity)
        if keys is None:
            keys = self._sigma_keys[quantity] = _StateKeys(quantity)
        return keys

    def _run(self, estimators, x, out: Dict[str, Optional[Estimate]], diag: dict) -> None:
        for est in estimators:
            result = est.estimate(x)
            out[est.name] = result
            diag[est.name] = {"sigma_rad": result[1] if result else None,
                              "reason": est.reason}

    def _choose(self, quantity: str, candidates: Dict[str, Optional[Estimate]],
                frame: EpochFrame, own_sigma=None, ahrs: Optional[Estimate] = None
                ) -> Optional[Estimate]:
        """The provider chosen for ``quantity``; ``candidates``: this quantity's providers
        (its order's names, :meth:`_candidates`), σ calibrated here against ``ahrs``
        (the AHRS's estimate of the quantity, a provider or not)."""
        model = candidates
        voters = None
        if self.cfg.sigma_calibrate and quantity in ("roll", "pitch", "heading"):
            # only a σ checked against the AHRS may vote (model σ are optimistic)
            candidates, voters = self._calibrated(quantity, candidates, frame.time_s, ahrs)
        # every provider's (value, σ used, model σ) this epoch: what voting saw
        frame.diagnostics.setdefault("frontend_providers", {})[quantity] = {
            name: (c[0], c[1], model[name][1])  # (value, σ used, model σ)
            for name, c in candidates.items() if c is not None}
        corr = None
        if voters is not None and quantity in self.cfg.blend_correlation_quantities:
            corr = lambda names: self.error_corr.matrix(quantity, names)  # noqa: E731
        picked = self.selector.choose(quantity, candidates, frame, voters, own_sigma, corr)
        if picked is None:
            return None
        label = f"{quantity}_source"
        if label in self.labels:
            frame.labels[label] = picked[0]
        return picked[1]

    def _candidates(self, quantity: str, results: Dict[str, Optional[Estimate]],
                    **own: Optional[Estimate]) -> Dict[str, Optional[Estimate]]:
        """``{provider: estimate or None}`` over ``quantity``'s configured order: the
        epoch's estimator ``results``, ``own`` for the other providers (ahrs, ekf, gps).
        Only these are read from here on (selection, σ scales, diagnostics)."""
        return {n: own[n] if n in own else results.get(n) for n in self.selector.orders[quantity]}

    def _wind_sigmas(self, frame: EpochFrame, x, ekf: Optional[Estimate],
                     own: Optional[Estimate]) -> Optional[Dict[str, float]]:
        """Each GNSS-velocity heading's own error, its wind's σ over the air speed (rad):
        the EKF's with the circle-fit wind, §2.7's with the learned wind (``own``). The
        rest of their error (GNSS velocity, sideslip, gusts) is common to both, so the
        blend weighs them by these alone (``heading_blend_by_wind_sigma``, selector),
        raised by what their difference shows (``heading_own_sigma_check_s``)."""
        diag = frame.diagnostics.get("ekf") or {}
        circle = diag.get("circle_wind")
        if (not self.cfg.heading_blend_by_wind_sigma or not circle or x.gps_vel_ne is None
                or not diag.get("yaw_from_air_velocity") or x.wind_ne is None):
            return None
        vn, ve = x.gps_vel_ne
        air_ekf = math.hypot(vn - circle[0], ve - circle[1])
        air_own = math.hypot(vn - x.wind_ne[0], ve - x.wind_ne[1])
        if min(air_ekf, air_own) < self.cfg.min_tas_m_s:
            return None
        sigmas = {"ekf": circle[2] / air_ekf, "heading_gps_wind": self.wind.sigma_at(x.now) / air_own}
        if ekf is not None and own is not None:
            k = self.own_sigma_check.update(x.now, ekf.value - own.value, *sigmas.values())
            sigmas = {n: k * s for n, s in sigmas.items()}
        return sigmas

    def _calibrated(self, quantity: str, candidates: Dict[str, Optional[Estimate]], now: float,
                    ahrs: Optional[Estimate]):
        """``(candidates with σ scaled by what each showed against the trusted AHRS, the
        names whose σ has been checked)``: roll, pitch and heading with ``sigma_calibrate``."""
        ref = ahrs if self.inputs.ahrs_trusted else None
        angle = quantity not in LINEAR_QUANTITIES
        if ref is not None and quantity in self.cfg.blend_correlation_quantities:
            # the EKF's yaw still converging from the GNSS course correlates with the
            # course-made headings in a way that does not last past the loss
            skip = ("ekf",) if (quantity == "heading" and not self._ekf_yaw_converged
                                and self.cfg.heading_correlation_after_convergence) else ()
            self.error_corr.learn(now, quantity, {n: c for n, c in candidates.items()
                                                  if c is not None and n != "ahrs"
                                                  and n not in skip},
                                  ref[0], angle)
        return self.sigma_cal.scaled_checked(now, candidates, self._keys_of(quantity),
                                             None if ref is None else ref[0], angle)

    def epoch(self, frame: EpochFrame) -> None:
        x = self.inputs.build(frame)
        values, diag = frame.values, {}
        results: Dict[str, Optional[Estimate]] = {}
        sa = self.inputs.ahrs.sigma(frame.time_s, self.cfg.ahrs_sigma_rad, x.gyro is not None)
        ahrs = (Estimate(x.ahrs_roll, sa), Estimate(x.ahrs_pitch, sa),
                Estimate(x.ahrs_heading, 2.0 * sa)) if x.ahrs_roll is not None else (None, None, None)
        chosen: Dict[str, Optional[Estimate]] = {}
        ekf = self._ekf_estimates(frame)

        x.wind_ne = self.wind.wind_ne if self.wind.ready else None  # previous epoch's
        self._run([self.pitch_fpa_aoa], x, results, diag)
        x.alpha = self.pitch_fpa_aoa.alpha
        self._run(self.pitch_estimators[1:], x, results, diag)
        chosen["pitch"] = self._choose(
            "pitch", self._candidates("pitch", results, ahrs=ahrs[1], ekf=ekf["pitch"]), frame,
            ahrs=ahrs[1])
        if chosen["pitch"] is not None:
            x.pitch = chosen["pitch"].value

        self._run(self.roll_estimators, x, results, diag)
        chosen["roll"] = self._choose(
            "roll", self._candidates("roll", results, ahrs=ahrs[0], ekf=ekf["roll"]), frame,
            ahrs=ahrs[0])
        if chosen["roll"] is not None:
            x.roll = chosen["roll"].value

        self.wind.update(x)
        x.wind_ne = self.wind.wind_ne if self.wind.ready else None
        for est in (self.heading_gps_wind, self.track_wind, self.groundspeed_wind):
            est.wind_sigma = self.wind.sigma_at(x.now)
        self._run(self.heading_estimators, x, results, diag)
        self._ekf_yaw_converged = bool((frame.diagnostics.get("ekf") or {}).get("yaw_from_air_velocity"))
        own = self._wind_sigmas(frame, x, ekf["heading"], results.get("heading_gps_wind"))
        if own is not None:  # with frontend_providers: what the blend weighed, epoch by epoch
            frame.diagnostics["frontend_own_sigma"] = {"heading": own}
        chosen["heading"] = self._choose(
            "heading", self._candidates("heading", results, ahrs=ahrs[2], ekf=ekf["heading"]),
            frame, own, ahrs[2])

        # §2.6 must not lean on the GPS it replaces: heading from AHRS or magnetometer
        mag = results.get("heading_mag")
        if x.ahrs_heading is not None:
            x.heading_no_gps, x.heading_no_gps_sigma = x.ahrs_heading, 0.0
        elif mag is not None:
            x.heading_no_gps, x.heading_no_gps_sigma = mag.value, mag.sigma
        self._run((self.track_wind, self.groundspeed_wind), x, results, diag)
        gps_track = gps_speed = None
        if x.gps_course is not None and x.gps_speed is not None:
            gps_track = Estimate(x.gps_course, 0.01)
            gps_speed = Estimate(x.gps_speed, 0.3)
        chosen["track"] = self._choose(
            "track", self._candidates("track", results, gps=gps_track), frame)
        chosen["groundspeed"] = self._choose(
            "groundspeed", self._candidates("groundspeed", results, gps=gps_speed), frame)

        for est in self.estimators:
            r = results.get(est.name)
            values[est.channel.name] = r.value if r is not None else None
        for q in QUANTITIES:
            values[q] = chosen[q].value if chosen[q] is not None else None
        wind = x.wind_ne
        values["wind_north"] = wind[0] if wind else None
        values["wind_east"] = wind[1] if wind else None
        current = self.selector.current
        self.inputs.after_epoch(frame.time_s, values["roll"], values["pitch"],
                                current["roll"] == "ahrs",
                                chosen["roll"].sigma if chosen["roll"] is not None else 0.1)

        self._rebase_predictor(frame, x, ahrs, ekf)
        frame.diagnostics["estimators"] = diag
        frame.diagnostics["frontend"] = {
            q: {"source": current[q],
                "sigma_rad": chosen[q].sigma if chosen[q] is not None else None}
            for q in QUANTITIES}
        frame.diagnostics["wind_ne_m_s"] = wind


    def _rebase_predictor(self, frame: EpochFrame, x, ahrs, ekf) -> None:
        """Hand this slow epoch's virtual attitude and rule per axis to the fast path."""
        values, current = frame.values, self.selector.current
        modes = []
        for i, q in enumerate(("roll", "pitch", "heading")):
            own = {name: est.value for name, est in (("ahrs", ahrs[i]), ("ekf", ekf[q]))
                   if est is not None}
            modes.append(provider_mode(current[q], values[q], own))
        self.predictor.rebase(frame.time_s, (values["roll"], values["pitch"], values["heading"]),
                              modes, x.gyro is not None, x.gyro is not None)


def build_frontend(config) -> VirtualSensorFrontend:
    """The frontend from a full config (``config.estimators``) or defaults."""
    section = getattr(config, "estimators", None) if config is not None else None
    return VirtualSensorFrontend(section if isinstance(section, EstimatorsConfig) else None)
