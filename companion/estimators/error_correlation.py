"""In-flight correlation of the providers' errors, learned against the trusted AHRS.

The blend's inverse-variance mean (:mod:`.selector`) is the minimum-variance mean only
for independent errors. Two providers with errors e_1, e_2 (σ_1 < σ_2) correlated by ρ
combine, by the generalised least-squares mean, with the weight on the worse one

    w_2 ∝ σ_1² − ρ·σ_1·σ_2                                              (GLS, 2 members)

which is ≤ 0 as soon as ρ ≥ σ_1/σ_2: then blending it in only adds its error to the
better one's (derived; ``test_selector``). On the real 10 Hz log the EKF pitch (0.99°)
and ``pitch_fpa_aoa`` (4.5°) correlate 0.29 > 0.22 after the AHRS loss, so their
independent blend (11.5 % fpa weight) was 16 % worse than the EKF alone.

Like the σ scale (:mod:`.sigma_scale`), the correlation is learned while the AHRS is
present and trusted and frozen when it is lost. Per quantity and pair, over the epochs
where both have a value, forgetting means (time constant ``memory_s``) of z_i·z_j, z_i²,
z_j², with z = d/σ the difference d = value − AHRS normalised by the provider's model σ
of that epoch — normalised, because the blend applies ρ to the σ of the epoch
(Σ_ij = ρ·σ_i·σ_j): a stretch where both σ were large (the EKF converging after its
start, 4.6° RMS on the 2.5 Hz decimation of the 10 Hz log) must not set the correlation
of a later one where they are small. The mean error is included: a bias shared by two
providers is what the blend cannot average out.

**The reference's own error.** d_i = e_i − e_A, so E[d_i d_j] = C_ij + σ_A²: the AHRS's
error is common to every pair and raises each measured covariance by its variance (in
the simulator the AHRS has a 0.4° Gauss-Markov error, as large as the EKF's). σ_A² is
not known (the configured ``ahrs_sigma_rad`` is an assumption, 0.57°), but it is the
part every pair shares, so it is estimated as the smallest pair covariance of the
quantity (≥ 0; σ_A² ≤ min C_ij + σ_A² when at least one pair is uncorrelated or
negatively correlated) among the pairs learned over (at least half of) the same stretch
as the longest-learned one, and taken out of every pair's moments (the normalised moments
carry it as σ_A²·E[1/(σ_i σ_j)], tracked alongside). ρ is then clipped to
[0, ``max_rho``]: a negative ρ learned on a short stretch would give the worse provider
*more* weight than its σ claims.
"""

from __future__ import annotations

import math
from typing import Dict, Mapping, Optional, Tuple

from ..physics import wrap_pi

_exp = math.exp


class _PairMoments:
    """Forgetting means over the epochs both providers have a value: z_i·z_j, z_i², z_j²
    and the weights 1/(σ_i σ_j), 1/σ_i², 1/σ_j² a reference variance enters them with."""

    __slots__ = ("ij", "ii", "jj", "w_ij", "w_ii", "w_jj", "weight", "last_t")

    def __init__(self):
        self.ij = self.ii = self.jj = 0.0
        self.w_ij = self.w_ii = self.w_jj = 0.0
        self.weight = 0.0  # effective learning time, s
        self.last_t = None

    def update(self, t: float, e_i: float, e_j: float, s_i: float, s_j: float,
               memory_s: float) -> None:
        """One epoch: the two differences to the reference (rad) and model σ (rad).
        (:meth:`ErrorCorrelation.learn` calls :meth:`step` with the per-provider terms
        formed once; this per-pair form is what the tests compare it with.)"""
        z_i, z_j = e_i / s_i, e_j / s_j
        self.step(t, z_i * z_j, z_i * z_i, z_j * z_j, 1.0 / (s_i * s_j), 1.0 / (s_i * s_i),
                  1.0 / (s_j * s_j), memory_s)

    def step(self, t: float, zij: float, zii: float, zjj: float, wij: float, wii: float,
             wjj: float, memory_s: float, forget: Optional[dict] = None) -> None:
        """:meth:`update` from its products (z_i·z_j, z_i², z_j², 1/(σ_i σ_j), 1/σ_i²,
        1/σ_j²), which :meth:`ErrorCorrelation.learn` forms once per provider where it
        can; ``forget``: interval -> 1 − exp(−dt/memory_s) already computed this epoch."""
        last = self.last_t
        if last is None:
            dt = 0.1
        else:  # min(max(t − last, 0), 1), written out (NaN passes as there)
            dt = t - last
            if dt < 0.0:
                dt = 0.0
            elif dt > 1.0:
                dt = 1.0
        self.last_t = t
        if dt <= 0.0:
            return
        a = None if forget is None else forget.get(dt)
        if a is None:
            a = 1.0 - _exp(-dt / memory_s)
            if forget is not None:
                forget[dt] = a
        weight = self.weight
        if weight == 0.0:
            a = 1.0  # the first epoch is the whole mean so far
        self.ij += a * (zij - self.ij)
        self.ii += a * (zii - self.ii)
        self.jj += a * (zjj - self.jj)
        self.w_ij += a * (wij - self.w_ij)
        self.w_ii += a * (wii - self.w_ii)
        self.w_jj += a * (wjj - self.w_jj)
        weight += dt
        self.weight = memory_s if memory_s < weight else weight  # min(weight + dt, memory_s)

    def common_variance(self) -> float:
        """E[d_i d_j] in rad² (normalised moment over its weight)."""
        return self.ij / self.w_ij if self.w_ij > 0.0 else 0.0

    def rho(self, reference_var: float = 0.0) -> float:
        """ρ of the providers' own errors, ``reference_var`` (rad²) taken out."""
        ij = self.ij - reference_var * self.w_ij
        ii = self.ii - reference_var * self.w_ii
        jj = self.jj - reference_var * self.w_jj
        if ii <= 0.0 or jj <= 0.0:
            return 0.0  # no error of their own left beside the reference's
        return ij / math.sqrt(ii * jj)


