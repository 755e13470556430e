"""What a health monitor hands to the one replacing it after a link dropout (same
boot, fresh time base): the learned references of its cross-checks. A fresh monitor
would learn the wind and every residual's offset and σ again from whatever the sensors
send, a biased one included, and so clear the very fault that failed it."""

from __future__ import annotations

from typing import Iterable, Iterator

from .residuals import LearnedResidual

def _residuals(check) -> Iterator[LearnedResidual]:
    """The residual tests a check holds (one, a list per axis, or a dict by key)."""
    for value in vars(check).values():
        if isinstance(value, LearnedResidual):
            yield value
        elif isinstance(value, (list, tuple)):
            yield from (v for v in value if isinstance(v, LearnedResidual))
        elif isinstance(value, dict):
            for v in value.values():
                if isinstance(v, LearnedResidual):
                    yield v
                elif isinstance(v, (list, tuple)):
                    yield from (p for p in v if isinstance(p, LearnedResidual))


def carry_references(old_checks: Iterable, new_checks: Iterable, old_wind, new_wind) -> int:
    """Copy the learned wind and each residual's learned offset/σ (matched by name)
    from the old cross-checks to the new ones; returns how many residuals were copied."""
    if old_wind.ne is not None:
        new_wind.ne, new_wind.time_s, new_wind.last_t = list(old_wind.ne), old_wind.time_s, None
    old = {r.name: r for c in old_checks for r in _residuals(c)}
    copied = 0
    for check in new_checks:
        for r in _residuals(check):
            src = old.get(r.name)
            copied += src is not None and r.adopt_learned(src)
    return copied
