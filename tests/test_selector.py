"""The per-quantity provider selector on its own: order, health, switch-up hold,
each switch announced once."""

import pytest

from companion.core import EpochFrame, SensorCache
from companion.estimators.base import Estimate
from companion.estimators.selector import ProviderSelector
from companion.health_types import HealthState, SensorHealth

SENSORS = {"ahrs": ("ahrs",), "ekf": ("imu", "gyro"), "track": ("gps",), "yaw": ("gyro",)}


def _frame(t, failed=()):
    health = {s: SensorHealth(s, HealthState.FAILED) for s in failed}
    return EpochFrame(time_s=t, log_time_s=t, cache=SensorCache(), health=health)


def _selector(hold=1.0):
    return ProviderSelector({"roll": ("ahrs", "ekf", "track", "yaw")}, SENSORS, hold)


def test_first_valid_provider_in_order_wins_and_failed_sensors_are_skipped():
    sel = _selector()
    cands = {"ahrs": Estimate(0.1, 0.01), "ekf": Estimate(0.2, 0.02), "track": Estimate(0.3, 0.03)}
    assert sel.choose("roll", cands, _frame(0.0)) == ("ahrs", cands["ahrs"])
    # the AHRS failed: the EKF; gyro failed too: the EKF needs it, so the track estimator
    assert sel.choose("roll", cands, _frame(0.1, failed=("ahrs",)))[0] == "ekf"
    assert sel.choose("roll", cands, _frame(0.2, failed=("ahrs", "gyro")))[0] == "track"
    assert sel.choose("roll", {}, _frame(0.3)) is None
    assert sel.current["roll"] is None


def test_switch_up_waits_for_the_hold_and_each_switch_is_announced_once():
    sel = _selector(hold=1.0)
    ekf, ahrs = Estimate(0.2, 0.02), Estimate(0.1, 0.01)
    msgs = []
    for i in range(40):  # 0.1 s epochs: EKF only until 1.0 s, then the AHRS comes back
        t = 0.1 * i
        frame = _frame(t)
        cands = {"ekf": ekf} if t < 1.0 else {"ekf": ekf, "ahrs": ahrs}
        name, _ = sel.choose("roll", cands, frame)
        msgs += frame.diagnostics.get("frontend_switches", [])
        if 1.0 <= t < 1.95:
            assert name == "ekf", t  # the better provider must be valid 1 s first
        if t >= 2.05:
            assert name == "ahrs", t
    assert msgs == ["roll: none -> ekf", "roll: ekf -> ahrs"]
    assert sel.switch_count == 2


def test_switch_up_is_immediate_when_the_current_provider_is_gone():
    sel = _selector(hold=5.0)
    sel.choose("roll", {"ekf": Estimate(0.2, 0.02)}, _frame(0.0))
    name, _ = sel.choose("roll", {"ahrs": Estimate(0.1, 0.01)}, _frame(0.1))
    assert name == "ahrs"  # no hold when there is nothing else to keep


def test_unknown_provider_is_rejected():
    with pytest.raises(ValueError, match="unknown provider 'bogus'"):
        ProviderSelector({"roll": ("ahrs", "bogus")}, SENSORS, 1.0)


def test_voting_drops_the_odd_one_out_after_the_hold_and_readmits_it():
    sel = ProviderSelector({"roll": ("ekf", "track", "yaw"), "pitch": ("ekf", "track")},
                           SENSORS, 1.0, vote_k=3.0, vote_hold_s=0.5, vote_readmit_s=2.0)
    msgs, names = [], []
    for i in range(100):  # 0.1 s epochs; the EKF is 10 sigma off between 1 s and 4 s
        t = 0.1 * i
        frame = _frame(t)
        bias = 0.2 if 1.0 <= t < 4.0 else 0.0
        roll = {"ekf": Estimate(0.1 + bias, 0.01), "track": Estimate(0.1, 0.01),
                "yaw": Estimate(0.105, 0.01)}
        names.append(sel.choose("roll", roll, frame)[0])
        sel.choose("pitch", {"ekf": Estimate(0.0, 0.01), "track": Estimate(0.0, 0.01)}, frame)
        msgs += [(round(t, 1), m) for m in frame.diagnostics.get("frontend_switches", [])]
    out = [(t, m) for t, m in msgs if "voted out" in m]
    # after vote_hold_s of disagreement, once per quantity: the EKF is one system
    assert out == [(1.5, "roll: ekf voted out (disagrees with track, yaw)"),
                   (1.5, "pitch: ekf voted out (with roll)")], msgs
    assert names[16:40] == ["track"] * 24
    back = [(t, m) for t, m in msgs if "readmitted" in m]
    # agrees again from 4.0 s: back after vote_readmit_s, roll first; pitch waits for roll
    assert back[0] == (6.0, "roll: ekf readmitted (agrees again)"), msgs
    assert back[1] == (8.0, "pitch: ekf readmitted (agrees again)"), msgs
    assert names[-1] == "ekf"


