"""In-flight σ calibration of each provider against the trusted AHRS.

A provider's model σ (propagated input noise + a model floor) misses what the
model cannot see: a 2.5 Hz IMU or 4 Hz GPS differentiated over 1.5 s, ground speed
standing in for a missing airspeed, sideslip in a "coordinated" turn. Voting and
blending (:mod:`.selector`) need σ to be honest, so while the hardware AHRS is
present and trusted each provider's normalised error z = (value − AHRS)/σ is
tracked (exponentially forgetting mean of z², time constant ``memory_s``) and the
σ handed to the selector is σ·√E[z²] (clipped to [``min_scale``, ``max_scale``]).
When the AHRS is lost the scale freezes at what it learned: the providers keep the
uncertainty they showed while it could still be checked. The same idea as the
compass and §2.2 calibrations, learned against the same reference.
"""

from __future__ import annotations

import math
from typing import Dict, Optional

from ..physics import wrap_pi
from .base import Estimate, _new_estimate

_exp = math.exp


class SigmaScale:
    """Running √E[z²] of one provider's error against the AHRS (1 until learned)."""

    __slots__ = ("mean_z2", "weight", "last_t")

    def __init__(self):
        self.mean_z2 = 1.0
        self.weight = 0.0  # effective learning time, s
        self.last_t = None

    def update(self, t: float, err: float, sigma: float, memory_s: float, angle: bool) -> None:
        if not (sigma > 0.0 and math.isfinite(err)):
            return
        dt = 0.1 if self.last_t is None else min(max(t - self.last_t, 0.0), 1.0)
        self.last_t = t
        if dt <= 0.0:
            return
        z = (wrap_pi(err) if angle else err) / sigma
        a = 1.0 - _exp(-dt / memory_s)
        self.mean_z2 += a * (min(z * z, 1e4) - self.mean_z2)  # one outlier counts ≤ 100σ
        self.weight = min(self.weight + dt, memory_s)


