"""JSBSim driver: one aircraft flown by :mod:`companion.sim.autopilot` at a fixed
integration rate, with the true state recorded at every step (:class:`TruthTrace`).

Sensors are sampled afterwards from that trace (vectorised, seeded), so the flight
dynamics and the sensor models stay independent and deterministic.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Dict, List

import numpy as np

from ..physics import RHO0
from .atmosphere import FT, KT, WindProfile, configure_turbulence
from .autopilot import Autopilot, Guidance, ManoeuvreSequencer
from .scenario import Scenario

PSF_TO_PA = 47.880259
SLUG_FT3_TO_KG_M3 = 515.378818

#: truth channel -> (JSBSim property, scale to SI)
_PROPS = {
    "lat_rad": ("position/lat-geod-rad", 1.0),
    "lon_rad": ("position/long-gc-rad", 1.0),
    "alt_msl_m": ("position/h-sl-ft", FT),
    "vn": ("velocities/v-north-fps", FT),
    "ve": ("velocities/v-east-fps", FT),
    "vd": ("velocities/v-down-fps", FT),
    "roll": ("attitude/phi-rad", 1.0),
    "pitch": ("attitude/theta-rad", 1.0),
    "yaw": ("attitude/psi-rad", 1.0),
    "p": ("velocities/p-rad_sec", 1.0),
    "q": ("velocities/q-rad_sec", 1.0),
    "r": ("velocities/r-rad_sec", 1.0),
    "fx": ("accelerations/a-pilot-x-ft_sec2", FT),
    "fy": ("accelerations/a-pilot-y-ft_sec2", FT),
    "fz": ("accelerations/a-pilot-z-ft_sec2", FT),
    "tas": ("velocities/vtrue-fps", FT),
    "alpha": ("aero/alpha-rad", 1.0),
    "beta": ("aero/beta-rad", 1.0),
    "wind_n": ("atmosphere/total-wind-north-fps", FT),
    "wind_e": ("atmosphere/total-wind-east-fps", FT),
    "wind_d": ("atmosphere/total-wind-down-fps", FT),
    "rho": ("atmosphere/rho-slugs_ft3", SLUG_FT3_TO_KG_M3),
    "pressure_pa": ("atmosphere/P-psf", PSF_TO_PA),
    "temperature_k": ("atmosphere/T-R", 5.0 / 9.0),
    "rpm": ("propulsion/engine/engine-rpm", 1.0),
    "throttle": ("fcs/throttle-cmd-norm", 1.0),
}


@dataclass
class TruthTrace:
    """The true state at every integration step (SI, NED, body FRD, radians).

    ``t`` is seconds since the start of the simulated flight; the autopilot clock is
    ``t + boot_time_s``. ``phase`` indexes ``phase_names`` (the manoeuvre flown).
    """

    dt: float
    boot_time_s: float
    arrays: Dict[str, np.ndarray]
    phase_names: List[str] = field(default_factory=list)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.arrays[key]

    @property
    def n(self) -> int:
        return len(self.arrays["t"])


def _silence_jsbsim():
    """JSBSim prints a banner to C stdout; keep our CLI output clean."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        saved = os.dup(1)
        os.dup2(devnull, 1)
        return saved, devnull
    except OSError:  # pragma: no cover
        return None


def _restore(handles) -> None:
    if handles:
        saved, devnull = handles
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def make_fdm(sc: Scenario, seed: int):
    import jsbsim

    handles = _silence_jsbsim()
    try:
        fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
        fdm.set_debug_level(0)
        if not fdm.load_model(sc.aircraft):
            raise RuntimeError(f"JSBSim could not load aircraft {sc.aircraft!r}")
    finally:
        _restore(handles)
    fdm.set_dt(1.0 / sc.sim.integration_hz)
    # JSBSim's engine is a minstd LCG, which treats seeds 0 and 1 alike: spread them
    mixed = (int(seed) * 2654435761 + int(sc.atmosphere.turbulence_seed) * 40503) % (2**31 - 2)
    fdm["simulation/randomseed"] = 1 + mixed
    ini = sc.initial
    wind = WindProfile(sc.atmosphere.wind)
    wn, we = wind.ned(ini.alt_msl_m)
    fdm["ic/lat-geod-deg"] = ini.lat_deg
    fdm["ic/long-gc-deg"] = ini.lon_deg
    fdm["ic/terrain-elevation-ft"] = ini.terrain_msl_m / FT
    fdm["ic/h-sl-ft"] = ini.alt_msl_m / FT
    fdm["ic/psi-true-deg"] = ini.heading_deg
    fdm["ic/vc-kts"] = ini.ias_m_s / KT
    fdm["ic/gamma-deg"] = 0.0
    if ini.payload_kg > 0:
        try:
            fdm["inertia/pointmass-weight-lbs[1]"] = ini.payload_kg / 0.45359237
        except Exception:  # pragma: no cover - an aircraft without a second point mass
            pass
    configure_turbulence(fdm, sc.atmosphere, seed)
    handles = _silence_jsbsim()
    try:
        fdm.run_ic()
        fdm["propulsion/set-running"] = -1
        fdm["fcs/mixture-cmd-norm"] = 1.0
        fdm["fcs/throttle-cmd-norm"] = 0.7
        # level trim in still air (run_ic and the trim both clear the wind); the wind
        # and turbulence come in during the unrecorded pre-roll (run_flight)
        fdm["simulation/do_simple_trim"] = 1
        fdm.run()  # derived properties (airspeeds, accelerations) refresh only in run()
    finally:
        _restore(handles)
    return fdm, wind


