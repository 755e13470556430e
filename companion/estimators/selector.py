"""Per-quantity provider selection for the virtual-sensor frontend.

Like ArduPilot's AP_AHRS frontend over its backends: for each quantity the first
provider of a configured order (default: paper 000 Table 1, best accuracy first,
the hardware AHRS / GPS first while healthy) that has a value and whose sensors
are usable (``frame.usable``, the health monitor's verdict of the previous epoch)
is chosen. A switch is announced once in ``frame.diagnostics["frontend_switches"]``;
switching back *up* the list waits until the better provider has been valid for
``switch_up_hold_s`` (no flapping on an estimator at its validity edge).
"""

from __future__ import annotations

from typing import Dict, Mapping, Optional, Sequence, Tuple

from ..core import EpochFrame
from .base import Estimate


class ProviderSelector:
    """Chooses one provider per quantity from its ordered list, announcing each switch once."""

    def __init__(self, orders: Mapping[str, Sequence[str]],
                 sensors_of: Mapping[str, Tuple[str, ...]], switch_up_hold_s: float):
        known = set(sensors_of)
        for quantity, order in orders.items():
            for name in order:
                if name not in known:
                    raise ValueError(f"[estimators] {quantity}_providers: unknown provider "
                                     f"{name!r} (known: {', '.join(sorted(known))})")
        self.orders = {q: tuple(order) for q, order in orders.items()}
        self.sensors_of = dict(sensors_of)
        self.switch_up_hold_s = switch_up_hold_s
        self.current: Dict[str, Optional[str]] = {q: None for q in self.orders}
        self._valid_since: Dict[str, float] = {}
        self._usable_frame = None  # the frame _usable memoises frame.usable for
        self._usable: Dict[str, bool] = {}
        self.switch_count = 0

    def choose(self, quantity: str, candidates: Mapping[str, Optional[Estimate]],
               frame: EpochFrame) -> Optional[Tuple[str, Estimate]]:
        """``(provider, estimate)`` chosen for ``quantity`` this epoch, or ``None``."""
        now, order = frame.time_s, self.orders[quantity]
        # verdicts are fixed for the epoch: ask frame.usable once per sensor, not per
        # candidate and quantity
        if self._usable_frame is not frame:
            self._usable_frame, self._usable = frame, {}
        usable = self._usable
        valid = {}
        for name in order:
            est = candidates.get(name)
            key = f"{quantity}:{name}"
            if est is not None and all(
                    usable[s] if s in usable else usable.setdefault(s, frame.usable(s))
                    for s in self.sensors_of[name]):
                valid[name] = est
                self._valid_since.setdefault(key, now)
            else:
                self._valid_since.pop(key, None)
        current = self.current[quantity]
        rank = {name: i for i, name in enumerate(order)}
        chosen = None
        for name in order:
            if name not in valid:
                continue
            climbing_up = (current is not None and name != current
                           and rank[name] < rank.get(current, len(order)))
            if climbing_up and now - self._valid_since[f"{quantity}:{name}"] < self.switch_up_hold_s:
                if current in valid:
                    continue  # keep the current provider until the better one is settled
            chosen = name
            break
        if chosen != current:
            self.switch_count += 1
            frame.diagnostics.setdefault("frontend_switches", []).append(
                f"{quantity}: {current or 'none'} -> {chosen or 'none'}")
            self.current[quantity] = chosen
        if chosen is None:
            return None
        return chosen, valid[chosen]
