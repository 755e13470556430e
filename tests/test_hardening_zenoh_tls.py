"""examples/zenoh-secure.json5 works and refuses who it should: the service's Zenoh
side (companion.service.zenoh_feed.ZenohFeed opened from that file) publishes under
companion/1/**; a ground station with a certificate from our CA and an allowed
common name receives it; a peer with a certificate from another CA, a peer with no
certificate, and a peer from our CA whose name is not in the access-control list
receive nothing; and what the listed ground station publishes under companion/**
does not reach the service. Certificates: a throwaway CA made here (cryptography).
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import socket
import threading
import time
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "zenoh-secure.json5"


def _name(cn):
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write_key(key, path):
    path.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                       serialization.NoEncryption()))


def make_ca(folder: Path, stem: str):
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(_name(f"{stem} CA")).issuer_name(_name(f"{stem} CA"))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
            .sign(key, hashes.SHA256()))
    (folder / f"{stem}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return key, cert


def make_cert(folder: Path, stem: str, cn: str, ca):
    ca_key, ca_cert = ca
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(ca_cert.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                                        x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                           critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .sign(ca_key, hashes.SHA256()))
    (folder / f"{stem}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    _write_key(key, folder / f"{stem}-key.pem")


def free_tcp_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    d = tmp_path_factory.mktemp("tls")
    ca = make_ca(d, "ca")
    make_cert(d, "companion", "localhost", ca)  # the service; name checked on connect
    make_cert(d, "ground", "ground-station", ca)  # in the access-control list
    make_cert(d, "intruder", "intruder", ca)  # our CA, but not listed
    rogue = make_ca(d, "rogue-ca")
    make_cert(d, "rogue", "ground-station", rogue)  # the right name from the wrong CA
    return d


def service_config(pki: Path, port: int) -> Path:
    text = EXAMPLE.read_text().replace("/etc/companion/tls/", f"{pki}/").replace("127.0.0.1:7447",
                                                                                   f"127.0.0.1:{port}")
    path = pki / f"service-{port}.json5"
    path.write_text(text)
    return path


def client_config(pki: Path, port: int, stem, ca="ca"):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(pki / f"{ca}.pem")))
    if stem is not None:
        conf.insert_json5("transport/link/tls/enable_mtls", "true")
        conf.insert_json5("transport/link/tls/connect_certificate", json.dumps(str(pki / f"{stem}.pem")))
        conf.insert_json5("transport/link/tls/connect_private_key", json.dumps(str(pki / f"{stem}-key.pem")))
    conf.insert_json5("connect/timeout_ms", "3000")
    return conf


def listen(conf, seconds: float):
    """Keys received under companion/** within ``seconds`` (None: could not connect)."""
    got = []
    try:
        session = zenoh.open(conf)
    except Exception:  # noqa: BLE001 - a refused TLS handshake ends here in client mode
        return None
    try:
        sub = session.declare_subscriber("companion/**", lambda s: got.append(str(s.key_expr)))
        time.sleep(seconds)  # the routes (and the queryable) reach a new session first
        replies = []
        try:
            for reply in session.get("companion/*/status", timeout=1.0):
                if reply.ok is not None:
                    replies.append(str(reply.ok.key_expr))
        except Exception:  # noqa: BLE001
            pass
        sub.undeclare()
        return got + [f"reply:{k}" for k in replies]
    finally:
        session.close()


def test_secure_example_lets_only_the_listed_ground_station_in(pki):
    from companion.service.zenoh_feed import ZenohFeed, zenoh_config

    port = free_tcp_port()
    feed = ZenohFeed(zenoh_config(str(service_config(pki, port)), ""), "companion",
                     lambda: {"schema": 1, "ok": True})
    feed.bind(1)
    received_by_service = []
    service_sub = feed.session.declare_subscriber("companion/**",
                                                  lambda s: received_by_service.append(str(s.key_expr)))
    stop = threading.Event()

    def publish():
        while not stop.is_set():
            feed.put("attitude", {"schema": 1, "roll_deg": 1.0})
            stop.wait(0.05)

    publisher = threading.Thread(target=publish, daemon=True)
    publisher.start()
    try:
        ground = listen(client_config(pki, port, "ground"), 1.5)
        intruder = listen(client_config(pki, port, "intruder"), 1.5)
        rogue = listen(client_config(pki, port, "rogue", ca="ca"), 1.0)
        no_cert = listen(client_config(pki, port, None), 1.0)
        # the listed ground station tries to publish under companion/**
        session = zenoh.open(client_config(pki, port, "ground"))
        before = len(received_by_service)
        for _ in range(10):
            session.put("companion/1/health", '{"forged": true}')
            time.sleep(0.05)
        time.sleep(0.5)
        session.close()
        forged = [k for k in received_by_service[before:] if k.endswith("/health")]
    finally:
        stop.set()
        publisher.join(timeout=2)
        service_sub.undeclare()
        feed.close()
    assert ground and "companion/1/attitude" in ground, ground
    assert any(k.startswith("reply:companion/") for k in ground), "the status query got no reply"
    assert not intruder, f"not in the access-control list, yet received {intruder[:3]}"
    assert not rogue, f"certificate from another CA, yet received {rogue[:3]}"
    assert not no_cert, f"no client certificate, yet received {no_cert[:3]}"
    assert forged == [], "a ground station's put under companion/** reached the service"
