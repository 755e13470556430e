"""Scenarios as TOML: the built-ins load, mistakes are named, and the CLI works."""

from __future__ import annotations

import json

import numpy as np
import pytest

from companion.sim import ScenarioError, builtin_names, load_scenario, read_truth_csv
from companion.sim.scenario import scenario_from_dict


def test_every_builtin_loads_and_validates():
    names = builtin_names()
    for expected in ("pattern", "turns_calm", "px4_highrate", "rpm_reduction", "ahrs_loss",
                     "sensor_failures"):
        assert expected in names
    for name in names:
        sc = load_scenario(name)
        assert sc.name == name and sc.manoeuvres


def test_pattern_covers_the_required_manoeuvres():
    sc = load_scenario("pattern")
    kinds = {m.kind for m in sc.manoeuvres}
    assert {"level", "turn", "climb", "descent", "throttle", "rpm_reduction", "pattern"} <= kinds
    banks = [m.bank_deg for m in sc.manoeuvres if m.kind == "turn"]
    assert min(banks) <= 15.0 and max(banks) >= 45.0
    assert sc.atmosphere.turbulence != "calm" and len(sc.atmosphere.wind) >= 2


def test_imu_rates_cover_10hz_and_100hz_plus():
    rates = {load_scenario(n).telemetry.imu_hz for n in builtin_names()}
    assert 10.0 in rates and max(rates) >= 100.0


@pytest.mark.parametrize("data, key", [
    ({"telemetry": {"imu_hz": 10.0, "bogus": 1}}, "bogus"),
    ({"telemetry": {"imu_hz": 33.0}}, "imu_hz"),
    ({"telemetry": {"profile": "inav"}}, "profile"),
    ({"atmosphere": {"turbulence": "hurricane"}}, "turbulence"),
    ({"manoeuvre": [{"kind": "loop"}]}, "kind"),
    ({"failure": [{"kind": "gps_outage"}]}, "start_s"),
    ({"failure": [{"kind": "engine_fire", "start_s": 1.0}]}, "kind"),
    ({"initial": {"alt_msl_m": "high"}}, "alt_msl_m"),
    ({"manoeuvre": []}, "manoeuvre"),
    ({"sim": {"integration_hz": 200.0, "control_hz": 30.0}}, "control_hz"),
])
def test_mistakes_are_scenario_errors_naming_the_key(data, key):
    with pytest.raises(ScenarioError, match=key):
        scenario_from_dict(data)


def test_unknown_scenario_name_lists_builtins():
    with pytest.raises(ScenarioError, match="pattern"):
        load_scenario("no_such_scenario")


def test_toml_file_scenario(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text("""
name = "mine"
[telemetry]
imu_hz = 20.0
[[manoeuvre]]
kind = "turn"
bank_deg = 20.0
turn_deg = 45.0
[[failure]]
kind = "ahrs_loss"
start_s = 2.0
""")
    sc = load_scenario(path)
    assert sc.telemetry.imu_hz == 20.0 and sc.manoeuvres[0].bank_deg == 20.0
    assert sc.failures[0].duration_s is None and sc.failures[0].active(1e6)


def test_cli_writes_tlog_and_truth(tmp_path, capsys):
    from companion.cli import main

    out = tmp_path / "cli.tlog"
    rc = main(["simulate", "--scenario", "turns_calm", "--duration", "6", "--seed", "2",
               "--out", str(out)])
    assert rc == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["messages"]["RAW_IMU"] == 300  # 50 Hz for 6 s
    truth = read_truth_csv(tmp_path / "cli.truth.csv")
    assert len(truth["time_boot_s"]) == 300
    assert np.all(np.diff(truth["time_boot_s"]) > 0)


def test_cli_bad_scenario_is_an_error_not_a_crash(tmp_path):
    from companion.cli import main

    assert main(["simulate", "--scenario", "nope", "--out", str(tmp_path / "x.tlog")]) == 2
    assert main(["simulate", "--duration", "-5", "--out", str(tmp_path / "x.tlog")]) == 2
    bad = tmp_path / "broken.toml"
    bad.write_text("name = [unclosed")
    assert main(["simulate", "--scenario", str(bad), "--out", str(tmp_path / "x.tlog")]) == 2
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["simulate", "--duration", "1", "--out", str(blocker / "x.tlog")]) == 1


def test_optional_aoa_ssa_stream(tmp_path):
    import dataclasses

    from pymavlink import mavutil

    from companion.sim import simulate

    sc = load_scenario("turns_calm")
    sc = sc.replace(telemetry=dataclasses.replace(sc.telemetry, aoa_ssa_hz=10.0))
    res = simulate(sc, duration_s=8.0, seed=1, out_path=tmp_path / "aoa.tlog")
    assert res.message_counts["AOA_SSA"] == 80
    conn = mavutil.mavlink_connection(str(res.tlog_path))
    msgs = []
    while True:
        m = conn.recv_match(type="AOA_SSA")
        if m is None:
            break
        msgs.append(m)
    truth = read_truth_csv(res.truth_path)
    t = np.array([m.time_usec for m in msgs]) / 1e6
    err = np.array([m.AOA for m in msgs]) - np.interp(t, truth["time_boot_s"], truth["aoa_deg"])
    assert np.std(err) < 0.6 and abs(np.mean(err)) < 0.2
    assert "AOA_SSA" not in simulate("turns_calm", duration_s=2.0,
                                     out_path=tmp_path / "no.tlog").message_counts


def test_flight_into_terrain_is_a_clear_error(tmp_path):
    from companion.cli import main
    from companion.sim import Manoeuvre, simulate
    from companion.sim.flight import FlightError

    sc = load_scenario("turns_calm").replace(
        initial=dataclasses_replace(load_scenario("turns_calm").initial, alt_msl_m=480.0),
        manoeuvres=(Manoeuvre(kind="descent", alt_m=0.0, throttle=0.0),))
    with pytest.raises(FlightError, match="ground"):
        simulate(sc, duration_s=120.0, out_path=tmp_path / "crash.tlog")
    toml = tmp_path / "crash.toml"
    toml.write_text('[initial]\nalt_msl_m = 480.0\n[[manoeuvre]]\nkind = "descent"\n'
                    'alt_m = 0.0\nthrottle = 0.0\n')
    assert main(["simulate", "--scenario", str(toml), "--duration", "120",
                 "--out", str(tmp_path / "c.tlog")]) == 2


def dataclasses_replace(obj, **kw):
    import dataclasses

    return dataclasses.replace(obj, **kw)


def test_cli_lists_builtins_and_needs_out(capsys):
    from companion.cli import main

    assert main(["simulate", "--list"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in builtin_names())
    assert main(["simulate"]) == 2
