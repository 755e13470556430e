"""Test-side wrapper of :mod:`companion.testing.web_dashboard`: under CI a missing
Chromium fails the test, elsewhere it skips with the reason."""

from __future__ import annotations

import os

import pytest

from companion.testing.web_dashboard import CHROMIUM, WebDashboard
from companion.testing.web_dashboard import browser as _browser

__all__ = ["WebDashboard", "browser", "require_chromium"]


def require_chromium() -> str:
    """Debian's chromium, or a skip outside CI (CI installs it: .ci/run)."""
    if CHROMIUM is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is missing under CI (.ci/run installs it)")
        pytest.skip("headless Chromium not installed (Debian: apt-get install -y chromium)")
    return CHROMIUM


def browser(playwright):
    """Debian's Chromium, headless, driven by Playwright (no browser download)."""
    return _browser(playwright, require_chromium())
