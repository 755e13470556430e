"""The live service answers an IMU sample without waiting for later samples (issue 15).

``companion run`` as its own process on real UDP loopback, fed RAW_IMU frames by a
pymavlink autopilot stand-in. After the warm-up the stand-in goes lock-step: it
sends IMU sample k and only sends k+1 once our ATTITUDE stamped with sample k's time
has come back. With a reorder window (the old time base: every sample held until
newer data passes it) sample k could not leave before k+1 arrives, so no answer
would ever come; released on arrival, every one is answered. Behaviour, not wall
clock: the per-sample waits are generous timeouts only.
"""

from __future__ import annotations

import random
import socket
import time

from test_service_helpers import free_ports, start_service, stop, write_config

IMU_HZ = 50.0
LOCKSTEP = 25


class Autopilot:
    """Sends ArduPilot-like frames from one UDP socket; reads what comes back."""

    def __init__(self, port: int):
        from mavlink_bridge import dialect

        self.m = dialect.mavlink
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.dest = ("127.0.0.1", port)
        self.mav = self.m.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = self.m.MAVLink(None)
        self.rng = random.Random(5)

    def send(self, msg):
        self.sock.sendto(bytes(msg.pack(self.mav)), self.dest)

    def heartbeat(self):
        m = self.m
        self.send(self.mav.heartbeat_encode(m.MAV_TYPE_FIXED_WING, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4))

    def imu(self, t_s: float):
        g = self.rng.gauss
        self.send(self.mav.raw_imu_encode(int(round(t_s * 1e6)), int(g(0, 5)), int(g(0, 5)),
                                          int(-1000 + g(0, 5)), int(g(0, 2)), int(g(0, 2)),
                                          int(g(0, 2)), 200, 0, 400))

    def our_attitudes(self, wait_s: float):
        """time_boot_ms of the ATTITUDE frames of our component received within wait_s."""
        out = []
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            try:
                data, _ = self.sock.recvfrom(65535)
            except socket.timeout:
                continue
            for msg in self.rx.parse_buffer(data) or []:
                if msg.get_type() == "ATTITUDE" and msg.get_srcComponent() == 191:
                    out.append(msg.time_boot_ms)
            if out:
                return out
        return out


def test_an_attitude_comes_out_for_each_imu_sample_before_the_next_is_sent(tmp_path):
    mav_port, zenoh_port = free_ports()
    config = write_config(tmp_path, zenoh_port)  # [service] reorder_window_s: the default
    proc = start_service(tmp_path, mav_port, config)
    ap = Autopilot(mav_port)
    try:
        t = 500.0
        for _ in range(3):
            ap.heartbeat()
            time.sleep(0.2)
        # warm-up at the stream's own pace until our ATTITUDE comes (filters designed,
        # EKF levelled on the steady IMU)
        deadline = time.monotonic() + 60.0
        answered = False
        while time.monotonic() < deadline and not answered:
            for _ in range(10):
                t += 1.0 / IMU_HZ
                ap.imu(t)
                if int(t * 50) % 50 == 0:
                    ap.heartbeat()
            answered = bool(ap.our_attitudes(0.2))
        assert answered, (tmp_path / "service.stderr").read_text()[-2000:]
        ap.our_attitudes(0.5)  # drain
        # lock-step: sample k+1 is sent only after the answer to sample k
        got = []
        for _ in range(LOCKSTEP):
            t += 1.0 / IMU_HZ
            ap.imu(t)
            t_ms = int(round(t * 1e6)) // 1000
            stamps = []
            end = time.monotonic() + 5.0
            while t_ms not in stamps and time.monotonic() < end:
                stamps += ap.our_attitudes(end - time.monotonic())
            got.append(t_ms in stamps)
        assert all(got), f"{sum(got)}/{len(got)} IMU samples answered before the next was sent"
    finally:
        ap.sock.close()
        assert stop(proc) == 0
