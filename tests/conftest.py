"""Test-suite settings.

Under CI (``CI`` set) hypothesis runs derandomized: the property tests explore the
same examples on every run, so a red CI run is reproducible and a green one is not
luck. The long, randomised exploration is ``benchmarks/fuzz_atheris.py``.
"""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
