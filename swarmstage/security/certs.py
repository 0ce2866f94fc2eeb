"""The lab CA and one key + certificate per role (``swarmstage certs``; docs/bus.md).

Layout of a certificate folder ``DIR``::

    DIR/ca.pem  DIR/ca-key.pem          the lab CA (self-signed; its key signs the others)
    DIR/<cn>.pem  DIR/<cn>-key.pem      one per role: CN = the role, or ROLE.NAME
    DIR/hosts.txt                       the host names / addresses every certificate names

Keys are ECDSA P-256, PKCS#8 PEM, written with mode 0600. Every role certificate is both a TLS
server and client certificate (a node may be the session the others connect to, or connect to
one) and names ``localhost``, ``127.0.0.1`` and the hosts of ``certs init --hosts`` as subject
alternative names (zenoh checks the name of the host it connects to against them).
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarmstage.security.roles import ROLE_NAMES, check_role

CA_CERT = "ca.pem"
CA_KEY = "ca-key.pem"
HOSTS = "hosts.txt"
DEFAULT_DAYS = 365
LOOPBACK_HOSTS = ("localhost", "127.0.0.1")


class CertError(ValueError):
    """A certificate folder or certificate is wrong (missing, expired, foreign, ...)."""


def cert_path(folder: str | Path, cn: str) -> Path:
    return Path(folder) / f"{cn}.pem"


def key_path(folder: str | Path, cn: str) -> Path:
    return Path(folder) / f"{cn}-key.pem"


def common_name(role: str, name: str | None = None) -> str:
    """The CN of a role's certificate: ``role``, or ``role.name`` for one of several."""
    check_role(role)
    if name is None or name == "":
        return role
    if not name.replace("-", "").replace("_", "").isalnum():
        raise CertError(f"certificate name {name!r}: use letters, digits, '-', '_'")
    return f"{role}.{name}"


def role_of(cn: str) -> str:
    """The role of a certificate's CN (``planner``, ``camera.left`` -> ``camera``)."""
    return cn.split(".", 1)[0]


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    data = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, 0o600)  # an existing file keeps its mode through O_CREAT


def _write_cert(path: Path, cert: x509.Certificate) -> None:
    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def _sans(hosts: list[str]) -> x509.SubjectAlternativeName:
    names: list[x509.GeneralName] = []
    for h in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(names)


def _key_usage(*, ca: bool) -> x509.KeyUsage:
    """Signatures only (ECDSA keys: TLS needs digital_signature); the CA's key also signs
    certificates and CRLs."""
    return x509.KeyUsage(
        digital_signature=True,
        content_commitment=False,
        key_encipherment=False,
        data_encipherment=False,
        key_agreement=False,
        key_cert_sign=ca,
        crl_sign=ca,
        encipher_only=False,
        decipher_only=False,
    )


def _hosts(extra: list[str] | tuple[str, ...] = ()) -> list[str]:
    out: list[str] = []
    for h in (*LOOPBACK_HOSTS, *extra):
        h = h.strip()
        if h and h not in out:
            out.append(h)
    return out


def load_ca(folder: str | Path) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    folder = Path(folder)
    try:
        cert = x509.load_pem_x509_certificate(cert_path(folder, "ca").read_bytes())
        key = serialization.load_pem_private_key(key_path(folder, "ca").read_bytes(), None)
    except FileNotFoundError as e:
        raise CertError(
            f"{folder}: no lab CA ({e.filename}); run `swarmstage certs init`"
        ) from None
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise CertError(f"{key_path(folder, 'ca')}: not an EC key")
    return cert, key


def init_ca(
    folder: str | Path,
    *,
    days: float = DEFAULT_DAYS,
    hosts: list[str] | tuple[str, ...] = (),
    roles: tuple[str, ...] = ROLE_NAMES,
    org: str = "swarmstage lab",
) -> list[Path]:
    """A new lab CA in ``folder`` and one certificate per role (valid ``days`` days); returns
    the certificate files written. An existing CA is an error (rotate: a new folder)."""
    folder = Path(folder)
    if not days > 0:
        raise CertError(f"--days must be > 0, got {days}")
    folder.mkdir(parents=True, exist_ok=True)
    if cert_path(folder, "ca").exists():
        raise CertError(f"{folder}: a lab CA exists already (rotate into a new folder)")
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.UTC)
    subject = x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, org),
            x509.NameAttribute(NameOID.COMMON_NAME, f"{org} CA"),
        ]
    )
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_key_usage(ca=True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), False)
        .sign(key, hashes.SHA256())
    )
    _write_key(key_path(folder, "ca"), key)
    _write_cert(cert_path(folder, "ca"), cert)
    (folder / HOSTS).write_text("\n".join(_hosts(list(hosts))) + "\n")
    written = [cert_path(folder, "ca")]
    for role in roles:
        written.append(issue(folder, role, days=days))
    return written


