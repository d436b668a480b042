"""A throwaway PKI for the TLS tests, made with the `openssl` command (the same commands as docs/bus.md,
Security): one CA, and for each name a certificate with that common name, valid for 127.0.0.1 and
localhost, usable by a listening cell and by a connecting client. EC P-256 keys: made in milliseconds."""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Identity:
    certificate: str
    private_key: str


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=30)


def make_pki(directory: Path, names: list[str]) -> tuple[str, dict[str, Identity]]:
    """`(ca.pem path, {name: Identity})` written into `directory`."""
    assert shutil.which("openssl"), "the TLS tests make their certificates with the openssl command"
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    _openssl("req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", "-days", "2", "-subj", "/CN=graspcell-test-ca",
             "-addext", "basicConstraints=critical,CA:TRUE", "-addext", "keyUsage=critical,keyCertSign,cRLSign",
             cwd=directory)
    ids = {}
    for name in names:
        (directory / f"{name}.ext").write_text(
            "subjectAltName=IP:127.0.0.1,DNS:localhost\nbasicConstraints=CA:FALSE\n"
            "keyUsage=digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\n")
        _openssl("req", *ec, "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={name}", cwd=directory)
        _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
                 "-out", f"{name}.pem", "-days", "2", "-extfile", f"{name}.ext", cwd=directory)
        ids[name] = Identity(str(directory / f"{name}.pem"), str(directory / f"{name}.key"))
    return str(directory / "ca.pem"), ids
