"""Configuration: validated, frozen dataclasses loaded from TOML at the edge.

Each component owns one section (a frozen dataclass with documented defaults) and
registers it with :func:`register_section`; this module knows no component. The
application's sections are registered by importing :mod:`companion.sections`, which
:func:`config_from_mapping` does on first use. Unknown sections or keys and wrongly
typed values are a :class:`ConfigError` naming the key, never a silent default.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Union, get_args, get_origin, get_type_hints

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class ConfigError(ValueError):
    """A configuration problem, with the offending key in the message."""


#: section name -> dataclass, in the order of the sections' ``order`` keys (the
#: order of ``summary.json`` → ``config`` and of the "known:" list in messages)
SECTIONS: Dict[str, type] = {}
_ORDER: Dict[str, float] = {}


def register_section(name: str, cls: type, order: float) -> type:
    """Register config section ``[name]`` as dataclass ``cls``; ``order`` places it among the others."""
    if SECTIONS.get(name, cls) is not cls:
        raise ValueError(f"config section [{name}] registered twice")
    _ORDER[name] = order
    SECTIONS[name] = cls
    for key in sorted(SECTIONS, key=_ORDER.__getitem__):
        SECTIONS[key] = SECTIONS.pop(key)
    return cls


DEFAULT_SLOW_RATE_HZ = 10.0


@dataclass(frozen=True)
class CoreConfig:
    """Section ``[core]``: the output-epoch rates (fast path, slow path)."""

    #: highest fast-epoch rate; fast epochs (EKF, ATTITUDE) follow the primary IMU up to it
    output_max_rate_hz: float = 50.0
    #: epoch rate kept from other streams while the IMU is silent
    output_min_rate_hz: float = 10.0
    #: slow-epoch rate: estimators, health, snapshots (CSV rows, Zenoh, NAMED_VALUE);
    #: equal to output_max_rate_hz = every epoch slow (the single-rate core)
    slow_rate_hz: float = 10.0  # DEFAULT_SLOW_RATE_HZ; follows a lower output_max_rate_hz

    def __post_init__(self) -> None:
        # 0 or negative rates divide by zero in the epoch clock (found by fuzzing)
        if not 0.0 < self.output_min_rate_hz <= self.output_max_rate_hz <= 10_000.0:
            raise ValueError("output_min_rate_hz, output_max_rate_hz: need "
                             "0 < output_min_rate_hz <= output_max_rate_hz <= 10000")
        if self.slow_rate_hz == DEFAULT_SLOW_RATE_HZ > self.output_max_rate_hz:
            # a config written before the two rates, with a cap below 10 Hz: keep it valid
            object.__setattr__(self, "slow_rate_hz", self.output_max_rate_hz)
        if not 0.0 < self.slow_rate_hz <= self.output_max_rate_hz:
            raise ValueError(f"slow_rate_hz = {self.slow_rate_hz!r}: need 0 < slow_rate_hz <= "
                             f"output_max_rate_hz ({self.output_max_rate_hz:g} Hz): the slow "
                             "path runs on fast epochs")


@dataclass(frozen=True)
class TimebaseConfig:
    """Section ``[timebase]``: reordering window, jump and reboot thresholds."""

    #: 0 (default): every sample is released on arrival, each stream in its own
    #: order, late slow streams fused at their own time stamps; > 0: samples are
    #: held this long so that all streams come out in one time order (adds that
    #: much latency to every output)
    reorder_window_s: float = 0.0
    #: released on arrival: a sample older than the newest autopilot time received
    #: by more than this is dropped as ``late`` (a stalled stream's backlog)
    max_late_s: float = 0.5
    #: with reorder_window_s = 0: once a stream's samples overtake each other (a
    #: link that is not FIFO per stream, counted ``reorder_adopted``) the time base
    #: takes this reorder window from then on, instead of losing every sample older
    #: than its stream's newest; FIFO streams (every real log and link measured) never
    #: wait. The live service sets 0 (service.engine.live_config: no added latency)
    adaptive_reorder_window_s: float = 0.3
    #: a forward jump of autopilot time larger than this is treated as a discontinuity
    max_forward_jump_s: float = 5.0
    #: autopilot time going back by more than this is a reboot
    reboot_backstep_s: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.reorder_window_s <= 10.0:
            raise ValueError("reorder_window_s: must be in [0, 10] s")
        if not 0.0 <= self.max_late_s <= 10.0:
            raise ValueError("max_late_s: must be in [0, 10] s")
        if not 0.0 <= self.adaptive_reorder_window_s <= 10.0:
            raise ValueError("adaptive_reorder_window_s: must be in [0, 10] s")
        # below ~1 s an ordinary gap between samples of a slow stream looks like a jump
        if not 1.0 <= self.max_forward_jump_s <= 3600.0:
            raise ValueError("max_forward_jump_s: must be in [1, 3600] s")
        if not 0.0 < self.reboot_backstep_s <= 3600.0:
            raise ValueError("reboot_backstep_s: must be in (0, 3600] s")


register_section("core", CoreConfig, order=10)
register_section("timebase", TimebaseConfig, order=20)


def _make_config_class():
    importlib.import_module(".sections", __package__)  # registers the application's sections

    fields = [(name, cls, field(default_factory=cls)) for name, cls in SECTIONS.items()]
    return dataclasses.make_dataclass("Config", fields, frozen=True)


def _coerce(section: str, key: str, hint, value):
    where = f"[{section}] {key}"
    origin = get_origin(hint)
    if origin is Union:
        args = [a for a in get_args(hint) if a is not type(None)]
        return _coerce(section, key, args[0], value) if args else value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true/false, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):  # TOML has nan/inf; no setting here means them
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        args = get_args(hint)
        item = args[0] if args else Any
        return tuple(_coerce(section, key, item, v) for v in value) if item is not Any else tuple(value)
    return value


def section_from_mapping(section: str, cls: type, data: Mapping[str, Any]):
    if not isinstance(data, Mapping):
        raise ConfigError(f"[{section}]: expected a table, got {data!r}")
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        if key not in names:
            known = ", ".join(sorted(names))
            raise ConfigError(f"[{section}] {key}: unknown key (known: {known})")
        kwargs[key] = _coerce(section, key, hints[key], value)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"[{section}]: {exc}") from exc


def config_from_mapping(data: Mapping[str, Any]):
    """The configuration with every registered section, ``data`` overriding defaults."""
    Config = _make_config_class()
    sections = {}
    for name, value in data.items():
        if name not in SECTIONS:
            raise ConfigError(f"[{name}]: unknown section (known: {', '.join(SECTIONS)})")
        sections[name] = section_from_mapping(name, SECTIONS[name], value)
    return Config(**sections)


def load_config(path: Optional[Union[str, Path]] = None):
    """Defaults, overridden by the TOML file at ``path`` when given."""
    if path is None:
        return config_from_mapping({})
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config ({exc.strerror})") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from exc
    return config_from_mapping(data)


def config_to_dict(config) -> Dict[str, Any]:
    """The configuration as plain dicts (for ``summary.json``)."""
    return dataclasses.asdict(config)