def test_no_vote_with_two_providers_or_agreement():
    sel = ProviderSelector({"roll": ("ekf", "track", "yaw")}, SENSORS, 1.0, vote_k=3.0)
    for i in range(30):
        frame = _frame(0.1 * i)
        # two disagree, nobody to break the tie; then all three within 3 sigma
        cands = {"ekf": Estimate(0.3, 0.01), "track": Estimate(0.1, 0.01)} if i < 15 else \
            {"ekf": Estimate(0.12, 0.01), "track": Estimate(0.1, 0.01), "yaw": Estimate(0.11, 0.01)}
        assert sel.choose("roll", cands, frame)[0] == "ekf"
    assert sel.vote_count == 0


def test_blend_is_the_inverse_variance_mean_of_the_agreeing_providers():
    sel = ProviderSelector({"heading": ("ekf", "track", "yaw")}, SENSORS, 1.0, vote_k=3.0,
                           blend=True)
    two_pi = 2.0 * 3.141592653589793
    # 359.9° and 0.1° (σ 1 and 2 mrad): the mean wraps; the far-off one is left out
    cands = {"ekf": Estimate(two_pi - 0.002, 0.001), "track": Estimate(0.002, 0.002),
             "yaw": Estimate(1.0, 0.0015)}
    name, est = sel.choose("heading", cands, _frame(0.0))
    w1, w2 = 1 / 0.001 ** 2, 1 / 0.002 ** 2
    expect = (w1 * -0.002 + w2 * 0.002) / (w1 + w2) % two_pi
    assert name == "ekf"  # the blend is built around the lowest σ; the largest weight labels it
    assert est.value == pytest.approx(expect) and est.sigma == pytest.approx((w1 + w2) ** -0.5)


def test_ekf_is_passed_through_where_it_is_not_blended():
    # blend_systems=("heading",): in roll a valid EKF is the output as is (the
    # analytical roll's errors are not independent of it); in heading it is blended
    sel = ProviderSelector({"roll": ("ahrs", "ekf", "track", "yaw"),
                            "heading": ("ahrs", "ekf", "track", "yaw")}, SENSORS, 1.0,
                           vote_k=3.0, blend=True, blend_systems=("heading",))
    cands = {"ekf": Estimate(0.10, 0.02), "track": Estimate(0.12, 0.01), "yaw": Estimate(0.11, 0.01)}
    name, est = sel.choose("roll", cands, _frame(0.0))
    assert name == "ekf" and est == cands["ekf"]
    name, est = sel.choose("heading", cands, _frame(0.0))
    assert 0.10 < est.value < 0.12 and est.sigma < 0.01  # the inverse-variance mean
    sel.choose("roll", {"track": cands["track"], "yaw": cands["yaw"]}, _frame(0.1))
    # without the EKF the analytical providers are blended again
    name, est = sel.choose("roll", {"track": cands["track"], "yaw": cands["yaw"]}, _frame(0.2))
    assert est.value == pytest.approx(0.115) and est.sigma < 0.01


def test_providers_sharing_the_ekf_information_are_not_blended_with_it():
    # "track" stands for roll_track_rate: fed by the GNSS velocity the EKF fuses too
    sel = ProviderSelector({"pitch": ("ahrs", "ekf", "track", "yaw")}, SENSORS, 1.0,
                           vote_k=3.0, blend=True, correlated=("track",))
    cands = {"ekf": Estimate(0.10, 0.02), "track": Estimate(0.12, 0.01), "yaw": Estimate(0.11, 0.02)}
    _, est = sel.choose("pitch", cands, _frame(0.0))
    assert est.value == pytest.approx(0.105)  # EKF and "yaw" only, equal weights
    _, est = sel.choose("pitch", {"track": cands["track"], "yaw": cands["yaw"]}, _frame(0.1))
    w1, w2 = 1 / 0.01 ** 2, 1 / 0.02 ** 2  # without the EKF "track" is blended again
    assert est.value == pytest.approx((w1 * 0.12 + w2 * 0.11) / (w1 + w2))


