"""End to end on the real ArduPlane log: no false alarm over the whole flight (engine
cut at ~116 s included); an injected pitot blockage (airspeed:stuck) is detected,
isolated, and the estimators that need airspeed stop producing values."""

import pytest

from companion.config import load_config
from companion.health_types import SENSORS
from companion.chain import SampleChain
from companion.inject import parse_injections

from real_data import ALFA_TLOG as LOG, require


@pytest.fixture(scope="module")
def samples():
    from mavlink_bridge.decode import Decoder
    from mavlink_bridge.logs import open_log

    decoder, out = Decoder(), []
    source = open_log(require(LOG))
    for msg, log_time in source:
        out.extend(decoder.decode(msg, log_time))
    source.close()
    return out


def replay(samples, injections=()):
    chain = SampleChain(load_config(), parse_injections(injections))
    snaps = []
    for s in samples:
        snaps.extend(chain.push(s))
    snaps.extend(chain.flush())
    return chain, snaps


def test_real_log_has_no_false_alarm(samples):
    chain, snaps = replay(samples)
    assert snaps[-1].time_s - snaps[0].time_s > 120  # the whole flight, engine cut included
    alarms = [e for s in snaps for e in s.events if e.state in ("suspect", "failed")]
    assert alarms == []
    assert not chain.core.errors
    last = snaps[-1]
    assert last.values["health_failed_mask"] == 0
    assert {h.state.value for h in last.health.values()} <= {"ok"}


def test_injected_pitot_blockage_is_detected_isolated_and_airspeed_dropped(samples):
    start_rel = 60.0
    chain, snaps = replay(samples, [f"airspeed:stuck@{start_rel}"])
    t_fault = chain.injector.log_start_s() + start_rel
    alarms = [e for s in snaps for e in s.events
              if e.state in ("suspect", "failed") and e.time_s >= t_fault]
    assert alarms, "pitot blockage not detected"
    first = alarms[0]
    assert first.sensor == "airspeed" and first.state == "failed"  # isolated, hard
    assert first.time_s - t_fault < 1.0
    assert "stuck" in first.reason
    # nothing else is blamed, and no alarm before the fault
    assert {e.sensor for e in alarms} == {"airspeed"}
    assert not [e for s in snaps for e in s.events
                if e.state in ("suspect", "failed") and e.time_s < t_fault]
    frontend = [c for c in chain.core.components if hasattr(c, "sensors_of")][0]
    needs_airspeed = [n for n, sensors in frontend.sensors_of.items()
                      if "airspeed" in sensors and n in chain.core.registry]
    assert needs_airspeed  # e.g. pitch_fpa_aoa (§2.2), roll_mag_heading_rate (§2.5)
    later = [s for s in snaps if s.time_s > first.time_s + 0.5]
    assert later
    bit = 1 << SENSORS.index("airspeed")
    for s in later:
        assert s.health["airspeed"].state.value in ("failed", "recovering")
        assert int(s.values["health_failed_mask"]) & bit
        for name in needs_airspeed:  # estimators stop using the failed sensor
            assert s.values.get(name) is None, (name, s.time_s)
    before = [s for s in snaps if t_fault - 20 < s.time_s < t_fault]
    for name in needs_airspeed:  # they did run before the fault
        assert any(s.values.get(name) is not None for s in before), name
