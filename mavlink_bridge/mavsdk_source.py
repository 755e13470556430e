"""MAVSDK-Python (4.x, the native ``cmavsdk`` binding) as an input path:
``companion run --source mavsdk --mavlink udpin://0.0.0.0:14550``.

For integrators whose stack already talks MAVSDK. Telemetry subscriptions
(``Mavsdk`` → ``add_any_connection`` → ``first_autopilot`` → ``Telemetry``) are
turned back into the MAVLink fields they came from and handed to the very same
:class:`~mavlink_bridge.decode.Decoder`, so scaling, validation and the resulting
samples are identical to the pymavlink path by construction (the tests compare
them on a real log). MAVSDK's units are undone here:

==================================  ===============================================
MAVSDK subscription                 MAVLink message it came from (as decoded)
==================================  ===============================================
``raw_imu`` (values passed raw)     RAW_IMU (ArduPilot: mG, mrad/s, mGauss)
``imu`` (SI)                        HIGHRES_IMU (PX4)
ATTITUDE via ``MavlinkDirect``      ATTITUDE (rad, rad/s), fields as sent, only
                                    from the autopilot's component (below)
``raw_gps`` (deg, m, m/s) + ``gps_info`` (fix, satellites)
                                    GPS_RAW_INT
``fixedwing_metrics``               VFR_HUD (untimed, as in MAVLink)
``scaled_pressure`` (hPa, °C)       SCALED_PRESSURE
``wind`` (NED m/s, no time)         WIND_COV, untimed
==================================  ===============================================

ATTITUDE is read raw (``MavlinkDirect``) and only from the autopilot's component:
MAVSDK's ``Telemetry.attitude_euler`` merges ATTITUDE from every component of the
system, so our own ATTITUDE looped back by a router (or another companion's) would
pass for the autopilot's and mask an AHRS loss. The other subscriptions carry
messages only an autopilot sends.

Not available through MAVSDK telemetry, so absent on this path: SCALED_IMU2/3,
GLOBAL_POSITION_INT timing, AHRS2, ArduPilot WIND, AOA_SSA. Stream requests: the same
MAV_CMD_SET_MESSAGE_INTERVAL set and rates as the pymavlink path
(:func:`mavlink_bridge.link.stream_requests`), sent through MAVSDK (which retries and
matches each COMMAND_ACK); accepted / refused / unanswered are counted and logged.
MAVSDK itself sends REQUEST_MESSAGE / REQUEST_AUTOPILOT_CAPABILITIES and its own
HEARTBEAT (component ``component_id``); this module sends no other command. MAVSDK's
own log lines go to Python logging (logger ``mavsdk``) without its ANSI colours.
Callbacks arrive on MAVSDK's thread; messages are queued with their receive time
(monotonic) for the service's main thread.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from collections import Counter
from types import SimpleNamespace
from typing import List, Optional, Tuple

log = logging.getLogger(__name__)

MAV_AUTOPILOT = {"PX4": 12, "ARDUPILOT": 3, "GENERIC": 0}
#: MAVSDK Vehicle enum name -> MAV_TYPE (only the ones that matter for logs)
MAV_TYPE = {"FIXED_WING": 1, "QUADROTOR": 2, "HELICOPTER": 4, "HEXAROTOR": 13, "OCTOROTOR": 14,
            "VTOL_TAILSITTER_DUOROTOR": 19, "VTOL_FIXEDROTOR": 22}


class FakeMessage(SimpleNamespace):
    """Just enough of a pymavlink message for the decoder."""

    def __init__(self, mtype: str, src: Tuple[int, int] = (1, 1), **fields):
        super().__init__(**fields)
        self._type = mtype
        self._src = src

    def get_type(self) -> str:
        return self._type

    def get_srcSystem(self) -> int:
        return self._src[0]

    def get_srcComponent(self) -> int:
        return self._src[1]


#: the autopilot's component (MAV_COMP_ID_AUTOPILOT1): the one first_autopilot finds
AUTOPILOT_COMPONENT = 1
_MAVSDK_LEVELS = {0: logging.DEBUG, 1: logging.INFO, 2: logging.WARNING, 3: logging.ERROR}


def route_mavsdk_log() -> None:
    """MAVSDK's log lines into Python logging: no ANSI colour codes in the journal, and
    the service's log level applies to them (debug chatter at DEBUG)."""
    from mavsdk.logging import log_subscribe

    mlog = logging.getLogger("mavsdk")

    def handler(level, message, _file, _line) -> bool:
        mlog.log(_MAVSDK_LEVELS.get(int(level), logging.INFO), "%s", message)
        return True  # suppress MAVSDK's own coloured stdout line

    log_subscribe(handler)