def run_flight(sc: Scenario, duration_s: float, seed: int) -> TruthTrace:
    """Fly the scenario's manoeuvres for ``duration_s`` and record the true state."""
    fdm, wind = make_fdm(sc, seed)
    dt = 1.0 / sc.sim.integration_hz
    n = int(round(duration_s * sc.sim.integration_hz))
    ctrl_every = int(round(sc.sim.integration_hz / sc.sim.control_hz))
    pm = fdm.get_property_manager()
    nodes = [(key, pm.get_node(prop), scale) for key, (prop, scale) in _PROPS.items()]
    arrays = {"t": np.arange(n) * dt}
    phase = np.empty(n, dtype=np.int32)
    ap = Autopilot()
    seq = ManoeuvreSequencer(sc.manoeuvres)
    wind_n_node = pm.get_node("atmosphere/wind-north-fps")
    wind_e_node = pm.get_node("atmosphere/wind-east-fps")
    cmd_nodes = [pm.get_node(p) for p in ("fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm",
                                          "fcs/rudder-cmd-norm", "fcs/throttle-cmd-norm")]
    state = {}
    wn = we = 0.0

    def read_state():
        for key, node, scale in nodes:
            state[key] = node.get_double_value() * scale
        state["ias"] = _ias(state)

    def set_wind():
        wn, we = wind.ned(state["alt_msl_m"])
        wind_n_node.set_double_value(wn / FT)
        wind_e_node.set_double_value(we / FT)
        return wn, we

    # pre-roll (not recorded): the wind fades in and the autopilot settles, so the
    # recorded flight starts in steady flight at the scenario's initial state
    ini = sc.initial
    hold = Guidance(math.radians(ini.heading_deg), ini.alt_msl_m, ini.ias_m_s)
    n_pre = int(round(sc.sim.preroll_s * sc.sim.integration_hz))
    wn_full, we_full = wind.ned(ini.alt_msl_m)
    for i in range(n_pre):
        if i % ctrl_every == 0:
            read_state()
            cmds = ap.update(state, hold, ctrl_every * dt)
            for node, value in zip(cmd_nodes, cmds):
                node.set_double_value(value)
            ramp = min(1.0, 2.0 * i / max(n_pre, 1))
            wind_n_node.set_double_value(ramp * wn_full / FT)
            wind_e_node.set_double_value(ramp * we_full / FT)
        fdm.run()
    keys = list(_PROPS)
    scales = np.array([scale for _k, _n, scale in nodes])
    getters = [node.get_double_value for _k, node, _s in nodes]
    raw = np.empty((n, len(keys)))
    steady_wind = np.empty((n, 2))
    thr_col = keys.index("throttle")
    for i in range(n):
        row = [get() for get in getters]  # one list per step: the hot loop stays lean
        if i % ctrl_every == 0:
            state.update(zip(keys, (v * sc_ for v, sc_ in zip(row, scales))))
            state["ias"] = _ias(state)
            _check_flight(state, i * dt, sc.initial.terrain_msl_m)
            guidance = seq.update(state, i * dt, ap)
            cmds = ap.update(state, guidance, ctrl_every * dt)
            for node, value in zip(cmd_nodes, cmds):
                node.set_double_value(value)
            wn, we = set_wind()
            row[thr_col] = cmds[3]
        raw[i] = row
        steady_wind[i] = (wn, we)
        phase[i] = seq.phase_index
        fdm.run()
    raw *= scales
    for j, key in enumerate(keys):
        arrays[key] = raw[:, j].copy()
    arrays["wind_steady_n"] = steady_wind[:, 0].copy()
    arrays["wind_steady_e"] = steady_wind[:, 1].copy()
    arrays["phase"] = phase
    arrays["yaw"] = np.mod(arrays["yaw"], 2 * math.pi)
    return TruthTrace(dt=dt, boot_time_s=sc.sim.boot_time_s, arrays=arrays,
                      phase_names=list(seq.phase_names))


class FlightError(ValueError):
    """The scripted flight left the envelope (ground contact, stall/spin, NaN state)."""


def _check_flight(state, t_s: float, terrain_m: float) -> None:
    if not all(math.isfinite(v) for v in state.values()):
        raise FlightError(f"JSBSim state became non-finite at t={t_s:.1f} s")
    if state["alt_msl_m"] - terrain_m < 15.0:
        raise FlightError(f"the aircraft reached the ground at t={t_s:.1f} s "
                          f"(altitude {state['alt_msl_m']:.0f} m, terrain {terrain_m:.0f} m): "
                          "raise initial.alt_msl_m or the manoeuvre altitudes")


def _ias(state) -> float:
    """Equivalent airspeed, which a pitot reads at low Mach: TAS * sqrt(rho / rho0)."""
    return state["tas"] * math.sqrt(max(state["rho"], 1e-6) / RHO0)
