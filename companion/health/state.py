"""Health state of one sensor: ok / suspect / failed / recovering, with reasons.

Falls fast, recovers slowly (the pattern of ArduPilot's ``AP_Airspeed_Health`` and
PX4's AirspeedValidator fail/clear delays), driven only by the epoch time:

* a **hard** finding (timeout, stuck, non-finite, out of range, position jump, an
  isolated residual far past its threshold) fails the sensor at once;
* a **soft** finding (noise, error density, a residual over threshold) must persist
  ``suspect_after_s`` to make it SUSPECT and ``fail_after_s`` to make it FAILED;
* with no finding, SUSPECT returns to OK after ``clear_after_s``; FAILED becomes
  RECOVERING after ``clear_after_s`` and OK only after ``recover_after_s`` more of
  clean data. Any finding while RECOVERING fails it again. Clean time counts only
  while some check that could see the fault runs (``evidence``), or once
  ``retest_after_s`` has passed since the last finding;
* a failure by **timeout alone** ends when the data returns with nothing found: the
  stream is the same sensor's and fresh, there is nothing to re-test (a probation
  held a good GPS out of the EKF for 12 s after a 1 s loss, issue H4), if the sensor
  was OK when it stopped (a dropout while SUSPECT or RECOVERING keeps the slow path:
  the fault being judged is not cleared by a silence). A repeated failure within
  ``flap_window_s`` (an intermittent stream) takes the slow path; a failure later
  than that resets the count of repeats (``flaps``).

The findings themselves carry threshold hysteresis (see ``residuals.py``), so the
time hysteresis here is a second guard against flapping. Every transition returns a
human-readable reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

from ..health_types import HealthState
from .validator_spec import TIMEOUT


@dataclass(frozen=True)
class StateTiming:
    """Delays of the health state machine, seconds."""

    suspect_after_s: float = 0.5
    fail_after_s: float = 3.0
    clear_after_s: float = 2.0
    recover_after_s: float = 10.0
    #: without any running check that could see the fault, a failed sensor is held
    #: this long after its last finding before it may start recovering (re-test)
    retest_after_s: float = 30.0
    #: health probability time constants (confidence): fall fast, rise slowly
    fall_tau_s: float = 0.3
    rise_tau_s: float = 5.0
    #: flapping: a failure within flap_window_s of the previous one doubles the
    #: clean time RECOVERING needs (recover_after_s · 2^flaps, at most max_recover_s)
    flap_window_s: float = 120.0
    max_recover_s: float = 300.0


@dataclass(frozen=True)
class Finding:
    """One reason to doubt a sensor, as judged this epoch."""

    flag: str
    hard: bool
    reason: str


class SensorStateMachine:
    """ok / suspect / failed / recovering (and unknown / absent) of one sensor."""

    def __init__(self, sensor: str, timing: StateTiming = StateTiming()):
        self.sensor = sensor
        self.timing = timing
        self.state = HealthState.UNKNOWN
        self.reason = "no data yet"
        self.probability = 1.0
        self._soft_since: Optional[float] = None
        self._clean_since: Optional[float] = None
        self._time_last: Optional[float] = None
        self._last_finding_s = -float("inf")
        self._last_failure_s = -float("inf")
        self.flags: Tuple[str, ...] = ()
        #: failures that followed the previous one within ``flap_window_s``
        self.flaps = 0
        #: the current failure came from timeouts only (the stream stopped)
        self._timed_out_only = False

    def step(self, now_s: float, has_data: bool, findings: Sequence[Finding],
             evidence: bool = True) -> Optional[Tuple[HealthState, str]]:
        """Advance to ``now_s``; returns ``(new_state, reason)`` on a transition.

        ``evidence=False`` says no check that could see this sensor's fault runs
        now (its cross-checks are all unavailable, e.g. the magnetometer check in
        a steep turn): the absence of findings then proves nothing, so a failed
        or recovering sensor does not count clean time."""
        t = self.timing
        last = self._time_last
        self._time_last = now_s
        if not findings and self.state is HealthState.OK:
            # the usual epoch (8 sensors × every epoch): what the general path below
            # does for a healthy sensor with nothing found, without its branches
            self.flags = ()
            if last is not None:
                dt = now_s - last  # min(max(dt, 0.0), 1.0), NaN passing through
                dt = 0.0 if dt < 0.0 else (1.0 if dt > 1.0 else dt)
                if dt:
                    self.probability += (dt / (t.rise_tau_s + dt)) * (1.0 - self.probability)
                else:
                    self.probability += 0.0
            else:
                self.probability += 0.0
            self._soft_since = None
            if self._clean_since is None:
                self._clean_since = now_s
            return None
        dt = 0.0 if last is None else min(max(now_s - last, 0.0), 1.0)
        if findings:
            self.flags = tuple(dict.fromkeys(f.flag for f in findings))
            hard = [f for f in findings if f.hard]
            soft = [f for f in findings if not f.hard]
            target_p, tau = 0.0, t.fall_tau_s
        else:  # the usual epoch: nothing to sort
            self.flags = hard = soft = ()
            target_p, tau = 1.0, t.rise_tau_s
        self.probability += (dt / (tau + dt)) * (target_p - self.probability) if dt else 0.0

        if not findings:
            self._soft_since = None
            if not evidence and self.state in (HealthState.FAILED, HealthState.RECOVERING) \
                    and now_s - self._last_finding_s < t.retest_after_s:
                self._clean_since = None
                return None
            if self._clean_since is None:
                self._clean_since = now_s
        else:
            self._clean_since = None
            self._last_finding_s = now_s
            if self._timed_out_only and any(f.flag != TIMEOUT for f in findings):
                self._timed_out_only = False  # another fault while failed: the slow path
            if soft and self._soft_since is None:
                self._soft_since = now_s

        state = self.state
        if state in (HealthState.UNKNOWN, HealthState.ABSENT):
            if hard:
                return self._go(HealthState.FAILED, _join(hard))
            if has_data:
                return self._go(HealthState.OK, "data received and valid")
            return None
        if hard:
            if state is not HealthState.FAILED:
                return self._go(HealthState.FAILED, _join(hard))
            self.reason = _join(hard)
            return None
        if soft:
            held = now_s - self._soft_since
            if state is HealthState.OK and held >= t.suspect_after_s:
                return self._go(HealthState.SUSPECT, _join(soft))
            if state is HealthState.SUSPECT and held >= t.fail_after_s:
                return self._go(HealthState.FAILED, f"{_join(soft)} for {held:.1f} s")
            if state is HealthState.RECOVERING:
                return self._go(HealthState.FAILED, f"fault returned while recovering: {_join(soft)}")
            return None
        if state is HealthState.FAILED and self._timed_out_only and has_data and not self.flaps:
            return self._go(HealthState.OK, "data back after a timeout, valid")
        clean = now_s - self._clean_since
        if state is HealthState.SUSPECT and clean >= t.clear_after_s:
            return self._go(HealthState.OK, f"consistent again for {clean:.1f} s")
        if state is HealthState.FAILED and clean >= t.clear_after_s:
            return self._go(HealthState.RECOVERING, f"no fault seen for {clean:.1f} s")
        if state is HealthState.RECOVERING and clean >= t.clear_after_s + self.recover_s():
            return self._go(HealthState.OK, f"healthy for {clean:.1f} s")
        return None

    def recover_s(self) -> float:
        """Clean time RECOVERING needs after ``clear_after_s``: doubled per flap."""
        t = self.timing
        return min(t.recover_after_s * 2.0 ** self.flaps, max(t.max_recover_s, t.recover_after_s))

    def mark_absent(self, reason: str) -> Optional[Tuple[HealthState, str]]:
        """The vehicle has no such sensor: UNKNOWN -> ABSENT (data arriving later
        makes it OK through the usual first-data path)."""
        if self.state is not HealthState.UNKNOWN:
            return None
        return self._go(HealthState.ABSENT, reason)

    def _go(self, state: HealthState, reason: str):
        if state is HealthState.FAILED and self._time_last is not None:
            if self._time_last - self._last_failure_s > self.timing.flap_window_s:
                self.flaps = 0  # not a repeat: an early flap does not cost the flight the fast path
            else:
                self.flaps += 1
                reason += (f" (repeated failure #{self.flaps + 1} within "
                           f"{self.timing.flap_window_s:.0f} s: recovery now needs "
                           f"{self.timing.clear_after_s + self.recover_s():.0f} s clean)")
            self._last_failure_s = self._time_last
        if state is HealthState.FAILED:
            # from OK only: a dropout while SUSPECT/RECOVERING must not skip the re-test
            # of the fault that was being judged (the timeout masks its residuals)
            self._timed_out_only = self.state is HealthState.OK and bool(self.flags) and \
                all(f == TIMEOUT for f in self.flags)
        self.state = state
        self.reason = reason
        if state in (HealthState.FAILED, HealthState.SUSPECT):
            self._clean_since = None
        return state, reason


def _join(findings: Sequence[Finding]) -> str:
    return "; ".join(dict.fromkeys(f.reason for f in findings))
