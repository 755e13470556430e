"""A small autopilot for the simulated aircraft: cascaded PI(D) loops on the true
state (the flight is scripted; the *reported* attitude is modelled separately in
:mod:`companion.sim.sensors.ahrs`).

Lateral: heading -> bank -> roll rate -> aileron; rudder nulls sideslip (a
coordinated turn). Longitudinal, two classic modes:

* ``alt``: altitude -> climb rate -> pitch -> elevator, airspeed on throttle;
* ``speed``: fixed throttle, airspeed on pitch (climbs, descents, power reductions).

Gains are tuned for JSBSim's c172p (+aileron rolls right, +elevator pitches down,
+rudder yaws left).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

from ..physics import wrap_pi
from .scenario import Manoeuvre


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@dataclass
class Guidance:
    """What the simulated autopilot is asked to hold: heading, altitude, airspeed, mode."""

    heading_rad: float
    alt_m: float
    ias_m_s: float
    mode: str = "alt"                    # "alt" or "speed"
    throttle: Optional[float] = None     # fixed throttle (speed mode, or alt mode w/o speed hold)
    bank_rad: Optional[float] = None     # bank override (turns)


class Autopilot:
    """The simulator's small PID autopilot: guidance in, JSBSim control surfaces and throttle out."""

    MAX_BANK = math.radians(25.0)

    def __init__(self):
        self.i_roll = 0.0
        self.i_beta = 0.0
        self.i_theta = 0.0
        self.theta_cmd_i = None  # integrator of the outer pitch loops (rad)
        self.thr_i = None
        self.mode = None

    def update(self, s, g: Guidance, dt: float) -> Tuple[float, float, float, float]:
        # ---- lateral
        if g.bank_rad is not None:
            phi_cmd = g.bank_rad
        else:
            phi_cmd = clamp(1.0 * wrap_pi(g.heading_rad - s["yaw"]), -self.MAX_BANK, self.MAX_BANK)
        e_phi = phi_cmd - s["roll"]
        if abs(e_phi) < 0.1:  # integrate near the target only: no wind-up while rolling in
            self.i_roll = clamp(self.i_roll + e_phi * dt, -0.5, 0.5)
        p_cmd = clamp(2.0 * e_phi, -0.5, 0.5)
        aileron = clamp(1.0 * (p_cmd - s["p"]) + 0.8 * self.i_roll, -1, 1)
        self.i_beta = clamp(self.i_beta + s["beta"] * dt, -0.3, 0.3)
        rudder = clamp(-(4.0 * s["beta"] + 3.0 * self.i_beta) + 0.5 * s["r"] * 0.0, -1, 1)

        # ---- longitudinal
        if g.mode != self.mode:  # bumpless transfer: start the outer loop at the present pitch
            self.theta_cmd_i = s["pitch"]
            if self.thr_i is None or g.mode == "alt":
                self.thr_i = s["throttle"]
            self.mode = g.mode
        vs = -s["vd"]
        bank_comp = (1.0 / max(math.cos(s["roll"]), 0.5) - 1.0) * 0.06  # more pitch in turns
        if g.mode == "alt":
            vs_cmd = clamp(0.3 * (g.alt_m - s["alt_msl_m"]), -3.0, 3.0)
            e_vs = vs_cmd - vs
            self.theta_cmd_i = clamp(self.theta_cmd_i + 0.012 * e_vs * dt, -0.2, 0.3)
            theta_cmd = self.theta_cmd_i + 0.025 * e_vs + bank_comp
            if g.throttle is None:
                e_v = g.ias_m_s - s["ias"]
                self.thr_i = clamp(self.thr_i + 0.02 * e_v * dt, 0.0, 1.0)
                throttle = clamp(self.thr_i + 0.08 * e_v, 0.0, 1.0)
            else:
                throttle = g.throttle
        else:
            e_v = g.ias_m_s - s["ias"]
            self.theta_cmd_i = clamp(self.theta_cmd_i - 0.004 * e_v * dt, -0.25, 0.3)
            theta_cmd = self.theta_cmd_i - 0.02 * e_v + bank_comp
            throttle = g.throttle if g.throttle is not None else 0.7
            self.thr_i = throttle
        theta_cmd = clamp(theta_cmd, math.radians(-12), math.radians(15))
        e_theta = theta_cmd - s["pitch"]
        self.i_theta = clamp(self.i_theta + e_theta * dt, -0.5, 0.5)
        elevator = clamp(-(3.0 * e_theta + 1.5 * self.i_theta) + 0.8 * s["q"], -1, 1)
        return aileron, elevator, rudder, throttle