def test_unchecked_sigma_is_left_out_of_the_blend_while_a_checked_one_is_valid():
    # "track" (σ 0.01) has not been checked against the AHRS yet (not among the
    # voters): with blend_checked_only the checked EKF (σ 0.02) is the output alone,
    # without it the unchecked σ takes 80 % of the weight
    cands = {"ekf": Estimate(0.10, 0.02), "track": Estimate(0.15, 0.01)}
    checked = {"ahrs", "ekf"}
    on = ProviderSelector({"heading": ("ahrs", "track", "ekf", "yaw")}, SENSORS, 1.0, vote_k=3.0,
                          blend=True, blend_checked_only=True)
    off = ProviderSelector({"heading": ("ahrs", "track", "ekf", "yaw")}, SENSORS, 1.0, vote_k=3.0,
                           blend=True, blend_checked_only=False)
    name, est = on.choose("heading", cands, _frame(0.0), checked)
    assert name == "ekf" and est.value == pytest.approx(0.10) and est.sigma == pytest.approx(0.02)
    _, est = off.choose("heading", cands, _frame(0.0), checked)
    assert est.value == pytest.approx(0.14)
    # once checked it is blended again; with no checked provider valid, all are blended
    _, est = on.choose("heading", cands, _frame(0.1), checked | {"track"})
    assert est.value == pytest.approx(0.14)
    _, est = on.choose("heading", {"track": cands["track"], "yaw": Estimate(0.17, 0.01)},
                       _frame(0.2), checked)
    assert est.value == pytest.approx(0.16)


def test_headings_with_a_common_error_are_weighed_by_their_own_part():
    # e_i = c + u_i: σ_ekf² = c² + u_ekf², σ_h² = c² + u_h² with c = 0.03, u_ekf = 0.01,
    # u_h = 0.02. The total σ alike-ish (0.0316 / 0.0361) would weigh them 57 / 43 %;
    # with the common part left out the EKF's own error is 4× smaller in variance: 80 %
    sel = ProviderSelector({"heading": ("ahrs", "track", "ekf")}, SENSORS, 1.0, vote_k=3.0,
                           blend=True)
    c, u_e, u_h = 0.03, 0.01, 0.02
    cands = {"ekf": Estimate(0.10, (c * c + u_e * u_e) ** 0.5),
             "track": Estimate(0.15, (c * c + u_h * u_h) ** 0.5)}
    _, est = sel.choose("heading", cands, _frame(0.0), None, {"ekf": u_e, "track": u_h})
    assert est.value == pytest.approx(0.8 * 0.10 + 0.2 * 0.15)
    # its σ keeps the common part: c² + 1/(1/u_e² + 1/u_h²)
    assert est.sigma == pytest.approx((c * c + 1.0 / (1 / u_e ** 2 + 1 / u_h ** 2)) ** 0.5)
    # a member without its own part given: the plain inverse-variance mean of the σ
    sel2 = ProviderSelector({"heading": ("ahrs", "track", "ekf")}, SENSORS, 1.0, vote_k=3.0,
                            blend=True)
    _, est = sel2.choose("heading", cands, _frame(0.0), None, {"ekf": u_e})
    w1, w2 = 1 / cands["ekf"].sigma ** 2, 1 / cands["track"].sigma ** 2
    assert est.value == pytest.approx((w1 * 0.10 + w2 * 0.15) / (w1 + w2))