class MavsdkSource:
    """Connects with MAVSDK and queues (FakeMessage, receive_time) tuples."""

    def __init__(self, url: str, component_id: int = 191, system_id: int = 0,
                 connect_timeout_s: float = 10.0, clock=time.monotonic):
        from mavsdk import ComponentType, Configuration, Mavsdk

        route_mavsdk_log()
        self.url = url
        self.clock = clock
        if system_id:
            cfg = Configuration.create_manual(system_id, component_id, True)
        else:
            cfg = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
            cfg.component_id = component_id
        self._mavsdk = Mavsdk(cfg)
        self.queue: "queue.Queue[Tuple[FakeMessage, float]]" = queue.Queue(maxsize=10000)
        self.dropped = 0
        self.connect_timeout_s = connect_timeout_s
        self.system = None
        self.telemetry = None
        self.system_id: Optional[int] = None
        self.autopilot: Optional[int] = None
        self._gps_info = None
        self.direct = None
        #: frames not taken: ATTITUDE from other components (our own looped back …)
        self.ignored: Counter = Counter()
        self.requests: Counter = Counter()  # accepted / refused / unanswered
        self._req_lock = threading.Lock()

    # -- lifecycle -----------------------------------------------------------
    def open(self) -> None:
        """Add the connection (raises ValueError if MAVSDK refuses the URL)."""
        result = self._mavsdk.add_any_connection(self.url)
        if int(result) != 0:
            raise ValueError(f"MAVSDK cannot open {self.url!r}: {result!r}")

    def connect(self) -> bool:
        """Open and wait for an autopilot; False if none appeared in time."""
        self.open()
        return self.wait_autopilot(self.connect_timeout_s)

    def wait_autopilot(self, timeout_s: float) -> bool:
        """Wait for the first autopilot and subscribe; False on timeout."""
        from mavsdk.plugins.mavlink_direct import MavlinkDirect
        from mavsdk.plugins.telemetry import Telemetry

        system = self._mavsdk.first_autopilot(timeout_s)
        if system is None:
            return False
        self.system = system
        self.system_id = system.get_system_id()
        self.autopilot = MAV_AUTOPILOT.get(system.autopilot_type().name)
        vehicle = getattr(system.vehicle_type(), "name", "")
        self.telemetry = Telemetry(system)
        self._put(FakeMessage("HEARTBEAT", (self.system_id, 1), type=MAV_TYPE.get(vehicle, 0),
                              autopilot=self.autopilot if self.autopilot is not None else 0,
                              base_mode=0, system_status=0))
        t = self.telemetry
        t.subscribe_raw_imu(self._on_raw_imu)
        t.subscribe_imu(self._on_imu)
        self.direct = MavlinkDirect(system)
        self.direct.subscribe_message("ATTITUDE", self._on_attitude)
        t.subscribe_gps_info(self._on_gps_info)
        t.subscribe_raw_gps(self._on_raw_gps)
        t.subscribe_fixedwing_metrics(self._on_fixedwing)
        t.subscribe_scaled_pressure(self._on_pressure)
        t.subscribe_wind(self._on_wind)
        log.info("MAVSDK: autopilot system %d (%s) on %s", self.system_id,
                 system.autopilot_type().name, self.url)
        return True

    def get(self, timeout_s: float) -> List[Tuple[FakeMessage, float]]:
        """Everything queued, waiting at most ``timeout_s`` for the first item."""
        out = []
        try:
            out.append(self.queue.get(timeout=timeout_s))
            while True:
                out.append(self.queue.get_nowait())
        except queue.Empty:
            pass
        return out

    def close(self) -> None:
        try:
            self._mavsdk.destroy()
        except Exception:  # pragma: no cover
            pass

    # -- callbacks (MAVSDK thread) -------------------------------------------
    def _put(self, msg: FakeMessage) -> None:
        try:
            self.queue.put_nowait((msg, self.clock()))
        except queue.Full:
            self.dropped += 1

    def _src(self):
        return (self.system_id or 1, 1)

    def _on_raw_imu(self, d, _ud=None) -> None:
        a, g, m = d.acceleration_frd, d.angular_velocity_frd, d.magnetic_field_frd
        self._put(FakeMessage("RAW_IMU", self._src(), time_usec=d.timestamp_us, id=0,
                              xacc=a.forward_m_s2, yacc=a.right_m_s2, zacc=a.down_m_s2,
                              xgyro=g.forward_rad_s, ygyro=g.right_rad_s, zgyro=g.down_rad_s,
                              xmag=m.forward_gauss, ymag=m.right_gauss, zmag=m.down_gauss))

    def _on_imu(self, d, _ud=None) -> None:
        a, g, m = d.acceleration_frd, d.angular_velocity_frd, d.magnetic_field_frd
        self._put(FakeMessage("HIGHRES_IMU", self._src(), time_usec=d.timestamp_us, id=0,
                              xacc=a.forward_m_s2, yacc=a.right_m_s2, zacc=a.down_m_s2,
                              xgyro=g.forward_rad_s, ygyro=g.right_rad_s, zgyro=g.down_rad_s,
                              xmag=m.forward_gauss, ymag=m.right_gauss, zmag=m.down_gauss,
                              fields_updated=0x1FF, abs_pressure=math.nan, diff_pressure=math.nan,
                              pressure_alt=math.nan, temperature=d.temperature_degc))

    def _on_attitude(self, m, _ud=None) -> None:
        if (m.system_id, m.component_id) != (self.system_id, AUTOPILOT_COMPONENT):
            self.ignored[f"{m.message_name} from {m.system_id}/{m.component_id}"] += 1
            return
        f = json.loads(m.fields_json)
        self._put(FakeMessage("ATTITUDE", self._src(), **{k: f.get(k, math.nan) for k in (
            "time_boot_ms", "roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed")}))

    # -- stream requests -----------------------------------------------------
    def request_streams(self, imu_rate_hz: float, other_rate_hz: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL for the pipeline's streams (same set and rates as
        the pymavlink path); the answers land in :attr:`requests`. Returns the count sent."""
        from mavlink_bridge.link import stream_requests
        from mavsdk.plugins.mavlink_direct import MavlinkMessage

        if self.direct is None:
            return 0
        with self._req_lock:
            self.requests.clear()
        items = stream_requests(self.autopilot, imu_rate_hz, other_rate_hz)
        for name, msg_id, interval_us in items:
            fields = {"target_system": self.system_id, "target_component": AUTOPILOT_COMPONENT,
                      "command": 511, "confirmation": 0, "param1": msg_id, "param2": interval_us,
                      "param3": 0, "param4": 0, "param5": 0, "param6": 0, "param7": 0}
            cmd = MavlinkMessage("COMMAND_LONG", 0, 0, self.system_id, AUTOPILOT_COMPONENT,
                                 json.dumps(fields))
            self.direct.send_command_async(cmd, self._on_ack, name)
        return len(items)

    def _on_ack(self, result, ack, name) -> None:
        from mavsdk.plugins.mavlink_direct import MavlinkDirectResult

        if result != MavlinkDirectResult.SUCCESS:
            outcome = "unanswered"
        else:
            outcome = "accepted" if json.loads(ack.fields_json).get("result") == 0 else "refused"
        with self._req_lock:
            self.requests[outcome] += 1
        log.debug("SET_MESSAGE_INTERVAL %s: %s", name, outcome)

    def request_data_streams(self, imu_rate_hz: float, other_rate_hz: float) -> int:
        """ArduPilot's REQUEST_DATA_STREAM fallback, as the pymavlink path sends it."""
        from mavlink_bridge.link import data_stream_requests
        from mavsdk.plugins.mavlink_direct import MavlinkMessage

        sent = 0
        for stream_id, rate in data_stream_requests(imu_rate_hz, other_rate_hz):
            fields = {"target_system": self.system_id, "target_component": AUTOPILOT_COMPONENT,
                      "req_stream_id": stream_id, "req_message_rate": rate, "start_stop": 1}
            try:
                self.direct.send_message(MavlinkMessage(
                    "REQUEST_DATA_STREAM", 0, 0, self.system_id, AUTOPILOT_COMPONENT,
                    json.dumps(fields)))
                sent += 1
            except Exception as exc:  # MavlinkDirectError: count it, never stop the service
                log.warning("MAVSDK: REQUEST_DATA_STREAM not sent (%s)", exc)
        return sent

    def request_counts(self) -> dict:
        """{accepted, refused, unanswered} so far for the last :meth:`request_streams`."""
        with self._req_lock:
            return {k: self.requests[k] for k in ("accepted", "refused", "unanswered")}

    def _on_gps_info(self, d, _ud=None) -> None:
        self._gps_info = d

    def _on_raw_gps(self, d, _ud=None) -> None:
        info = self._gps_info
        fix = int(getattr(info, "fix_type", 0)) if info is not None else 0
        sats = int(getattr(info, "num_satellites", 255)) if info is not None else 255
        self._put(FakeMessage(
            "GPS_RAW_INT", self._src(), time_usec=d.timestamp_us, fix_type=fix,
            lat=int(round(d.latitude_deg * 1e7)), lon=int(round(d.longitude_deg * 1e7)),
            alt=int(round(d.absolute_altitude_m * 1e3)),
            vel=int(round(d.velocity_m_s * 100)) if math.isfinite(d.velocity_m_s) else 65535,
            cog=int(round(d.cog_deg * 100)) if math.isfinite(d.cog_deg) else 65535,
            satellites_visible=sats, h_acc=int(round(d.horizontal_uncertainty_m * 1e3)),
            v_acc=int(round(d.vertical_uncertainty_m * 1e3)),
            vel_acc=int(round(d.velocity_uncertainty_m_s * 1e3))))

    def _on_fixedwing(self, d, _ud=None) -> None:
        self._put(FakeMessage("VFR_HUD", self._src(), airspeed=d.airspeed_m_s,
                              groundspeed=d.groundspeed_m_s, heading=d.heading_deg,
                              throttle=d.throttle_percentage, alt=d.absolute_altitude_m,
                              climb=d.climb_rate_m_s))

    def _on_pressure(self, d, _ud=None) -> None:
        self._put(FakeMessage("SCALED_PRESSURE", self._src(), time_boot_ms=d.timestamp_us / 1000.0,
                              press_abs=d.absolute_pressure_hpa,
                              press_diff=d.differential_pressure_hpa,
                              temperature=d.temperature_deg * 100.0))

    def _on_wind(self, d, _ud=None) -> None:
        self._put(FakeMessage("WIND_COV", self._src(), time_usec=math.nan, wind_x=d.wind_x_ned_m_s,
                              wind_y=d.wind_y_ned_m_s, wind_z=d.wind_z_ned_m_s))