# ------------------------------------------------------------------------ manoeuvres

class _Segment:
    """A manoeuvre being flown: ``guidance(state, t)`` and ``done``."""

    def __init__(self, m: Manoeuvre, label: str):
        self.m = m
        self.label = label
        self.t0 = None
        self.done = False

    def start(self, s, t, prev: Guidance):
        self.t0 = t
        m = self.m
        self.heading = math.radians(m.heading_deg) if m.heading_deg is not None else prev.heading_rad
        self.alt = m.alt_m if m.alt_m is not None else prev.alt_m
        self.ias = m.ias_m_s if m.ias_m_s is not None else prev.ias_m_s
        self.throttle0 = s["throttle"]
        self.turned = 0.0
        self.last_yaw = s["yaw"]

    def guidance(self, s, t) -> Guidance:
        m, el = self.m, t - self.t0
        if m.duration_s is not None and m.kind not in ("rpm_reduction",) and el >= m.duration_s:
            self.done = True
        if m.kind in ("level",):
            if m.duration_s is None and el >= 30.0:
                self.done = True
            return Guidance(self.heading, self.alt, self.ias)
        if m.kind == "throttle":
            if m.duration_s is None and el >= 30.0:
                self.done = True
            thr = m.throttle if m.throttle is not None else 0.5
            return Guidance(self.heading, self.alt, self.ias, throttle=thr)
        if m.kind == "turn":
            self.turned += wrap_pi(s["yaw"] - self.last_yaw)
            self.last_yaw = s["yaw"]
            target = math.radians(m.turn_deg)
            remaining = target - self.turned
            bank = math.radians(m.bank_deg)
            # constant bank, rolling out in the last few degrees of heading
            cmd = math.copysign(min(bank, 2.5 * abs(remaining)), remaining)
            if abs(remaining) < math.radians(3.0):
                self.done = True
            heading = self.heading + target
            return Guidance(heading, self.alt, self.ias, bank_rad=cmd if not self.done else None)
        if m.kind in ("climb", "descent"):
            thr = m.throttle if m.throttle is not None else (1.0 if m.kind == "climb" else 0.2)
            if abs(s["alt_msl_m"] - self.alt) < 8.0 or el > 400.0 or (
                    m.kind == "climb" and s["alt_msl_m"] > self.alt) or (
                    m.kind == "descent" and s["alt_msl_m"] < self.alt):
                self.done = True
            return Guidance(self.heading, self.alt, self.ias, mode="speed", throttle=thr)
        if m.kind == "rpm_reduction":
            hold = m.duration_s if m.duration_s is not None else 20.0
            low = m.throttle if m.throttle is not None else 0.1
            if el < m.ramp_s:
                thr = self.throttle0 + (low - self.throttle0) * el / m.ramp_s
            elif el < m.ramp_s + hold:
                thr = low
            elif el < 2 * m.ramp_s + hold:
                thr = low + (self.throttle0 - low) * (el - m.ramp_s - hold) / m.ramp_s
            else:
                thr = self.throttle0
                self.done = True
            g = Guidance(self.heading, self.alt, self.ias, mode="speed", throttle=thr)
            if self.done:  # hold the altitude reached after the glide
                g.alt_m = s["alt_msl_m"]
            return g
        raise ValueError(m.kind)