def issue(
    folder: str | Path,
    role: str,
    name: str | None = None,
    *,
    days: float = DEFAULT_DAYS,
    not_before: dt.datetime | None = None,
    hosts: list[str] | tuple[str, ...] | None = None,
) -> Path:
    """One key + certificate signed by the folder's CA, CN ``role`` or ``role.name``; returns
    the certificate file. ``not_before`` (default now) and ``days`` set its validity (tests
    issue expired ones); ``hosts`` default to the folder's hosts.txt."""
    folder = Path(folder)
    ca_cert, ca_key = load_ca(folder)
    cn = common_name(role, name)
    if hosts is None:
        listed = folder / HOSTS
        hosts = listed.read_text().split() if listed.is_file() else []
    key = ec.generate_private_key(ec.SECP256R1())
    start = not_before or (dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5))
    end = start + dt.timedelta(days=days)
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)]))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_key_usage(ca=False), critical=True)
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .add_extension(_sans(_hosts(list(hosts))), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), False
        )
        .sign(ca_key, hashes.SHA256())
    )
    _write_key(key_path(folder, cn), key)
    _write_cert(cert_path(folder, cn), cert)
    return cert_path(folder, cn)


@dataclass(frozen=True)
class CertInfo:
    """One certificate of a folder as ``certs check`` prints it; ``problem`` is None when it
    is fine (signed by the folder's CA, within its validity, key file 0600)."""

    path: Path
    subject: str
    issuer: str
    not_after: dt.datetime
    problem: str | None

    def line(self) -> str:
        status = "ok" if self.problem is None else f"FAIL: {self.problem}"
        return (
            f"{self.path.name}: subject {self.subject}, issuer {self.issuer}, "
            f"expires {self.not_after:%Y-%m-%d %H:%M} UTC: {status}"
        )


def _cn(name: x509.Name) -> str:
    got = name.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(got[0].value) if got else name.rfc4514_string()


def check(folder: str | Path, *, now: dt.datetime | None = None) -> list[CertInfo]:
    """Every certificate of ``folder`` checked against its CA: signature, validity period,
    key file present and mode 0600, CN a known role."""
    folder = Path(folder)
    ca_cert, _ = load_ca(folder)
    now = now or dt.datetime.now(dt.UTC)
    out: list[CertInfo] = []
    for path in sorted(folder.glob("*.pem")):
        if path.name.endswith("-key.pem"):
            continue
        try:
            cert = x509.load_pem_x509_certificate(path.read_bytes())
        except ValueError as e:
            out.append(CertInfo(path, "?", "?", now, f"not a PEM certificate: {e}"))
            continue
        problem = None
        if cert.not_valid_after_utc < now:
            problem = f"expired on {cert.not_valid_after_utc:%Y-%m-%d %H:%M} UTC"
        elif cert.not_valid_before_utc > now:
            problem = f"not valid before {cert.not_valid_before_utc:%Y-%m-%d %H:%M} UTC"
        if problem is None:
            try:
                cert.verify_directly_issued_by(ca_cert)
            except (ValueError, TypeError, Exception) as e:  # InvalidSignature
                problem = f"not signed by this folder's CA ({_cn(ca_cert.subject)}): {e!r}"
        if problem is None and path.name != CA_CERT:
            cn = _cn(cert.subject)
            if role_of(cn) not in ROLE_NAMES:
                problem = f"CN {cn!r} is not a role ({', '.join(ROLE_NAMES)})"
            key = key_path(folder, path.name[: -len(".pem")])
            if problem is None and not key.is_file():
                problem = f"no key file {key.name}"
            elif problem is None and key.stat().st_mode & 0o077:
                problem = f"key file {key.name} mode {key.stat().st_mode & 0o777:o}, not 600"
        out.append(
            CertInfo(path, _cn(cert.subject), _cn(cert.issuer), cert.not_valid_after_utc, problem)
        )
    return out


def role_files(folder: str | Path, cn: str) -> tuple[Path, Path, Path]:
    """(CA certificate, the CN's certificate, its key) of a folder; CertError naming the file
    that is missing."""
    folder = Path(folder)
    files = (cert_path(folder, "ca"), cert_path(folder, cn), key_path(folder, cn))
    for f in files:
        if not f.is_file():
            raise CertError(
                f"{f}: not found (certificates for role {role_of(cn)!r}: `swarmstage certs "
                f"init {folder}` or `swarmstage certs issue {folder} {role_of(cn)} --name N`)"
            )
    return files


def folder_common_names(folder: str | Path) -> dict[str, list[str]]:
    """role -> the CNs of the folder's certificates of that role (``camera``, ``camera.left``):
    the subjects of the hub's access-control policy. A certificate issued later joins the
    policy when the hub (run or router) restarts."""
    out: dict[str, list[str]] = {}
    for path in sorted(Path(folder).glob("*.pem")):
        if path.name.endswith("-key.pem") or path.name == CA_CERT:
            continue
        try:
            cert = x509.load_pem_x509_certificate(path.read_bytes())
        except ValueError:
            continue
        cn = _cn(cert.subject)
        if role_of(cn) in ROLE_NAMES:
            out.setdefault(role_of(cn), []).append(cn)
    return out
