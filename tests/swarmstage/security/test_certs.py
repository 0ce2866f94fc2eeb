"""`swarmstage certs`: the lab CA and the role certificates (swarmstage/security/certs.py)."""

from __future__ import annotations

import datetime as dt
import shutil
import stat
import subprocess
import sys

import pytest
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarmstage.security import certs
from swarmstage.security.roles import ROLE_NAMES


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "swarmstage", "certs", *args],
        capture_output=True,
        text=True,
        timeout=60,
    )


def _load(path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def test_init_makes_a_ca_and_one_certificate_per_role(tmp_path):
    lab = tmp_path / "lab"
    out = _cli("init", str(lab), "--days", "30", "--hosts", "192.0.2.10,lab-pc")
    assert out.returncode == 0, out.stderr
    ca = _load(lab / "ca.pem")
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    for role in ROLE_NAMES:
        cert = _load(lab / f"{role}.pem")
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == role
        assert cert.issuer == ca.subject
        cert.verify_directly_issued_by(ca)
        life = cert.not_valid_after_utc - cert.not_valid_before_utc
        assert abs(life - dt.timedelta(days=30)) < dt.timedelta(seconds=1)
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert ExtendedKeyUsageOID.CLIENT_AUTH in eku and ExtendedKeyUsageOID.SERVER_AUTH in eku
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert set(san.get_values_for_type(x509.DNSName)) == {"localhost", "lab-pc"}
        assert {str(a) for a in san.get_values_for_type(x509.IPAddress)} == {
            "127.0.0.1",
            "192.0.2.10",
        }
    for key in [lab / "ca-key.pem", *(lab / f"{r}-key.pem" for r in ROLE_NAMES)]:
        assert stat.S_IMODE(key.stat().st_mode) == 0o600, key
    # a second init over the same CA is refused (rotation goes to a new folder)
    again = _cli("init", str(lab))
    assert again.returncode == 2 and "exists already" in again.stderr


def test_issue_names_a_second_certificate_of_a_role(tmp_path):
    certs.init_ca(tmp_path, roles=("camera",))
    out = _cli("issue", str(tmp_path), "camera", "--name", "left", "--days", "7")
    assert out.returncode == 0, out.stderr
    cert = _load(tmp_path / "camera.left.pem")
    assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "camera.left"
    assert stat.S_IMODE((tmp_path / "camera.left-key.pem").stat().st_mode) == 0o600
    assert sorted(certs.folder_common_names(tmp_path)["camera"]) == ["camera", "camera.left"]
    bad = _cli("issue", str(tmp_path), "admin")
    assert bad.returncode == 2 and "no role 'admin'" in bad.stderr


def test_check_prints_every_certificate_and_fails_on_expired_or_foreign(tmp_path):
    lab, other = tmp_path / "lab", tmp_path / "other"
    certs.init_ca(lab, roles=("planner", "viewer"))
    ok = _cli("check", str(lab))
    assert ok.returncode == 0, ok.stderr
    lines = ok.stdout.splitlines()
    assert len(lines) == 3  # ca, planner, viewer
    planner = next(line for line in lines if line.startswith("planner.pem"))
    expiry = _load(lab / "planner.pem").not_valid_after_utc
    assert "subject planner" in planner and "issuer swarmstage lab CA" in planner
    assert f"expires {expiry:%Y-%m-%d %H:%M} UTC: ok" in planner
    # an expired one, signed by the lab CA
    certs.issue(lab, "operator", "old", not_before=dt.datetime(2020, 1, 1, tzinfo=dt.UTC), days=1)
    # a foreign one: another CA's operator certificate copied in
    certs.init_ca(other, roles=("operator",))
    shutil.copy(other / "operator.pem", lab / "operator.pem")
    shutil.copy(other / "operator-key.pem", lab / "operator-key.pem")
    bad = _cli("check", str(lab))
    assert bad.returncode == 1
    by_file = {line.split(":", 1)[0]: line for line in bad.stdout.splitlines()}
    assert "FAIL: expired on 2020-01-02 00:00 UTC" in by_file["operator.old.pem"]
    assert "FAIL: not signed by this folder's CA" in by_file["operator.pem"]
    assert by_file["planner.pem"].endswith(": ok")
    assert "2 of 5 certificates fail" in bad.stderr


def test_a_key_readable_by_others_fails_the_check(tmp_path):
    certs.init_ca(tmp_path, roles=("radio",))
    (tmp_path / "radio-key.pem").chmod(0o644)
    infos = {i.path.name: i for i in certs.check(tmp_path)}
    assert infos["radio.pem"].problem == "key file radio-key.pem mode 644, not 600"


def test_role_files_name_what_is_missing(tmp_path):
    certs.init_ca(tmp_path, roles=("radio",))
    with pytest.raises(certs.CertError, match="tracker.pem: not found"):
        certs.role_files(tmp_path, "tracker")