#: pattern legs that end at a height below the circuit: fraction of ``descent_m``
_PATTERN_HEIGHT = {"pattern_downwind_descent": 0.35, "pattern_base": 0.7, "pattern_final": 1.0,
                   "pattern_go_around": 0.0}


def expand_pattern(m: Manoeuvre) -> List[Tuple[Manoeuvre, str, Optional[float]]]:
    """A traffic-pattern circuit as elementary manoeuvres (relative turns).

    Each item is (manoeuvre, label, height below circuit height or None); the circuit
    height is the altitude held when the upwind leg starts, resolved while flying.
    """
    d = -1.0 if m.direction == "left" else 1.0
    leg, bank = m.leg_s, m.bank_deg
    ias = m.ias_m_s if m.ias_m_s is not None else 40.0
    turn = dict(kind="turn", bank_deg=bank, turn_deg=90 * d, ias_m_s=ias)
    legs = [
        (Manoeuvre(kind="level", duration_s=leg, ias_m_s=ias), "pattern_upwind"),
        (Manoeuvre(**turn), "pattern_crosswind_turn"),
        (Manoeuvre(kind="level", duration_s=0.6 * leg), "pattern_crosswind"),
        (Manoeuvre(**turn), "pattern_downwind_turn"),
        (Manoeuvre(kind="level", duration_s=1.2 * leg), "pattern_downwind"),
        (Manoeuvre(kind="descent", throttle=0.25, ias_m_s=ias - 2), "pattern_downwind_descent"),
        (Manoeuvre(**turn), "pattern_base_turn"),
        (Manoeuvre(kind="descent", throttle=0.2, ias_m_s=ias - 2), "pattern_base"),
        (Manoeuvre(**turn), "pattern_final_turn"),
        (Manoeuvre(kind="descent", throttle=0.2, ias_m_s=ias - 2), "pattern_final"),
        (Manoeuvre(kind="climb", throttle=1.0, ias_m_s=ias), "pattern_go_around"),
    ]
    return [(mm, label, _PATTERN_HEIGHT[label] * m.descent_m if label in _PATTERN_HEIGHT else None)
            for mm, label in legs]


class ManoeuvreSequencer:
    """Flies the manoeuvre list in order and starts over when it ends."""

    def __init__(self, manoeuvres: Sequence[Manoeuvre]):
        self.items: List[Tuple[Manoeuvre, str, Optional[float]]] = []
        for m in manoeuvres:
            if m.kind == "pattern":
                self.items.extend(expand_pattern(m))
            else:
                self.items.append((m, m.kind, None))
        self.phase_names: List[str] = []
        for _m, label, _h in self.items:
            if label not in self.phase_names:
                self.phase_names.append(label)
        self.k = -1
        self.seg: Optional[_Segment] = None
        self.guid: Optional[Guidance] = None
        self.phase_index = 0
        self.circuit_alt: Optional[float] = None

    def update(self, s, t, ap: Autopilot) -> Guidance:
        if self.guid is None:
            self.guid = Guidance(s["yaw"], s["alt_msl_m"], s["ias"])
        if self.seg is None or self.seg.done:
            self.k = (self.k + 1) % len(self.items)
            m, label, below = self.items[self.k]
            if label == "pattern_upwind":
                self.circuit_alt = self.guid.alt_m
            if below is not None and self.circuit_alt is not None:
                m = dataclasses.replace(m, alt_m=self.circuit_alt - below)
            self.seg = _Segment(m, label)
            prev = self.guid
            if prev.mode == "speed":  # capture where the climb/glide ended
                prev = Guidance(prev.heading_rad, s["alt_msl_m"], prev.ias_m_s)
            self.seg.start(s, t, prev)
            self.phase_index = self.phase_names.index(label)
        g = self.seg.guidance(s, t)
        if g.mode == "speed" and self.seg.done:
            g = Guidance(g.heading_rad, s["alt_msl_m"], g.ias_m_s)
        self.guid = g
        return g
