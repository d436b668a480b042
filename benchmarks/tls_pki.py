"""A throwaway PKI for the TLS tests and the hostile probe, made with the `openssl` command (the same
commands as docs/bus.md, Security): one CA, and for each name a certificate with that common name,
valid for 127.0.0.1 and localhost, usable by a listening cell and by a connecting client. EC P-256
keys: made in milliseconds. Here, not in tests/, because benchmarks/hostile.py makes one too (a
benchmark never imports from tests/).

    ca, ids = make_pki(tmp, ["cell0", "operator"])
    two = make_identity(tmp, "two-cn", subject="/CN=operator/CN=visitor")   # what Zenoh's ACL reads as operator
    old = make_expired(tmp, "operator-old")                                  # expired yesterday
"""

from __future__ import annotations

import datetime
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Identity:
    certificate: str
    private_key: str


_EC = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
_EXTENSIONS = ("subjectAltName=IP:127.0.0.1,DNS:localhost\nbasicConstraints=CA:FALSE\n"
               "keyUsage=digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\n")


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=30)


def make_pki(directory: Path, names: list[str]) -> tuple[str, dict[str, Identity]]:
    """`(ca.pem path, {name: Identity})` written into `directory`."""
    assert shutil.which("openssl"), "the TLS tests make their certificates with the openssl command"
    _openssl("req", "-x509", *_EC, "-keyout", "ca.key", "-out", "ca.pem", "-days", "2", "-subj", "/CN=graspcell-test-ca",
             "-addext", "basicConstraints=critical,CA:TRUE", "-addext", "keyUsage=critical,keyCertSign,cRLSign",
             cwd=directory)
    return str(directory / "ca.pem"), {name: make_identity(directory, name) for name in names}


def make_identity(directory: Path, name: str, subject: str | None = None, extensions: str = _EXTENSIONS) -> Identity:
    """`name.pem` and `name.key`, signed by the CA `make_pki` wrote into `directory`; `subject` in openssl's
    `-subj` form (default `/CN=name`), so `/CN=operator/CN=visitor` makes a subject with two CNs
    (`/CN=operator+CN=visitor`: both in one multi-valued RDN)."""
    (directory / f"{name}.ext").write_text(extensions)
    multi = ["-multivalue-rdn"] if subject and "+" in subject else []   # /CN=a+CN=b: two CNs in one RDN
    _openssl("req", *_EC, *multi, "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", subject or f"/CN={name}",
             cwd=directory)
    _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
             "-out", f"{name}.pem", "-days", "2", "-extfile", f"{name}.ext", cwd=directory)
    return Identity(str(directory / f"{name}.pem"), str(directory / f"{name}.key"))


def make_expired(directory: Path, name: str, common_name: str = "operator") -> Identity:
    """A certificate of the same CA that expired a day ago (`openssl x509 -req -days` cannot date one in
    the past, so the `cryptography` builder makes it)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    ca = x509.load_pem_x509_certificate((directory / "ca.pem").read_bytes())
    ca_key = serialization.load_pem_private_key((directory / "ca.key").read_bytes(), password=None)
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.timezone.utc)
    certificate = (x509.CertificateBuilder()
                   .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)]))
                   .issuer_name(ca.subject).public_key(key.public_key()).serial_number(x509.random_serial_number())
                   .not_valid_before(now - datetime.timedelta(days=3)).not_valid_after(now - datetime.timedelta(days=1))
                   .sign(ca_key, hashes.SHA256()))
    (directory / f"{name}.pem").write_bytes(certificate.public_bytes(serialization.Encoding.PEM))
    (directory / f"{name}.key").write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                                              serialization.NoEncryption()))
    return Identity(str(directory / f"{name}.pem"), str(directory / f"{name}.key"))
