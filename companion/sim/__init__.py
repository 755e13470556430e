"""Realistic simulated flights: JSBSim aircraft, a small autopilot, atmosphere and
sensor models, written as a MAVLink 2 ``.tlog`` with a ground-truth sidecar.

    from companion.sim import simulate
    result = simulate("pattern", duration_s=120, seed=1, out_path="flight.tlog")
    result.tlog_path, result.truth_path
"""

from .runner import SimResult, simulate, truth_path_for
from .scenario import Failure, Manoeuvre, Scenario, ScenarioError, builtin_names, load_scenario
from .truth import read_truth_csv, truth_at

__all__ = ["simulate", "SimResult", "truth_path_for", "Scenario", "Manoeuvre", "Failure",
           "ScenarioError", "load_scenario", "builtin_names", "read_truth_csv", "truth_at"]