class SigmaCalibrator:
    """σ scales per (quantity, provider), learned while the AHRS is trusted."""

    def __init__(self, memory_s: float = 60.0, min_learn_s: float = 10.0,
                 min_scale: float = 0.5, max_scale: float = 100.0):
        self.memory_s, self.min_learn_s = memory_s, min_learn_s
        self.min_scale, self.max_scale = min_scale, max_scale
        self.scales: Dict[str, SigmaScale] = {}

    def learn(self, t: float, key: str, value: float, sigma: float, reference: float,
              angle: bool = True) -> None:
        scale = self.scales.get(key)
        if scale is None:
            scale = self.scales[key] = SigmaScale()
        scale.update(t, value - reference, sigma, self.memory_s, angle)

    def learn_factor(self, t: float, key: str, value: float, sigma: float,
                     reference: Optional[float], angle: bool = True) -> float:
        """:meth:`learn` (unless ``reference`` is None), then :meth:`factor`: one lookup."""
        scale = self.scales.get(key)
        if reference is not None:
            if scale is None:
                scale = self.scales[key] = SigmaScale()
            scale.update(t, value - reference, sigma, self.memory_s, angle)
        return self._factor(scale)

    def scaled(self, t: float, candidates, keys, reference: Optional[float],
               angle: bool = True, unscaled: str = "ahrs") -> dict:
        """:meth:`learn_factor` for every candidate (name -> Estimate or None), in one
        pass: the candidates with σ scaled, ``unscaled`` and the None ones as they are.
        ``keys``: name -> state key (``"quantity:name"``). The frontend calls
        :meth:`scaled_checked` (both in one pass); this and :meth:`checked` are the
        separate forms its equivalence tests compare with."""
        out = {}
        scales, memory_s = self.scales, self.memory_s
        for name, est in candidates.items():
            if est is None or name == unscaled:
                out[name] = est
                continue
            key = keys[name]
            value, sigma = est
            scale = scales.get(key)
            if reference is not None:
                if scale is None:
                    scale = scales[key] = SigmaScale()
                scale.update(t, value - reference, sigma, memory_s, angle)
            out[name] = _new_estimate(Estimate, (value, sigma * self._factor(scale)))
        return out

    def scaled_checked(self, t: float, candidates, keys, reference: Optional[float],
                       angle: bool = True, unscaled: str = "ahrs"):
        """``(scaled(...), checked(candidates, keys, unscaled))`` in one pass (each scale
        is read for :meth:`checked` right after its one update, as the two calls read it)."""
        out, checked = {}, set()
        scales, memory_s, least = self.scales, self.memory_s, self.min_learn_s
        for name, est in candidates.items():
            if name == unscaled:
                out[name] = est
                checked.add(name)
                continue
            key = keys[name]
            scale = scales.get(key)
            if est is None:
                out[name] = None
            else:
                value, sigma = est
                if reference is not None:
                    if scale is None:
                        scale = scales[key] = SigmaScale()
                    scale.update(t, value - reference, sigma, memory_s, angle)
                out[name] = _new_estimate(Estimate, (value, sigma * self._factor(scale)))
            if scale is not None and scale.weight >= least:
                checked.add(name)
        return out, checked

    def checked(self, names, keys, always: str = "ahrs") -> set:
        """The ``names`` whose scale is :meth:`learned` (and ``always``), in one pass
        (the frontend uses :meth:`scaled_checked`; see :meth:`scaled`)."""
        scales, least = self.scales, self.min_learn_s
        return {n for n in names
                if n == always or ((s := scales.get(keys[n])) is not None and s.weight >= least)}

    def learned(self, key: str) -> bool:
        """True once ``key`` has been checked against the AHRS for ``min_learn_s``."""
        scale = self.scales.get(key)
        return scale is not None and scale.weight >= self.min_learn_s

    def factor(self, key: str) -> float:
        """The σ multiplier for ``key`` (1 while not learned long enough)."""
        return self._factor(self.scales.get(key))

    def _factor(self, scale: Optional[SigmaScale]) -> float:
        if scale is None or scale.weight < self.min_learn_s:
            return 1.0
        return min(max(math.sqrt(scale.mean_z2), self.min_scale), self.max_scale)


class OwnSigmaCheck:
    """Checks the own σ of two estimates that share a common error against their difference.

    With e_i = c + u_i the difference d = e_1 − e_2 = u_1 − u_2 holds no common part and
    no truth: if the own σ are honest, E[d²] = σu1² + σu2². The running mean of
    z² = d²/(σu1² + σu2²) (forgetting ``memory_s``) gives the factor √E[z²] by which both
    own σ are too small; it is only ever raised (≥ 1): the own σ are the wind fits'
    model claims, which miss a wind that changed since it was fitted. Unlike
    :class:`SigmaCalibrator` it needs no AHRS, so it keeps checking after the loss —
    it cannot tell which of the two is wrong, but an own σ raised to the total σ
    (clipped there by the blend) leaves the common-error model and falls back to the
    calibrated total σ, which can."""

    __slots__ = ("memory_s", "mean_z2", "last_t")

    def __init__(self, memory_s: float):
        self.memory_s = memory_s
        self.mean_z2 = 1.0
        self.last_t = None

    def update(self, t: float, diff: float, own_1: float, own_2: float) -> float:
        """Feed one difference (rad, wrapped here); returns the factor (≥ 1)."""
        var = own_1 * own_1 + own_2 * own_2
        if self.memory_s <= 0.0 or not (var > 0.0 and math.isfinite(diff)):
            return self.factor
        dt = 0.1 if self.last_t is None else min(max(t - self.last_t, 0.0), 1.0)
        self.last_t = t
        if dt > 0.0:
            z2 = wrap_pi(diff) ** 2 / var
            self.mean_z2 += (1.0 - math.exp(-dt / self.memory_s)) * (min(z2, 1e4) - self.mean_z2)
        return self.factor

    @property
    def factor(self) -> float:
        """√E[z²], at least 1."""
        return max(1.0, math.sqrt(self.mean_z2))
