"""The health monitor component: validators on every sample, cross-checks, voting
and the per-sensor state machines at every epoch.

It runs LAST in the chain, so it sees this epoch's EKF and estimator outputs; its
verdicts (``frame.diagnostics["health"]``) become ``frame.health`` of the next
epoch (the core copies them), which is how a failed sensor stops being used.
"""

from __future__ import annotations

import math
from typing import Dict, List, Mapping, Optional, Tuple

from ..channels import Channel
from ..core import Component, EpochFrame
from ..health_types import SENSORS, HealthEvent, HealthState, SensorHealth
from . import bitmask
from .carry import carry_references
from .config import HealthConfig
from .crosschecks import CheckStatus, CrossChecks, CrossCheckSpecs
from .intake import SampleIntake
from .models import AHRS_RATE, ASPECT_OF
from .residuals import ResidualSpec
from .state import Finding, SensorStateMachine, StateTiming
from .validators import (HARD_FLAGS, HIGH_NOISE, STALE, TIMEOUT, SignalValidator,
                         ValidatorSpec)
from .voting import isolate_with_prior

HEALTH_CHANNELS = (
    Channel("health_bitmask", "1", "2 bits per sensor (SENSORS order): 0 ok, 1 suspect, "
            "2 failed, 3 recovering", None, "hlth_mask"),
    Channel("health_failed_mask", "1", "bit i: SENSORS[i] failed or recovering (not usable)",
            None, "hlth_fail"),
    Channel("health_suspect_mask", "1", "bit i: SENSORS[i] suspect", None, "hlth_susp"),
    Channel("health_present_mask", "1", "bit i: SENSORS[i] has produced data", None, "hlth_pres"),
    Channel("health_absent_mask", "1", "bit i: the vehicle has no SENSORS[i] (never failed)",
            None, "hlth_abs"),
    Channel("health_confidence_min", "1", "lowest confidence over sensors with data",
            None, "hlth_conf"),
)

#: states that leave a sensor's learning running (anything else is suspicious)
_CALM = (HealthState.OK, HealthState.UNKNOWN, HealthState.ABSENT)
#: states in which a sensor's clean time needs evidence (``SensorStateMachine.step``)
_RETESTED = (HealthState.FAILED, HealthState.RECOVERING)
#: the flags of a residual (cross-check) failure, as opposed to a timeout or a range
_RESIDUAL_FLAGS = ("inconsistent", "high_noise", "high_error_density")
#: seconds of data before the stream rates are judged for the low-rate report
LOW_RATE_AFTER_S = 20.0
#: physical limits of the AHRS angles (a little margin for rounding at the edges)
_ANGLE_ROLL, _ANGLE_PITCH, _ANGLE_YAW = math.pi + 0.01, math.pi / 2 + 0.01, 2 * math.pi + 0.01


def _specs(c: HealthConfig) -> Dict[str, ValidatorSpec]:
    base = dict(timeout_factor=c.timeout_factor, min_timeout_s=c.min_timeout_s,
                max_timeout_s=c.max_timeout_s, stuck_repeats=c.stuck_repeats,
                stuck_min_s=c.stuck_min_s, noise_ratio=c.noise_ratio)
    no_noise = dict(base, noise_ratio=math.inf)
    return {
        "imu": ValidatorSpec(**no_noise),
        "accel": ValidatorSpec(**base, low=-160.0, high=160.0, noise_floor=0.3),
        "gyro": ValidatorSpec(**base, low=-35.0, high=35.0, noise_floor=0.03),
        "mag": ValidatorSpec(**base, low=-4.0, high=4.0, norm_low=0.05, norm_high=2.0,
                             noise_floor=0.005),
        "gps": ValidatorSpec(**no_noise, low=-5e6, high=5e6),
        "gps_innovation": ValidatorSpec(**dict(base, stuck_repeats=10 ** 9), noise_floor=1.0,
                                        noise_window=10),
        "airspeed": ValidatorSpec(**base, low=-1.0, high=120.0, stuck_min_abs=3.0,
                                  noise_floor=0.5),
        "baro": ValidatorSpec(**base, low=-1000.0, high=15000.0, noise_floor=0.3),
        # roll ±π, pitch ±π/2, yaw as sent ±2π (ArduPilot −π…π, some 0…2π); the noise
        # check sees the unwrapped yaw, the range check never does (issue 14: a range
        # of ±20 rad on the unwrapped yaw failed the AHRS after 3.2 turns of loiter)
        "ahrs": ValidatorSpec(**base, low=(-_ANGLE_ROLL, -_ANGLE_PITCH, -_ANGLE_YAW),
                              high=(_ANGLE_ROLL, _ANGLE_PITCH, _ANGLE_YAW), noise_floor=0.01),
    }