class ErrorCorrelation:
    """ρ per (quantity, provider pair), learned while the AHRS is trusted."""

    def __init__(self, memory_s: float = 60.0, min_learn_s: float = 10.0, max_rho: float = 0.95):
        self.memory_s, self.min_learn_s, self.max_rho = memory_s, min_learn_s, max_rho
        self.pairs: Dict[Tuple[str, str, str], _PairMoments] = {}
        self._ref_var: Dict[str, float] = {}  # quantity -> σ_A² estimate, rad²
        #: quantity -> its pairs of ``pairs``, in the same (insertion) order
        self._of_quantity: Dict[str, list] = {}

    def learn(self, t: float, quantity: str, estimates: Mapping[str, Tuple[float, float]],
              reference: float, angle: bool = True) -> None:
        """Feed every pair of the providers in ``estimates`` (name -> (value, model σ),
        rad) one epoch, against the AHRS value ``reference``."""
        errors = []
        isfinite = math.isfinite
        for name in sorted(estimates):
            value, sigma = estimates[name]
            e = value - reference
            if angle:
                e = wrap_pi(e)
            if sigma > 0.0 and isfinite(e) and isfinite(sigma) and sigma * sigma > 0.0:
                z = e / sigma  # (each provider's z, z² and 1/σ² formed once, not per pair)
                errors.append((name, sigma, z, z * z, 1.0 / (sigma * sigma)))
        pairs = self._of_quantity.get(quantity)
        if pairs is None:
            pairs = self._of_quantity[quantity] = []
        memory_s, all_pairs = self.memory_s, self.pairs
        forget: dict = {}  # the pairs' intervals are mostly one: one exp each
        for i, (a, sa, za, zza, wa) in enumerate(errors):
            for b, sb, zb, zzb, wb in errors[i + 1:]:
                key = (quantity, a, b)
                pair = all_pairs.get(key)
                if pair is None:
                    pair = all_pairs[key] = _PairMoments()
                    pairs.append(pair)
                pair.step(t, za * zb, zza, zzb, 1.0 / (sa * sb), wa, wb, memory_s, forget)
        if len(errors) > 1:
            longest = max([p.weight for p in pairs])
            # pairs over the same stretch, and still learning now: a provider valid in
            # a few steady phases only (§2.x gravity) holds a covariance of other flight
            # conditions, and a pair whose provider stopped would hold its old one for
            # the rest of the flight (its weight never decays; review18)
            least = max(self.min_learn_s, 0.5 * longest)
            same = [p.common_variance() for p in pairs if p.last_t == t and p.weight >= least]
            if same:
                self._ref_var[quantity] = max(min(same), 0.0)

    def reference_variance(self, quantity: str) -> float:
        """The AHRS error variance estimated for ``quantity`` (rad², frozen at the loss)."""
        return self._ref_var.get(quantity, 0.0)

    def rho(self, quantity: str, a: str, b: str) -> float:
        """The learned ρ of two providers' errors (0 until learned for ``min_learn_s``)."""
        pair = self.pairs.get((quantity, a, b) if a < b else (quantity, b, a))
        if pair is None or pair.weight < self.min_learn_s:
            return 0.0
        return min(max(pair.rho(self.reference_variance(quantity)), 0.0), self.max_rho)

    def matrix(self, quantity: str, names) -> Optional[Dict[Tuple[str, str], float]]:
        """{(a, b): ρ} for the learned pairs among ``names`` with ρ > 0 (None if none)."""
        out = {}
        names = list(names)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                r = self.rho(quantity, a, b)
                if r > 0.0:
                    out[(a, b)] = out[(b, a)] = r
        return out or None
