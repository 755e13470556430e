"""The ``companion`` command's own flags (the subcommands have their own tests)."""

import subprocess
import sys
from importlib.metadata import version

from companion.cli import SUBCOMMANDS, build_parser


def test_version_flag_prints_the_installed_version():
    out = subprocess.run([sys.executable, "-m", "companion.cli", "--version"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    # pyproject's version and companion.__version__ must agree
    assert out.stdout.strip() == f"companion {version('companion-ar')}"


def test_every_documented_subcommand_is_registered():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == set(SUBCOMMANDS) == {"replay", "simulate", "run", "report", "demo",
                                                          "dashboard"}
