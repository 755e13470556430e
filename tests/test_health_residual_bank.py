"""The attitude vote's array residuals equal one LearnedResidual per axis (issue 15).

On the real ArduPlane log (plain and with the AHRS lost at 60 s, which makes pairs
vanish and come back): every ResidualBank update is captured, replayed through
scalar LearnedResiduals with the same inputs, and the verdicts compared bit for bit;
the array fold is compared with ``checkbase.fold`` on the scalar statuses.
"""

import math

import numpy as np
import pytest

from companion.health import attitude_vote
from companion.health.checkbase import fold
from companion.health.residuals import LearnedResidual, ResidualBank, wrap_pi_array
from companion.physics import wrap_pi
from companion.replay import replay_log

from real_data import ALFA_TLOG, require


def _same(a, b) -> bool:
    """Equal bits (None == NaN on the array side)."""
    if a is None:
        return b is None or (isinstance(b, float) and math.isnan(b))
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


@pytest.fixture(scope="module", params=[(), ("ahrs:loss@60:120",)], ids=["plain", "ahrs_loss"])
def captured(request, tmp_path_factory):
    require(ALFA_TLOG)
    calls, folds = [], []
    update, fold_arrays = ResidualBank.update, attitude_vote.AttitudeVote._fold

    def spy_update(self, time_s, residual, sigma, learn):
        st = update(self, time_s, residual, sigma, learn)
        calls.append((self.spec, time_s, residual.copy(), sigma.copy(), learn.copy(), st))
        return st

    def spy_fold(self, keys, st):
        out = fold_arrays(self, keys, st)
        folds.append(({k: self.rows[k] for k in keys}, out))
        return out

    mp = pytest.MonkeyPatch()
    mp.setattr(ResidualBank, "update", spy_update)
    mp.setattr(attitude_vote.AttitudeVote, "_fold", spy_fold)
    try:
        replay_log(ALFA_TLOG, tmp_path_factory.mktemp("bank"), injections=list(request.param))
    finally:
        mp.undo()
    return calls, folds


def test_bank_rows_equal_scalar_residuals_on_the_real_log(captured):
    calls, folds = captured
    assert len(calls) > 1000 and calls[-1][2].size >= 9  # several pairs, every epoch
    scalar, statuses = [], []
    compared = 0
    for spec, t, res, sig, learn, st in calls:
        while len(scalar) < res.size:
            scalar.append(LearnedResidual(f"r{len(scalar)}", spec))
        row_status = []
        for i, part in enumerate(scalar):
            r = None if math.isnan(res[i]) else float(res[i])
            s = part.update(t, r, float(sig[i]), bool(learn[i]))
            row_status.append(s)
            assert _same(s.residual, float(st.residual[i]))
            assert _same(s.sigma, float(st.sigma[i])) and _same(s.z, float(st.z[i]))
            assert (s.active, s.hard, s.ready) == (bool(st.active[i]), bool(st.hard[i]),
                                                   bool(st.ready[i]))
            compared += s.residual is not None
        statuses.append(row_status)
    assert compared > 10000
    # the array fold == checkbase.fold of the scalar statuses (same order of keys)
    for (rows, out), row_status in zip(folds, statuses):
        assert list(out) == list(rows)
        for key, row in rows.items():
            parts = row_status[row:row + 3]
            for axis, p in zip(attitude_vote.AXES, parts):
                p.name = f"{key}.{axis}"
            ref = fold(key, out[key].sources, parts, "rad")
            assert out[key] == ref, key


def test_vector_wrap_is_the_scalar_wrap():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-50, 50, 20000), rng.normal(0, 1e-6, 100),
                        [math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 3 * math.pi, 0.0, -0.0,
                         1e300, math.nan]])
    got = wrap_pi_array(x)
    for v, g in zip(x.tolist(), got.tolist()):
        w = wrap_pi(v) if math.isfinite(v) else math.nan
        assert _same(w, g), v
