"""A lab's broker with a password and TLS: `mqtt://USER@…` with the password from the environment
or a file, `mqtts://` checked against a CA file — against a real Mosquitto with a password file and a
TLS listener whose certificate a throwaway CA, made here, signed."""

import datetime
import getpass
import ipaddress
import json
import shutil
import socket
import subprocess

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from spikearm.cli import main
from spikearm.scorbot.client import Access
from spikearm.scorbot.twin import Twin

from wire import Broker, free_port

PASSWORD = "s3cret-arm"
UDP = socket.SOCK_DGRAM
RUN = ["run", "--joint", "J1", "--trajectory", "0,1", "--range", "-60,60", "--mismatch", "0"]


def _certificate(subject, issuer, key, issuer_key, ca):
    now = datetime.datetime.now(datetime.timezone.utc)
    builder = (x509.CertificateBuilder().subject_name(subject).issuer_name(issuer).public_key(key.public_key())
               .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(minutes=5))
               .not_valid_after(now + datetime.timedelta(days=1))
               .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True))
    if not ca:
        loopback = x509.IPAddress(ipaddress.ip_address("127.0.0.1"))
        builder = builder.add_extension(x509.SubjectAlternativeName([loopback]), critical=False)
    return builder.sign(issuer_key, hashes.SHA256())


def _pem(path, obj):
    if isinstance(obj, x509.Certificate):
        path.write_bytes(obj.public_bytes(serialization.Encoding.PEM))
    else:
        path.write_bytes(obj.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))
    return path


def _ca(tmp_path, name):
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    return key, _certificate(subject, subject, key, key, True)


@pytest.fixture
def secure(tmp_path):
    """Mosquitto with user `lab` (PASSWORD), no anonymous access: a plain listener and a TLS one;
    returns (broker, TLS port, the CA's PEM, another CA's PEM)."""
    ca_key, ca = _ca(tmp_path, "throwaway lab CA")
    key = ec.generate_private_key(ec.SECP256R1())
    server = _certificate(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "127.0.0.1")]), ca.subject, key, ca_key,
                          False)
    passwords = tmp_path / "passwords"
    subprocess.run([shutil.which("mosquitto_passwd") or "/usr/bin/mosquitto_passwd", "-b", "-c", str(passwords), "lab",
                    PASSWORD], check=True, capture_output=True)
    broker, tls_port = Broker(tmp_path), free_port()
    broker.conf.write_text(
        f"user {getpass.getuser()}\n"  # run as root, Mosquitto would drop to a user who cannot read tmp_path
        f"per_listener_settings false\nallow_anonymous false\npassword_file {passwords}\npersistence false\n"
        f"listener {broker.port} 127.0.0.1\n"
        f"listener {tls_port} 127.0.0.1\ncafile {_pem(tmp_path / 'ca.pem', ca)}\n"
        f"certfile {_pem(tmp_path / 'server.pem', server)}\nkeyfile {_pem(tmp_path / 'server.key', key)}\n")
    broker.start()
    yield broker, tls_port, tmp_path / "ca.pem", _pem(tmp_path / "other.pem", _ca(tmp_path, "someone else")[1])
    broker.stop()


def _twin(address, access, **kw):
    twin = Twin(address, name="EDScorbotSim", udp_ref_port=free_port(UDP), udp_feedback_port=free_port(UDP), home_s=0.2,
                **kw)
    twin.access = access
    return twin.start().wait_ready()


@pytest.mark.parametrize("how", ["password", "password file, TLS"])
def test_a_run_through_a_broker_with_a_password_and_tls_completes_and_never_shows_it(secure, tmp_path, monkeypatch,
                                                                                    capsys, how):
    broker, tls_port, ca, _ = secure
    if how == "password":
        monkeypatch.setenv("SPIKEARM_MQTT_PASSWORD", PASSWORD)
        port, extra, access = broker.port, [], Access("lab")
    else:
        (tmp_path / "pw").write_text(PASSWORD + "\n")
        monkeypatch.setenv("SPIKEARM_MQTT_PASSWORD_FILE", str(tmp_path / "pw"))
        port, extra, access = tls_port, ["--mqtt-ca", str(ca)], Access("lab", True, str(ca))
    scheme = "mqtt" if not access.tls else "mqtts"
    twin = _twin(("127.0.0.1", port), access)
    try:
        main([*RUN, "--robot", f"{scheme}://lab@127.0.0.1:{port}/EDScorbotSim", *extra, "--json",
              str(tmp_path / "r.json")])
    finally:
        twin.stop()
    out, err = capsys.readouterr()
    written = (tmp_path / "r.json").read_text()
    result = json.loads(written)
    assert result["joints"][0]["completed"] and result["joints"][0]["reached"] == [0, 1]
    assert result["settings"]["transport"] == f"{scheme}://lab@127.0.0.1:{port}/EDScorbotSim"
    assert PASSWORD not in out + err + written


def test_a_wrong_password_and_an_untrusted_certificate_get_one_line_each(secure, one_line_error, monkeypatch):
    broker, tls_port, ca, other = secure
    monkeypatch.setenv("SPIKEARM_MQTT_PASSWORD", "not-it")
    err = one_line_error([*RUN, "--robot", f"mqtt://lab@127.0.0.1:{broker.port}/EDScorbotSim"])
    assert f"the MQTT broker at 127.0.0.1:{broker.port} does not let user lab in (" in err
    assert "SPIKEARM_MQTT_PASSWORD" in err and "not-it" not in err
    err = one_line_error([*RUN, "--robot", f"mqtts://lab@127.0.0.1:{tls_port}/EDScorbotSim", "--mqtt-ca", str(other)])
    assert f"the MQTT broker at 127.0.0.1:{tls_port} is not trusted (" in err and f"the CA file {other}" in err
    assert "--mqtt-ca FILE" in err
    monkeypatch.delenv("SPIKEARM_MQTT_PASSWORD")
    err = one_line_error([*RUN, "--robot", f"mqtt://lab@127.0.0.1:{broker.port}/EDScorbotSim"])
    assert "MQTT user 'lab' needs a password: set SPIKEARM_MQTT_PASSWORD" in err
    err = one_line_error([*RUN, "--robot", f"mqtt://lab:{PASSWORD}@127.0.0.1:{broker.port}/EDScorbotSim"])
    assert "holds a password" in err and PASSWORD not in err and "never on the command line" in err
    err = one_line_error([*RUN, "--robot", f"mqtt://127.0.0.1:{broker.port}/EDScorbotSim", "--mqtt-ca", str(ca)])
    assert "--mqtt-ca" in err and "mqtts://" in err


def test_the_twin_refuses_an_untrusted_broker_and_says_a_refused_login(secure, monkeypatch):
    broker, tls_port, _, other = secure
    monkeypatch.setenv("SPIKEARM_MQTT_PASSWORD", "not-it")
    untrusting = Twin(("127.0.0.1", tls_port), udp_ref_port=free_port(UDP), udp_feedback_port=free_port(UDP))
    untrusting.access = Access("lab", True, str(other))
    with pytest.raises(ValueError, match=f"127.0.0.1:{tls_port} is not trusted"):
        untrusting.start()
    lines = []
    twin = Twin(broker.address, udp_ref_port=free_port(UDP), udp_feedback_port=free_port(UDP))
    twin.say, twin.access = lines.append, Access("lab")
    twin.start()
    try:
        with pytest.raises(TimeoutError):
            twin.wait_ready(3.0)
    finally:
        twin.stop()
    assert any("does not let user lab in" in line and "serving the UDP link only" in line for line in lines), lines