class HealthMonitor(SampleIntake, Component):
    """Sensor health verdicts from validators, cross-checks and voting (docs/health.md)."""

    name = "health"
    channels = HEALTH_CHANNELS

    def __init__(self, config: Optional[HealthConfig] = None,
                 estimator_sensors: Optional[Mapping[str, Tuple[str, ...]]] = None):
        """``estimator_sensors``: ``{estimator name: sensors it reads}`` of the
        analytical estimators in the pipeline (their roll/pitch/heading values are
        voted against the AHRS and the EKF); none when the monitor runs alone."""
        self.config = c = config or HealthConfig()
        self.specs = _specs(c)
        self.validators: Dict[str, Dict[str, SignalValidator]] = {s: {} for s in SENSORS}
        self.innovation = SignalValidator("gps_innovation", self.specs["gps_innovation"])
        timing = StateTiming(c.suspect_after_s, c.fail_after_s, c.clear_after_s, c.recover_after_s)
        self.machines = {s: SensorStateMachine(s, timing) for s in SENSORS}
        rs = dict(enter_k=c.enter_k, exit_k=c.exit_k, hard_k=c.hard_k, warmup_s=c.residual_warmup_s)
        d = CrossCheckSpecs()
        self.checks = CrossChecks(CrossCheckSpecs(
            **{k: _with(getattr(d, k), rs) for k in ("gyro", "accel", "imu_pair", "airspeed",
                                                      "baro_alt", "baro_climb", "mag", "gps_vel", "mag_field",
                                                      "accel_slow", "mag_rotation", "gyro_slow",
                                                      "attitude")},
            jump_k=c.jump_k, jump_min_m=c.jump_min_m, mag_gps_heading=c.mag_gps_heading_check,
            mag_rotation_check=c.mag_rotation_check,
            # the scale check keeps its own 5 s warm-up; the thresholds follow the config
            gyro_scale=_with(d.gyro_scale, {k: rs[k] for k in ("enter_k", "exit_k", "hard_k")}),
            gyro_scale_check=c.gyro_scale_check),
            estimator_sensors)
        #: sources that are analytical estimates, not hardware (voting architecture C)
        self.estimate_sources = self.checks.estimate_sources
        self._init_intake()
        self._ever_checked: set = set()
        self._failed_by_residual: Dict[str, bool] = {}
        #: per sensor, the residuals isolation blamed it for since it was last OK, until
        #: it failed: a failed sensor keeps these, not every residual it takes part in
        self._blamed_for: Dict[str, set] = {}
        self._link_reported = False
        self.transitions = 0
        self.last_checks: Dict[str, CheckStatus] = {}
        #: the previous epoch's verdict per sensor (reused while unchanged) and the
        #: masks of each combination of states seen
        self._last_health: Dict[str, SensorHealth] = {}
        self._masks_of: Dict[tuple, Dict[str, int]] = {}
        #: sensors carried over from a monitor this one replaced (carry_over): failed before?
        self._carried: Dict[str, bool] = {}

    def carry_over(self, health: Mapping[str, SensorHealth],
                   previous: Optional["HealthMonitor"] = None) -> None:
        """Seed this monitor with the verdicts of the one it replaces after a link
        dropout (same autopilot boot; the live service's pipeline restart): a sensor that
        had reported stays failed ("lost") while it sends nothing, never ``absent``; a failed
        one keeps its FAILED state until data lets it earn recovery. One failed by a
        cross-check residual recovers only while a cross-check runs (as before the restart).
        ``previous``: the monitor replaced; its learned references (wind, residual offsets
        and σ, ``carry.py``) are kept, so a persisting fault still shows. Without it the
        wind is not seeded from a sensor carried over as failed by a residual (it would
        learn the fault and clear it)."""
        for sensor, h in health.items():
            m = self.machines.get(sensor)
            if m is None or h.state in (HealthState.UNKNOWN, HealthState.ABSENT):
                continue
            failed = h.state in _RETESTED
            if failed:
                m.state, m.reason = HealthState.FAILED, h.reason
                by_residual = bool(h.flags) and all(f in _RESIDUAL_FLAGS for f in h.flags)
                self._failed_by_residual[sensor] = by_residual
                if by_residual:
                    self._ever_checked.add(sensor)
            self._carried[sensor] = failed
        if previous is not None:
            old, new = previous.checks, self.checks
            carry_references(old.checks, new.checks, old.wind, new.wind)
        self.checks.wind.withheld = frozenset(
            s for s, by_res in self._failed_by_residual.items() if by_res)

    def _carried_finding(self, sensor: str, data: bool, now: float, out: List[Finding]) -> None:
        """A carried-over sensor silent since the restart: lost (a hard finding) at once
        if it had failed, else once ``absent_after_s`` has passed (when it would be absent)."""
        if data:
            del self._carried[sensor]  # reporting again: judged as usual from here
            return
        first = self._first_sample_t
        if self._carried[sensor] or (first is not None and now - first >= self.config.absent_after_s):
            out.append(Finding(TIMEOUT, True, f"no {sensor} data since the link came back "
                                              "(it reported before the dropout): lost"))

    # ---------------------------------------------------------------- epoch
    def epoch(self, frame: EpochFrame) -> None:
        if not self.config.enabled:
            return
        now = frame.time_s
        machines = self.machines
        findings: Dict[str, List[Finding]] = {s: [] for s in SENSORS}
        confidence: Dict[str, float] = {}
        has_data: Dict[str, bool] = {}
        for sensor in SENSORS:
            has_data[sensor], confidence[sensor] = self._validate(sensor, now, findings[sensor])
        if HIGH_NOISE in self.innovation.flags_at(now)[0] and has_data["gps"]:
            res = self.innovation.check(now)
            findings["gps"].append(Finding(HIGH_NOISE, False,
                                           f"GPS position noise {res.noise_rms:.1f} m RMS vs "
                                           f"{res.noise_baseline:.1f} m normal"))
        # a lost IMU stream takes accel and gyro with it
        for f in findings["imu"]:
            if f.flag == TIMEOUT:
                for part in ("accel", "gyro"):
                    if not any(x.flag == TIMEOUT for x in findings[part]):
                        findings[part].append(Finding(TIMEOUT, True, "IMU stream lost"))

        suspicious = {s for s in SENSORS if findings[s] or machines[s].state not in _CALM}
        checks = self.checks.evaluate(now, frame.cache, frame.values, frame.diagnostics, suspicious)
        self.last_checks = checks
        verdict = self._isolate(checks, findings)

        # evidence: a sensor with cross-checks recovers only while one of them runs
        checked_now = set()
        for st in checks.values():
            if st.available:
                checked_now.update(st.sources)
        self._ever_checked |= checked_now
        if "accel" in checked_now or "gyro" in checked_now:
            checked_now.add("imu")  # implied by its parts (``_normalise``)
        health: Dict[str, SensorHealth] = {}
        last_health = self._last_health
        withheld = self.checks.wind.withheld
        for sensor in SENSORS:
            m = machines[sensor]
            data = has_data[sensor]
            if self._carried and sensor in self._carried:
                self._carried_finding(sensor, data, now, findings[sensor])
            # (read by the state machine in FAILED / RECOVERING only)
            evidence = m.state not in _RETESTED or sensor in checked_now or \
                sensor not in self._ever_checked or not self._failed_by_residual.get(sensor, False)
            change = m.step(now, data, findings[sensor], evidence)
            if change is None and not data and self._first_sample_t is not None \
                    and now - self._first_sample_t >= self.config.absent_after_s:
                change = m.mark_absent(self._absent_reason(sensor, now))
            if change is not None:
                state, reason = change
                if state is HealthState.OK:
                    self._blamed_for.pop(sensor, None)
                if state is HealthState.FAILED:
                    self._failed_by_residual[sensor] = all(
                        f.flag in _RESIDUAL_FLAGS for f in findings[sensor])
                elif withheld and sensor in withheld and state is HealthState.OK:
                    withheld = self.checks.wind.withheld = withheld - {sensor}
                self.transitions += 1
                extra = {"flags": list(m.flags)}
                if m.flaps:
                    extra["flaps"] = m.flaps
                frame.events.append(HealthEvent(now, sensor, state.value, reason, extra))
            conf = round(min(confidence[sensor], m.probability), 4) if data else 0.0
            h = last_health.get(sensor)
            # the verdict is immutable: the previous one is reused while it holds
            if h is None or h.state is not m.state or h.confidence != conf or \
                    h.flags != m.flags or h.reason != m.reason:
                h = last_health[sensor] = SensorHealth(sensor, m.state, conf, m.flags, m.reason)
            health[sensor] = h
        frame.diagnostics["health"] = health
        if not self._link_reported:
            self._report_low_rate(now, frame)
        while self.link_gaps:
            start, end = self.link_gaps.pop(0)
            frame.events.append(HealthEvent(now, "link", "dropout", (
                f"no telemetry at all for {end - start:.2f} s (from t={start:.2f} s): a dropout "
                "of the link, not a sensor failure; each stream's silence is counted without it"),
                {"start_s": start, "end_s": end}))
        checks_ = self.checks
        coordinated = checks_.coordinated
        frame.diagnostics["health_models"] = {
            "fixed_wing": checks_.vehicle.fixed_wing, "mav_type": checks_.vehicle.mav_type,
            "coordinated": coordinated.holds, "lateral_m_s2": coordinated.lateral_m_s2,
            "coordinated_breaks": coordinated.breaks}
        # the verdict objects themselves (never mutated; ``.as_dict()`` for JSON):
        # turning ~30 of them into dicts every epoch was unread work (bench_replay
        # ratio 0.151 -> 0.159, within run-to-run noise of about that size)
        frame.diagnostics["health_checks"] = checks
        frame.diagnostics["health_isolation"] = verdict
        frame.diagnostics["health_wind_ne_m_s"] = tuple(checks_.wind_ne) if checks_.wind_ne else None
        states = tuple(h.state for h in health.values())
        masks = self._masks_of.get(states)
        if masks is None:
            masks = self._masks_of[states] = bitmask.encode(health)
        values = frame.values
        values.update(masks)
        confs = [h.confidence for s, h in health.items() if has_data[s]]
        values["health_confidence_min"] = min(confs) if confs else None

    def _report_low_rate(self, now: float, frame: EpochFrame) -> None:
        """Once per run: the streams so slow that a lost one cannot be seen within
        ``max_timeout_s`` (their timeout follows their own interval instead). A
        link property, reported as such - not as sensor failures (issue 14)."""
        if self._first_sample_t is None or now - self._first_sample_t < LOW_RATE_AFTER_S:
            return
        self._link_reported = True
        slow = []
        for sensor in SENSORS:
            for stream, v in self.validators[sensor].items():
                med = v.median_interval_s()
                if med is not None and v.timeout_s() > self.config.max_timeout_s + 1e-9:
                    slow.append(f"{sensor}:{stream} {1.0 / med:.1f} Hz (timeout {v.timeout_s():.1f} s)")
        if slow:
            frame.events.append(HealthEvent(now, "link", "low_rate",
                                            "low-rate telemetry: " + ", ".join(slow) +
                                            "; a lost stream is seen after its own timeout",
                                            {"streams": slow}))

    def _absent_reason(self, sensor: str, now: float) -> str:
        waited = now - self._first_sample_t
        if sensor == "mag" and self._mag_placeholders:
            return (f"no magnetometer: {self._mag_placeholders} all-zero field samples and "
                    f"no real one in {waited:.1f} s")
        if sensor == "baro" and self._baro_first:
            return (f"no barometer: {', '.join(self._baro_first)} has not changed since its "
                    f"first sample ({waited:.1f} s): a placeholder field")
        return f"no {sensor} data in {waited:.1f} s while other sensors report: not fitted"

    def _validate(self, sensor: str, now: float, out: List[Finding]) -> Tuple[bool, float]:
        streams = self.validators[sensor]
        if not streams:
            return False, 0.0
        if len(streams) == 1:  # the usual case: one stream, and no flag on it
            for key, v in streams.items():
                if not v.has_data:
                    return False, 0.0
                res = v.flags_at(now)
                if not res[0]:
                    return True, min(1.0, res[1])
                results = [(key, v, res)]
                timed_out = 1 if TIMEOUT in res[0] else 0
        else:  # several streams (a dead first one, VFR_HUD beside SCALED_PRESSURE …)
            results = []
            timed_out = 0
            for k, v in streams.items():
                if v.has_data:
                    res = v.flags_at(now)
                    if TIMEOUT in res[0]:
                        timed_out += 1
                    results.append((k, v, res))
            if not results:
                return False, 0.0
        if timed_out == len(results):
            last = max(r[1].silent_since_s() for r in results)
            out.append(Finding(TIMEOUT, True, f"no {sensor} data for {now - last:.2f} s"))
            return True, 0.0
        conf = 1.0
        for key, v, (flags, c) in results:
            if timed_out and TIMEOUT in flags:
                continue
            conf = min(conf, c)
            if flags:
                r = v.check(now)  # the noise figures, to describe the flag
                for flag in flags:
                    if flag == TIMEOUT:
                        continue
                    out.append(Finding(flag, flag in HARD_FLAGS, _describe(sensor, key, flag, r, v)))
        return True, conf

    def _isolate(self, checks: Dict[str, CheckStatus], findings: Dict[str, List[Finding]]) -> dict:
        """Turn active residuals into findings for the sensor they isolate."""
        active = [n for n, st in checks.items() if st.active]
        if not active:
            return {"sensor": None, "reason": "all cross-checks consistent", "active": []}
        iso_sources = self.checks.isolation_sources
        residual_sources = {n: _normalise(iso_sources.get(n, st.sources)) for n, st in checks.items()}
        absent = {s for s, m in self.machines.items() if m.state is HealthState.ABSENT}
        absent |= {a for a, s in ASPECT_OF.items() if s in absent}
        if absent:  # a sensor the vehicle does not have cannot be the culprit
            residual_sources = {n: tuple(x for x in src if x not in absent)
                                for n, src in residual_sources.items()}
        available = [n for n, st in checks.items() if st.available]
        exit_k = self.config.exit_k
        elevated = [n for n, st in checks.items() if st.available and not st.active
                    and st.z is not None and abs(st.z) >= exit_k]
        indirect = {n for n, src in residual_sources.items() if self.estimate_sources & set(src)}
        # prior knowledge for a second pass: residuals touching an already-doubted
        # sensor stay its own
        doubted = [s for s in SENSORS if self.machines[s].state in
                   (HealthState.SUSPECT, HealthState.FAILED, HealthState.RECOVERING)]
        doubted += [a for a, s in ASPECT_OF.items() if s in doubted]
        # a failed sensor keeps the residuals it was blamed for; one failed by its own
        # data (stuck, timeout, non-finite) keeps all it takes part in (None): its
        # values, rates included, explain any disagreement; so does one carried over
        # failed from a replaced monitor (carry_over: what it was blamed for is unknown)
        blamed = self._blamed_for
        failed = {s: blamed.get(ASPECT_OF.get(s, s)) if self._failed_by_residual.get(
            ASPECT_OF.get(s, s), False) else None for s in doubted
            if self.machines[ASPECT_OF.get(s, s)].state is HealthState.FAILED}
        iso, results = isolate_with_prior(residual_sources, active, available,
                                          self.estimate_sources, doubted, indirect, ("imu",),
                                          elevated, failed, self.checks.weak)
        groups = [active] if iso.sensor is not None else [r[1] for r in results]
        for sensor, names, why in results:
            sensor = ASPECT_OF.get(sensor, sensor)  # ahrs_rate: the AHRS's own
            if sensor not in findings:
                continue  # an estimate or the second IMU: reported, no health state
            if self.machines[sensor].state is not HealthState.FAILED:
                blamed.setdefault(sensor, set()).update(names)  # the cause of its failure
            if any(f.flag == TIMEOUT for f in findings[sensor]):
                continue  # a sensor that sends nothing is judged by its timeout alone
            worst = max((checks[n] for n in names), key=lambda st: abs(st.z or 0.0))
            hard = any(checks[n].hard for n in names)
            findings[sensor].append(Finding("inconsistent", hard,
                                            f"{worst.describe()} ({why})"))
        named = results[0][0] if results else iso.sensor
        first = iso.sensor is not None and named == iso.sensor  # the first pass's verdict
        return {"sensor": ASPECT_OF.get(named, named),
                "architecture": iso.architecture, "candidates": list(iso.candidates),
                "active": active, "reason": iso.reason if first else
                ("; ".join(r[2] for r in results) or iso.reason), "groups": groups}


