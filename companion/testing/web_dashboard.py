"""The web dashboard as a subprocess, and Debian's Chromium driven by Playwright:
shared by tests/test_dashboard_*.py and benchmarks/bench_dashboard_web.py."""

from __future__ import annotations

import re
import selectors
import shutil
import subprocess
import sys
import time
import urllib.error
import urllib.request

from .processes import REPO, env

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
#: the machine's documented headless flags: no sandbox as root, no background network
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


class WebDashboard:
    """``companion dashboard --web`` on 127.0.0.1:0; ``url`` is what it announced."""

    def __init__(self, *args: str, listen: str = "127.0.0.1:0", extra_env=None, timeout_s=30.0):
        e = env()
        e.update(extra_env or {})
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "companion.cli", "dashboard", "--web", "--listen", listen, *args],
            cwd=REPO, env=e, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.url = self._announced(timeout_s)

    def _announced(self, timeout_s: float) -> str:
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if sel.select(timeout=0.2):
                line = self.proc.stdout.readline()
                m = re.search(r"serving (http://\S+/)", line)
                if m:
                    return m.group(1).replace("0.0.0.0", "127.0.0.1")
                if not line and self.proc.poll() is not None:
                    break
        self.close()
        raise AssertionError(f"the web dashboard did not start: {self.stderr[-2000:]}")

    def get(self, path: str, headers=None):
        """(status, body bytes, headers) of a GET; 4xx/5xx are returned, not raised."""
        req = urllib.request.Request(self.url + path.lstrip("/"), headers=headers or {})
        try:
            with urllib.request.urlopen(req, timeout=10) as r:
                return r.status, r.read(), dict(r.headers)
        except urllib.error.HTTPError as err:
            return err.code, err.read(), dict(err.headers)

    def close(self) -> int:
        """SIGTERM (the way systemd and Ctrl-C stop it); its exit code."""
        if self.proc.stdout.closed:
            return self.proc.returncode
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        out, err = self.proc.communicate(timeout=10)
        self.stderr = err
        return self.proc.returncode

    stderr = ""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def browser(playwright, executable=None):
    """Debian's Chromium, headless, driven by Playwright (no browser download)."""
    path = executable or CHROMIUM
    if path is None:
        raise RuntimeError("headless Chromium not installed (Debian: apt-get install -y chromium)")
    return playwright.chromium.launch(executable_path=path, args=CHROMIUM_ARGS)
