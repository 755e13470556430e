"""``HealthMonitor.carry_over``: a monitor that replaces another after a link dropout
(the live service's pipeline restart) keeps what the old one knew. A sensor that had
reported and sends nothing after the restart is failed (lost), never ``absent`` (a
vehicle without one). Real ALFA samples: the first 40 s, then a fresh pipeline fed
the rest with the GPS gone."""

from __future__ import annotations

from companion.chain import SampleChain
from companion.health_types import HealthState
from companion.replay import open_input
from companion.samples import GpsSample
from real_data import ALFA_TLOG, needs


def _samples():
    _source, batches, _stats = open_input(ALFA_TLOG)
    return [s for batch in batches for s in batch]


def _run(chain, samples):
    snaps = [snap for s in samples for snap in chain.push(s)]
    return snaps + chain.flush()


def _after_restart(carry: bool):
    samples = _samples()
    t0 = samples[0].time_s
    first = SampleChain()
    before = _run(first, [s for s in samples if s.time_s < t0 + 40.0])
    health = before[-1].health
    second = SampleChain()
    if carry:
        second.core.components[-1].carry_over(health)
    rest = [s for s in samples if t0 + 50.0 <= s.time_s < t0 + 80.0 and not isinstance(s, GpsSample)]
    return health, _run(second, rest)


@needs(ALFA_TLOG)
def test_a_sensor_silent_after_a_restart_is_lost_not_absent():
    health, after = _after_restart(carry=True)
    assert health["gps"].state is HealthState.OK  # it had reported
    gps_events = [e for snap in after for e in snap.events if e.sensor == "gps"]
    assert [e.state for e in gps_events] == ["failed"], gps_events
    assert "since the link came back" in gps_events[0].reason
    assert after[-1].health["gps"].state is HealthState.FAILED
    # the sensors still reporting are judged as usual
    assert after[-1].health["imu"].state is HealthState.OK


@needs(ALFA_TLOG)
def test_without_the_carry_over_the_same_gps_would_read_absent():
    _health, after = _after_restart(carry=False)
    assert after[-1].health["gps"].state is HealthState.ABSENT  # what the service said before


@needs(ALFA_TLOG)
def test_a_sensor_failed_before_a_restart_must_earn_its_recovery_when_data_returns():
    samples = _samples()
    t0 = samples[0].time_s
    first = SampleChain()
    # the GPS stops 20 s in: failed (timed out) by 40 s
    before = _run(first, [s for s in samples if s.time_s < t0 + 40.0
                          and not (isinstance(s, GpsSample) and s.time_s >= t0 + 20.0)])
    assert before[-1].health["gps"].state is HealthState.FAILED
    second = SampleChain()
    second.core.components[-1].carry_over(before[-1].health)
    after = _run(second, [s for s in samples if t0 + 50.0 <= s.time_s < t0 + 110.0])
    states = [e.state for snap in after for e in snap.events if e.sensor == "gps"]
    assert after[0].health["gps"].state is HealthState.FAILED  # at once, not unknown
    # back through recovering (clean time with data), never straight to ok
    assert states and states[0] == "recovering", states


def _residual_restart(spec: str, with_previous: bool):
    """An airspeed failed by its cross-check residual (a pitot bias from 20 s), the
    pipeline restarted at 60 s (2 s gap) with the verdicts carried over."""
    from companion.inject import parse_injection
    samples = _samples()
    t0 = samples[0].time_s
    first = SampleChain(injections=[parse_injection(spec)])
    first.injector.set_log_start(t0)
    before = _run(first, [s for s in samples if s.time_s < t0 + 60.0])
    assert before[-1].health["airspeed"].state is HealthState.FAILED
    assert before[-1].health["airspeed"].flags == ("inconsistent",)
    second = SampleChain(injections=[parse_injection(spec)])
    second.injector.set_log_start(t0)
    previous = first.core.components[-1] if with_previous else None
    second.core.components[-1].carry_over(before[-1].health, *([previous] if previous else []))
    after = _run(second, [s for s in samples if s.time_s >= t0 + 62.0])
    events = [(e.time_s - t0, e.state) for snap in after for e in snap.events
              if e.sensor == "airspeed"]
    return events, after


@needs(ALFA_TLOG)
def test_a_sensor_failed_by_a_residual_stays_failed_while_its_fault_persists():
    # with the references of the monitor it replaces (what the service passes): the
    # learned wind still shows the bias, as one monitor all along does (stays failed)
    events, after = _residual_restart("airspeed:bias=8@20", with_previous=True)
    assert events == [], events
    assert after[-1].health["airspeed"].state is HealthState.FAILED


@needs(ALFA_TLOG)
def test_a_sensor_failed_by_a_residual_recovers_when_its_fault_ends_as_one_monitor_does():
    events, _after = _residual_restart("airspeed:bias=8@20:90", with_previous=True)
    # one monitor all along: recovering at 92.9 s, ok at 102.9 s (the same times)
    assert [s for _t, s in events] == ["recovering", "ok"], events
    assert 90.0 < events[0][0] < 96.0, events


@needs(ALFA_TLOG)
def test_without_the_old_references_a_residual_failure_is_not_cleared_by_a_fresh_wind():
    # the fresh wind is not seeded from the failed airspeed: no cross-check can clear
    # it, only the state machine's 30 s retest (before: recovering 2 s after the
    # restart, the wind having learned the bias)
    events, _after = _residual_restart("airspeed:bias=8@20", with_previous=False)
    assert events and events[0][1] == "recovering", events
    assert events[0][0] >= 62.0 + 30.0, events
