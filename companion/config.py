"""Configuration: validated, frozen dataclasses loaded from TOML at the edge.

Each component owns one section (a frozen dataclass with documented defaults) and
registers it in :data:`SECTIONS`. Unknown sections or keys and wrongly typed values
are a :class:`ConfigError` naming the key, never a silent default.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Union, get_args, get_origin, get_type_hints

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


from .estimators.config import EstimatorsConfig  # noqa: E402  (section)
from .service.config import ServiceConfig, ZenohSectionConfig  # noqa: E402  (sections)
from .ekf.config import EkfConfig  # noqa: E402  (section)
from .health.config import HealthConfig  # noqa: E402  (section)
from .prefilter.config import PrefilterConfig  # noqa: E402  (section)


class ConfigError(ValueError):
    """A configuration problem, with the offending key in the message."""


@dataclass(frozen=True)
class CoreConfig:
    #: highest output-epoch rate; epochs follow the primary IMU up to this rate
    output_max_rate_hz: float = 50.0
    #: epoch rate kept from other streams while the IMU is silent
    output_min_rate_hz: float = 10.0

    def __post_init__(self) -> None:
        # 0 or negative rates divide by zero in the epoch clock (found by fuzzing)
        if not 0.0 < self.output_min_rate_hz <= self.output_max_rate_hz <= 10_000.0:
            raise ValueError("output_min_rate_hz, output_max_rate_hz: need "
                             "0 < output_min_rate_hz <= output_max_rate_hz <= 10000")


@dataclass(frozen=True)
class TimebaseConfig:
    #: samples are held this long (log time) so that reordered ones come out in order
    reorder_window_s: float = 0.2
    #: a forward jump of autopilot time larger than this is treated as a discontinuity
    max_forward_jump_s: float = 5.0
    #: autopilot time going back by more than this is a reboot
    reboot_backstep_s: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.reorder_window_s <= 10.0:
            raise ValueError("reorder_window_s: must be in [0, 10] s")
        # below ~1 s an ordinary gap between samples of a slow stream looks like a jump
        if not 1.0 <= self.max_forward_jump_s <= 3600.0:
            raise ValueError("max_forward_jump_s: must be in [1, 3600] s")
        if not 0.0 < self.reboot_backstep_s <= 3600.0:
            raise ValueError("reboot_backstep_s: must be in (0, 3600] s")


#: section name -> dataclass. Components add their own section here.
SECTIONS: Dict[str, type] = {
    "core": CoreConfig,
    "timebase": TimebaseConfig,
    "estimators": EstimatorsConfig,
    "service": ServiceConfig,
    "zenoh": ZenohSectionConfig,
    "ekf": EkfConfig,
    "health": HealthConfig,
    "prefilter": PrefilterConfig,
}


def _make_config_class():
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
    return dataclasses.asdict(config)
