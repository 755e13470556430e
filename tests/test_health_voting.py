"""Isolation by structured residuals: Kosacki & Tomczyk Figure 1 architectures A, B, C."""

from companion.health.voting import architecture_of, isolate, vote_three


def test_architecture_a_two_of_three_names_the_faulty_one():
    vals = {"ahrs1": 0.10, "ahrs2": 0.11, "ahrs3": 0.45}
    tol = {("ahrs1", "ahrs2"): 0.05, ("ahrs1", "ahrs3"): 0.05, ("ahrs2", "ahrs3"): 0.05}
    iso = vote_three(vals, tol)
    assert iso.sensor == "ahrs3" and iso.architecture == "A"
    assert set(iso.active) == {"ahrs1~ahrs3", "ahrs2~ahrs3"}
    assert vote_three({"a": 1.0, "b": 1.01, "c": 0.99}, {("a", "b"): 0.1, ("a", "c"): 0.1,
                                                       ("b", "c"): 0.1}).sensor is None


def test_architecture_b_estimate_arbitrates_between_two_hardware():
    tol = {("gps", "airspeed_gs"): 1.0, ("gps", "est"): 1.0, ("airspeed_gs", "est"): 1.0}
    # the estimate agrees with gps -> the other hardware source is isolated
    iso = vote_three({"gps": 20.0, "airspeed_gs": 26.0, "est": 20.3}, tol, estimates={"est"})
    assert iso.sensor == "airspeed_gs" and iso.architecture == "B"
    # the estimate itself is the odd one out -> it is named (no hardware blamed)
    iso = vote_three({"gps": 20.0, "airspeed_gs": 20.2, "est": 25.0}, tol, estimates={"est"})
    assert iso.sensor == "est"


def test_architecture_c_estimate_flags_the_only_hardware():
    sources = {"ahrs~pitch_accel": ("ahrs", "pitch_accel")}
    iso = isolate(sources, ["ahrs~pitch_accel"], sources, estimates={"pitch_accel"})
    assert iso.sensor == "ahrs" and iso.architecture == "C"
    assert "estimate flags" in iso.reason
    assert architecture_of({"ahrs", "pitch_accel"}, {"pitch_accel"}) == "C"


def test_two_hardware_without_arbiter_cannot_isolate():
    sources = {"imu0~imu1": ("imu0", "imu1")}
    iso = isolate(sources, ["imu0~imu1"], sources)
    assert iso.sensor is None and "cannot tell" in iso.reason


def test_structured_residuals_across_quantities():
    # the health monitor's real signature table (subset): airspeed fault
    sources = {
        "airspeed~gps_wind": ("airspeed", "gps", "ahrs"),
        "baro~gps_alt": ("baro", "gps"),
        "gps_pos~vel": ("gps",),
        "gyro~ahrs_rate": ("gyro", "ahrs"),
        "ahrs~pitch_accel": ("ahrs", "pitch_accel", "accel", "airspeed"),
    }
    iso = isolate(sources, ["airspeed~gps_wind"], sources, estimates={"pitch_accel"})
    assert iso.sensor == "airspeed"  # gps and ahrs are exonerated by quiet residuals
    iso = isolate(sources, ["airspeed~gps_wind", "gps_pos~vel"], sources)
    assert iso.sensor == "gps"  # a GPS velocity scale error fires both
    iso = isolate(sources, ["gyro~ahrs_rate", "baro~gps_alt"], sources)
    assert iso.sensor is None and "no common source" in iso.reason  # two faults