def _normalise(sources) -> Tuple[str, ...]:
    """The IMU stream is implied by its accelerometer and gyro parts, the AHRS's
    rates by its attitude."""
    # memoised: called for every check several times per epoch, on a few tuples
    try:
        return _NORMALISED[sources]
    except KeyError:
        out = _NORMALISED[sources] = _normalise_uncached(sources)
        return out
    except TypeError:  # unhashable (a list): compute
        return _normalise_uncached(sources)


_NORMALISED: Dict[tuple, Tuple[str, ...]] = {}


def _normalise_uncached(sources) -> Tuple[str, ...]:
    out = list(dict.fromkeys(sources))
    if ("accel" in out or "gyro" in out) and "imu" not in out:
        out.append("imu")
    if "ahrs" in out and AHRS_RATE not in out:
        # the AHRS integrates its rates into its attitude: what sees the attitude
        # sees a rate fault in time too (not the other way round: a rate check
        # cannot see an attitude bias, issue H3)
        out.append(AHRS_RATE)
    return tuple(out)


def _with(spec: ResidualSpec, overrides: dict) -> ResidualSpec:
    import dataclasses
    return dataclasses.replace(spec, **overrides)


def _describe(sensor: str, stream: str, flag: str, r, validator: SignalValidator) -> str:
    if flag == STALE:
        return f"{sensor} ({stream}) stuck: identical values for {validator.repeats} samples"
    if flag == HIGH_NOISE and r.noise_rms is not None and r.noise_baseline is not None:
        return (f"{sensor} ({stream}) noise {r.noise_rms:.3g} RMS, "
                f"{r.noise_rms / max(r.noise_baseline, 1e-12):.1f}x its normal level")
    words = {"non_finite": "non-finite values", "out_of_range": "values out of physical range",
             "high_error_density": "many invalid samples recently"}
    return f"{sensor} ({stream}) {words.get(flag, flag)}"


def build_health(config, estimator_sensors: Optional[Mapping[str, Tuple[str, ...]]] = None
                 ) -> HealthMonitor:
    """The monitor from a full config (``config.health``) or defaults."""
    section = getattr(config, "health", None) if config is not None else None
    return HealthMonitor(section if isinstance(section, HealthConfig) else None, estimator_sensors)
