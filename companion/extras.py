"""Optional dependencies (pyproject ``[project.optional-dependencies]``) and the message
a command gives when one is missing: the service-only install (``pip install .``)
carries no simulator, plotting or dashboard stack."""

from __future__ import annotations

from typing import Optional

#: top-level module -> the extra that installs it (keep in step with pyproject.toml)
EXTRA_OF = {
    "mavsdk": "mavsdk",
    "pyulog": "ulog",
    "jsbsim": "sim",
    "matplotlib": "report",
    "rich": "dashboard",
    "aiohttp": "web",
    "dask": "fleet",
    "distributed": "fleet",
}


def missing_extra(exc: ImportError) -> Optional[str]:
    """``"needs …: pip install 'companion-ar[X]'"`` when ``exc`` is a module of an
    extra that is not installed, else None (a real bug: let it surface)."""
    name = (getattr(exc, "name", None) or "").split(".")[0]
    extra = EXTRA_OF.get(name)
    if extra is None:
        return None
    return (f"needs the optional dependency {name!r}, not installed: "
            f"pip install 'companion-ar[{extra}]' (or '.[{extra}]' from the source tree)")
