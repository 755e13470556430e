"""Package names loaded on first use (PEP 562): a package's ``__init__`` that lists
its public names need not import the modules behind them (scipy, filterpy) until one
is used, so reading the config stays light (restart time, issue 15)."""

from __future__ import annotations

import importlib
from typing import Callable, Mapping


def lazy_getattr(package: str, names: Mapping[str, str]) -> Callable[[str], object]:
    """A module ``__getattr__`` for ``package``: ``names`` maps each public name to the
    relative module that defines it."""

    def __getattr__(name: str):
        if name in names:
            return getattr(importlib.import_module(names[name], package), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__