def test_common_error_group_with_an_independent_member_is_the_gls_mean():
    # two headings sharing a common error c (own parts u_e, u_h) and a compass heading
    # independent of both: the blend must be the generalised least-squares mean for
    # Σ = c²·11ᵀ + diag(u²) on the pair, σ_m² on the compass (checked against numpy)
    import numpy as np

    sel = ProviderSelector({"heading": ("ahrs", "track", "ekf", "yaw")}, SENSORS, 1.0,
                           vote_k=3.0, blend=True)
    c, u_e, u_h, s_m = 0.03, 0.01, 0.02, 0.04
    values = np.array([0.10, 0.15, 0.12])
    cands = {"ekf": Estimate(values[0], (c * c + u_e * u_e) ** 0.5),
             "track": Estimate(values[1], (c * c + u_h * u_h) ** 0.5),
             "yaw": Estimate(values[2], s_m)}
    _, est = sel.choose("heading", cands, _frame(0.0), None, {"ekf": u_e, "track": u_h})
    cov = np.diag([u_e ** 2, u_h ** 2, s_m ** 2])
    cov[:2, :2] += c * c
    w = np.linalg.solve(cov, np.ones(3))
    assert est.value == pytest.approx(float(w @ values / w.sum()))
    assert est.sigma == pytest.approx(float(1.0 / np.sqrt(w.sum())))
    # the compass gets more weight than the plain inverse-variance mean would give it:
    # the pair's common error cannot be averaged out within the pair
    plain = np.array([1 / e.sigma ** 2 for e in cands.values()])
    assert w[2] / w.sum() > plain[2] / plain.sum()


def test_own_sigma_check_raises_both_own_parts_when_their_difference_is_too_large():
    from companion.estimators.sigma_scale import OwnSigmaCheck

    check = OwnSigmaCheck(memory_s=30.0)
    # honest: differences ~ N(0, 0.01² + 0.02²) keep the factor near 1
    import numpy as np

    rng = np.random.default_rng(3)
    sd = (0.01 ** 2 + 0.02 ** 2) ** 0.5
    for i in range(3000):
        k = check.update(0.1 * i, float(rng.normal(0.0, sd)), 0.01, 0.02)
    assert 1.0 <= k < 1.15
    # a wind gone wrong: the two headings differ by 3× what the own σ claim
    for i in range(3000, 4000):
        k = check.update(0.1 * i, float(rng.normal(0.0, 3.0 * sd)), 0.01, 0.02)
    assert 2.6 < k < 3.4
    # never below 1 (a consistent pair does not shrink the model σ), off with memory 0
    assert OwnSigmaCheck(30.0).update(0.0, 0.0, 0.01, 0.02) == 1.0
    off = OwnSigmaCheck(0.0)
    assert off.update(0.0, 1.0, 0.01, 0.02) == 1.0 and off.update(1.0, 1.0, 0.01, 0.02) == 1.0


def test_two_providers_of_one_measurement_vote_one_quantity_only():
    # §2.7 and the GNSS course are both the GNSS velocity's direction: where a crab the
    # learned wind misses puts both 10 sigma from the EKF, they may vote its heading out
    # (without a compass they are its only check: review21a F1) but not its roll and
    # pitch with it; with a third, independent voter the EKF goes as a system
    sensors = dict(SENSORS, heading_gps_wind=("gps",), heading_gps_course=("gps",))
    order = {"heading": ("ekf", "heading_gps_wind", "heading_gps_course", "yaw"), "roll": ("ekf", "track")}

    def run(same_source, with_yaw):
        sel = ProviderSelector(order, sensors, 1.0, vote_k=3.0, vote_hold_s=0.5,
                               same_source=same_source)
        msgs = []
        for i in range(40):
            frame = _frame(0.1 * i)
            cands = {"ekf": Estimate(1.0, 0.01), "heading_gps_wind": Estimate(1.2, 0.01),
                     "heading_gps_course": Estimate(1.21, 0.01)}
            if with_yaw:
                cands["yaw"] = Estimate(1.2, 0.01)
            sel.choose("heading", cands, frame)
            sel.choose("roll", {"ekf": Estimate(0.0, 0.01), "track": Estimate(0.0, 0.01)}, frame)
            msgs += frame.diagnostics.get("frontend_switches", [])
        return [m for m in msgs if "voted out" in m]

    pair = (("heading_gps_wind", "heading_gps_course"),)
    assert run(pair, with_yaw=False) == [
        "heading: ekf voted out (disagrees with heading_gps_wind, heading_gps_course)"]
    assert run((), with_yaw=False) == [
        "heading: ekf voted out (disagrees with heading_gps_wind, heading_gps_course)",
        "roll: ekf voted out (with heading)"]
    assert run(pair, with_yaw=True)[0] == "heading: ekf voted out (disagrees with heading_gps_wind, yaw)"
