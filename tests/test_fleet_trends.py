"""Fleet health trends (``OUT/fleet.json``, ``fleet.html``) on real simulated flights:
one aircraft whose pitot degrades a little more every flight, one healthy aircraft."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

from companion.batch import run_batch
from companion.fleet.trends import fit_trend, vehicle_keys
from companion.sim import simulate
from companion.sim.scenario import Failure, load_scenario

#: Pa/s of pitot drift added per flight on the degrading aircraft (flight k drifts at
#: +k·STEP from 10 s on: 0 … 7.5 Pa/s, ≈ 0 … 0.12 m/s per s of IAS at 50 m/s, the
#: pitot reading high, as with a blocked drain). None of these flights has an
#: airspeed fault of its own; the trend is what shows it. (With the opposite sign
#: the check's z_p95 over these short flights was 0.9, 3.8, 1.7, 2.1: no trend.)
STEP_PA_S = 2.5
FLIGHTS = 4
DURATION_S = 60


def _flight(sysid: int, day: int, seed: int, drift_pa_s: float, out: Path) -> None:
    base = load_scenario("pattern")
    failures = (Failure(kind="pitot_drift", start_s=10.0, rate=drift_pa_s),) if drift_pa_s else ()
    scenario = base.replace(telemetry=dataclasses.replace(base.telemetry, system_id=sysid),
                            sim=dataclasses.replace(base.sim, start_epoch=f"2026-03-{day:02d}T10:00:00Z"),
                            failures=failures)
    simulate(scenario, duration_s=DURATION_S, seed=seed, out_path=out)


def test_a_growing_airspeed_drift_flags_that_sensor_on_that_vehicle_only(tmp_path):
    logs = tmp_path / "logs"
    for k in range(FLIGHTS):
        # names out of time order on purpose: fleet.json orders by the log's own clock
        _flight(1, 1 + k, 11 + k, STEP_PA_S * k, logs / f"uav1_{FLIGHTS - k}.tlog")
        _flight(2, 1 + k, 21 + k, 0.0, logs / f"uav2_{k}.tlog")
    out = tmp_path / "out"
    run_batch([logs], out, report=False, jobs=2)
    fleet = json.loads((out / "fleet.json").read_text())
    assert set(fleet["vehicles"]) == {"sysid 1", "sysid 2"}
    degrading, healthy = fleet["vehicles"]["sysid 1"], fleet["vehicles"]["sysid 2"]
    assert [Path(f["log"]).name for f in degrading["flights"]] == \
        [f"uav1_{FLIGHTS - k}.tlog" for k in range(FLIGHTS)]
    assert degrading["flagged_sensors"] == ["airspeed"], degrading["flags"]
    assert healthy["flagged_sensors"] == [] and healthy["flags"] == []
    (flag,) = degrading["flags"]
    assert "airspeed~gps_wind z_p95" in flag["evidence"]
    air = next(f for f in degrading["figures"] if f["name"] == "airspeed~gps_wind")
    assert air["trending"] and air["slope_low"] > 0
    assert air["flights_to_threshold"] is not None and air["flights_to_threshold"] <= fleet["horizon_flights"]
    z = [f["checks"]["airspeed~gps_wind"]["z_p95"] for f in degrading["flights"]]
    assert z[-1] > z[0]  # the figure the flag rests on really grew
    # every flight has the new summary.json keys the view is built from
    summary = json.loads((out / "uav1_1" / "summary.json").read_text())
    assert summary["vehicle"]["sysid"] == 1
    assert summary["health_trend"]["thresholds"]["enter_k"] == fleet["vehicles"]["sysid 1"]["flights"][0][
        "thresholds"]["enter_k"]
    page = (out / "fleet.html").read_text()
    assert page.count("data:image/png;base64,") == 2  # one plot per vehicle, embedded
    assert "Trending towards a fault: airspeed" in page


def test_trend_fit_needs_a_rising_slope_that_reaches_the_threshold():
    rising = fit_trend([1.0, 1.6, 2.1, 2.9, 3.4], threshold=5.0, horizon=10)
    assert rising["trending"] and 0 < rising["flights_to_threshold"] < 10
    far = fit_trend([1.0, 1.01, 1.02, 1.03, 1.04], threshold=5.0, horizon=10)
    assert not far["trending"] and far["flights_to_threshold"] > 10  # rising, but 390 flights away
    noisy = fit_trend([1.2, 0.8, 1.5, 0.9, 1.3], threshold=5.0)
    assert not noisy["trending"]
    assert fit_trend([1.0, 2.0, None], threshold=5.0) is None  # too few flights to judge
    assert fit_trend([1.0, 2.0, 3.0, 4.0], threshold=math.nan) is None
    over = fit_trend([4.0, 5.0, 6.0, 7.0], threshold=5.0)
    assert over["trending"] and over["flights_to_threshold"] == 0.0


def test_vehicle_is_the_folder_when_logs_come_from_several():
    recs = [{"log": "fleet/uav1/a.tlog", "sysid": 1}, {"log": "fleet/uav2/b.tlog", "sysid": 1},
            {"log": "fleet/uav2/c.tlog", "sysid": 1}]
    assert vehicle_keys(recs) == ["uav1", "uav2", "uav2"]
    mixed = recs + [{"log": "fleet/uav2/d.tlog", "sysid": 7}]
    assert vehicle_keys(mixed) == ["uav1", "uav2 sysid 1", "uav2 sysid 1", "uav2 sysid 7"]
    assert vehicle_keys([{"log": "x/a.tlog", "sysid": 3}, {"log": "x/b.tlog", "sysid": None}]) == \
        ["sysid 3", "sysid ?"]
