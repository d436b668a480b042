"""Signed commands: the cell judges who sends a command by a signature over it, made with the key of the
sender's certificate, and not only by Zenoh's access control, which names a TLS peer by the *first*
CN of its certificate (so `CN=operator, CN=visitor` passes as `operator`) and sees only the neighbour
link. Zenoh-free: the request is a plain dict (docs/bus.md, Security, "Signed commands").

    signed = sign_command({"command": "stop", "args": {}}, "cell0", "operator.pem", "operator.key")
    verifier = CommandVerifier.from_files("cell0", "ca.pem", ["operator"])
    verifier.check(signed["command"], signed["args"], signed["auth"])   # None: it may command; else why not

`auth` is `{"certificate": PEM, "t": unix s (integer), "nonce": hex, "signature": base64}`; the
signature is over `signed_bytes(cell, command, args, t, nonce)`: ECDSA-SHA256 (DER) for an EC key,
PKCS#1 v1.5 SHA-256 for RSA, Ed25519 as is: what `openssl dgst -sha256 -sign KEY` (EC, RSA) and
`openssl pkeyutl -sign -rawin` (Ed25519) write, so a tool in any language can sign.
"""

from __future__ import annotations

import base64
import binascii
import json
import re
import secrets
import threading
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

from cryptography import x509
from cryptography.exceptions import InvalidSignature, UnsupportedAlgorithm
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec, ed25519, padding, rsa
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from adapters.core.errors import BadInput, ConfigError

SIGNED = "graspcell.signed-command/1"
"""Part of the signed bytes: a signature made for anything else with the same key is not a command."""
MAX_SKEW_S = 60
"""How far `t` may be from the cell's clock. Machines on NTP agree within a second; a minute forgives a
badly set clock, yet bounds how long a command captured in flight (a hub forwards it in clear inside
its process) can be replayed: the nonces seen are kept only in memory, for this long."""
MAX_CERTIFICATE_CHARS = 6144
"""An RSA-4096 certificate with a few SANs is about 2 KiB of PEM; the whole signed command must fit the
command desk's 8 KiB (controller/cycle/commands.py MAX_PAYLOAD_BYTES)."""
MAX_SIGNATURE_CHARS = 1400
"""base64 of an RSA-8192 signature is 1368 characters; EC P-256 is about 96."""
NONCE_BYTES = 16
_NONCE = re.compile(r"[0-9a-fA-F]{16,64}")
MAX_NONCES = 4096
"""Signed commands remembered at once (those of the last 2 x MAX_SKEW_S). Only commands with a valid
signature are remembered, so only a commander can fill it; then it refuses rather than forgets."""
_AUTH_FIELDS = ("certificate", "t", "nonce", "signature")


def signed_bytes(cell: str, command: str, args: dict[str, Any], t: int, nonce: str) -> bytes:
    """What is signed: sorted keys, no spaces, ASCII escapes (`\\u00e9`), so every signer writes the same bytes."""
    body = {"schema": SIGNED, "cell": cell, "command": command, "args": args, "t": t, "nonce": nonce}
    return json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False).encode("ascii")


# ---------------------------------------------------------------- signing (the clients)


class Signer:
    """A client's certificate and key, read once (`from_files`), signing each command when it is sent."""

    def __init__(self, certificate_pem: str, key):
        self.certificate_pem = certificate_pem
        self._key = key

    @classmethod
    def from_files(cls, certificate_pem_path: str, key_pem_path: str) -> "Signer":
        """BadInput (one line, naming the file) for a file that is not a PEM certificate, not an
        unencrypted EC, RSA or Ed25519 key, or not the key of that certificate."""
        try:
            certificate = x509.load_pem_x509_certificate(_read(certificate_pem_path, "certificate"))
        except ValueError:
            raise BadInput(f"certificate '{certificate_pem_path}': not a PEM X.509 certificate") from None
        try:
            key = serialization.load_pem_private_key(_read(key_pem_path, "private key"), password=None)
        except (ValueError, TypeError, UnsupportedAlgorithm):
            raise BadInput(f"private key '{key_pem_path}': not an unencrypted PEM private key") from None
        if not isinstance(key, (ec.EllipticCurvePrivateKey, rsa.RSAPrivateKey, ed25519.Ed25519PrivateKey)):
            raise BadInput(f"private key '{key_pem_path}': a {type(key).__name__}; commands are signed with EC, RSA or Ed25519")
        spki = serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo
        if key.public_key().public_bytes(*spki) != certificate.public_key().public_bytes(*spki):
            raise BadInput(f"private key '{key_pem_path}' is not the key of the certificate '{certificate_pem_path}'")
        pem = certificate.public_bytes(serialization.Encoding.PEM).decode("ascii")   # the first block alone
        if len(pem) > MAX_CERTIFICATE_CHARS:
            raise BadInput(f"certificate '{certificate_pem_path}': {len(pem)} characters of PEM; a cell takes "
                           f"at most {MAX_CERTIFICATE_CHARS}")
        return cls(pem, key)

    def sign(self, request: dict[str, Any], cell: str, *, t: int | None = None, nonce: str | None = None) -> dict[str, Any]:
        """`request` with its `auth` field, for `cell` only (a signature names the cell)."""
        args = request.get("args")
        args = {} if args is None else args   # as the cell reads a missing or null args
        t = int(time.time()) if t is None else t
        nonce = secrets.token_hex(NONCE_BYTES) if nonce is None else nonce
        try:
            data = signed_bytes(cell, request["command"], args, t, nonce)
        except (TypeError, ValueError) as exc:   # NaN, or something JSON cannot write
            raise BadInput(f"{request['command']}: args cannot be signed: {exc}") from None
        if isinstance(self._key, ec.EllipticCurvePrivateKey):
            signature = self._key.sign(data, ec.ECDSA(hashes.SHA256()))
        elif isinstance(self._key, rsa.RSAPrivateKey):
            signature = self._key.sign(data, padding.PKCS1v15(), hashes.SHA256())
        else:
            signature = self._key.sign(data)
        auth = {"certificate": self.certificate_pem, "t": t, "nonce": nonce,
                "signature": base64.b64encode(signature).decode("ascii")}
        return {**request, "args": args, "auth": auth}


def sign_command(request: dict[str, Any], cell: str, certificate_pem_path: str, key_pem_path: str) -> dict[str, Any]:
    """`request` (`{"command": ..., "args": {...}}`) signed for `cell` with this certificate and key."""
    return Signer.from_files(certificate_pem_path, key_pem_path).sign(request, cell)


def _read(path: str, what: str) -> bytes:
    file = Path(path)
    limit = 64 << 10   # a PEM file of a certificate or key is a few KiB
    try:
        if not file.is_file():
            raise BadInput(f"{what} '{path}': no such file")
        with file.open("rb") as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise BadInput(f"{what} '{path}': cannot read: {exc.strerror}") from None
    if len(data) > limit:
        raise BadInput(f"{what} '{path}': larger than {limit >> 10} KiB, not a PEM file")
    return data


# ---------------------------------------------------------------- checking (the cell)


class CommandVerifier:
    """The cell's check of a command's `auth` against its `[bus.tls] ca` and `[bus] commanders`. Safe
    from any thread (zenoh answers queries on its own); `check` never raises."""

    def __init__(self, cell: str, cas: list[x509.Certificate], commanders: list[str],
                 clock: Callable[[], float] = time.time):
        self.cell = cell
        self.cas = list(cas)
        self.commanders = frozenset(commanders)
        self.clock = clock
        self._nonces: dict[str, int] = {}   # nonce -> its t, while that t is inside the window
        self._lock = threading.Lock()

    @classmethod
    def from_files(cls, cell: str, ca_pem_path: str, commanders: list[str], **kwargs: Any) -> "CommandVerifier":
        try:
            cas = x509.load_pem_x509_certificates(Path(ca_pem_path).read_bytes())
        except (OSError, ValueError) as exc:
            raise ConfigError(f"bus.tls.ca: '{ca_pem_path}' holds no CA certificate the command check can read "
                              f"({str(exc).splitlines()[0][:80]})") from None
        return cls(cell, cas, commanders, **kwargs)

    def check(self, command: str, args: dict[str, Any], auth: Any) -> str | None:
        """None when `auth` is a valid signature of this command for this cell by a listed commander;
        otherwise the reason, one line starting `auth: `."""
        try:
            return self._check(command, args, auth)
        except Exception as exc:  # noqa: BLE001 - no auth may go unanswered or stop the cell
            return f"auth: could not be checked ({type(exc).__name__}); sign again with a certificate from the cell's CA"

    def _check(self, command: str, args: dict[str, Any], auth: Any) -> str | None:
        if auth is None:
            return ("auth: this cell takes signed commands only ([bus] commanders); sign with the certificate "
                    "and key of a listed commander (graspcell send --tls-cert --tls-key)")
        if not isinstance(auth, dict):
            return f"auth: must be a JSON object {{{', '.join(_AUTH_FIELDS)}}}, got {type(auth).__name__}"
        missing = [f for f in _AUTH_FIELDS if f not in auth]
        if missing:
            return f"auth: missing {', '.join(missing)}"
        pem, t, nonce, signature = (auth[f] for f in _AUTH_FIELDS)
        if not isinstance(pem, str) or len(pem) > MAX_CERTIFICATE_CHARS:
            return f"auth: certificate must be one PEM certificate of at most {MAX_CERTIFICATE_CHARS} characters"
        if not isinstance(t, int) or isinstance(t, bool):
            return "auth: t must be the unix time in whole seconds"
        if not isinstance(nonce, str) or not _NONCE.fullmatch(nonce):
            return "auth: nonce must be 16 to 64 hex digits, new for each command"
        if not isinstance(signature, str) or len(signature) > MAX_SIGNATURE_CHARS:
            return f"auth: signature must be base64 of at most {MAX_SIGNATURE_CHARS} characters"
        skew = t - int(self.clock())   # integers: no overflow for a t of any size
        if abs(skew) > MAX_SKEW_S:
            off = f"{abs(skew)} s" if abs(skew) < 10**9 else "decades"
            return (f"auth: t is {off} {'ahead of' if skew > 0 else 'behind'} this cell's clock; at most "
                    f"{MAX_SKEW_S} s (sign each command as it is sent; check both clocks)")
        certificate, why = self._certificate(pem)
        if certificate is None:
            return why
        why = _signature_fault(certificate, signed_bytes(self.cell, command, args, t, nonce), signature)
        return why or self._remember(nonce, t)

    def _certificate(self, pem: str) -> tuple[x509.Certificate | None, str | None]:
        """The certificate of a listed commander issued by the cell's CA and valid now, or the reason."""
        try:
            certificates = x509.load_pem_x509_certificates(pem.encode("utf-8"))
        except (ValueError, UnicodeEncodeError):   # a lone surrogate (JSON "\\ud800") does not encode
            return None, "auth: certificate is not a PEM X.509 certificate"
        if len(certificates) != 1:
            return None, f"auth: certificate must be one certificate, got {len(certificates)} (the cell's CA signs it directly)"
        certificate = certificates[0]
        names = [str(a.value) for a in certificate.subject.get_attributes_for_oid(NameOID.COMMON_NAME)]
        if len(names) != 1:
            shown = ", ".join(f"CN={_shown(n)}" for n in names)
            return None, (f"auth: the certificate's subject has {len(names)} common names"
                          + (f" ({shown})" if names else "") + "; a commander's certificate must have exactly one")
        if names[0] not in self.commanders:
            return None, f"auth: certificate CN '{_shown(names[0])}' is not in this cell's [bus] commanders"
        if not any(_issued_by(certificate, ca) for ca in self.cas):
            return None, "auth: the certificate was not issued by this cell's CA ([bus.tls] ca)"
        now = datetime.fromtimestamp(self.clock(), timezone.utc)
        if now < certificate.not_valid_before_utc:
            return None, f"auth: the certificate is not valid before {certificate.not_valid_before_utc:%Y-%m-%dT%H:%M:%SZ}"
        if now > certificate.not_valid_after_utc:
            return None, f"auth: the certificate expired at {certificate.not_valid_after_utc:%Y-%m-%dT%H:%M:%SZ}"
        return (None, why) if (why := _usage_fault(certificate)) else (certificate, None)

    def _remember(self, nonce: str, t: int) -> str | None:
        """None the first time a nonce is seen inside the window; the reason for a replay."""
        with self._lock:
            if nonce in self._nonces:
                return "auth: nonce already used: a replayed command (sign each command anew)"
            if len(self._nonces) >= MAX_NONCES:
                oldest = self.clock() - MAX_SKEW_S   # a t before this is refused as stale: its nonce may go
                self._nonces = {n: s for n, s in self._nonces.items() if s >= oldest}
            if len(self._nonces) >= MAX_NONCES:
                return f"auth: more than {MAX_NONCES} signed commands within {2 * MAX_SKEW_S} s; try again later"
            self._nonces[nonce] = t
            return None


def _issued_by(certificate: x509.Certificate, ca: x509.Certificate) -> bool:
    try:
        certificate.verify_directly_issued_by(ca)   # the issuer name and the CA key's signature
        return True
    except (ValueError, TypeError, InvalidSignature, UnsupportedAlgorithm):
        return False


def _usage_fault(certificate: x509.Certificate) -> str | None:
    """Why the certificate may not sign commands, as its own extensions say (absent: no limit)."""
    extensions = certificate.extensions
    try:
        purposes = extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        if ExtendedKeyUsageOID.CLIENT_AUTH not in purposes:
            return "auth: the certificate's extendedKeyUsage does not allow clientAuth"
    except x509.ExtensionNotFound:
        pass
    try:
        if not extensions.get_extension_for_class(x509.KeyUsage).value.digital_signature:
            return "auth: the certificate's keyUsage does not allow digitalSignature"
    except x509.ExtensionNotFound:
        pass
    return None


def _signature_fault(certificate: x509.Certificate, data: bytes, signature: str) -> str | None:
    try:
        raw = base64.b64decode(signature, validate=True)
    except (binascii.Error, ValueError):
        return "auth: signature is not base64"
    key = certificate.public_key()
    try:
        if isinstance(key, ec.EllipticCurvePublicKey):
            key.verify(raw, data, ec.ECDSA(hashes.SHA256()))
        elif isinstance(key, rsa.RSAPublicKey):
            key.verify(raw, data, padding.PKCS1v15(), hashes.SHA256())
        elif isinstance(key, ed25519.Ed25519PublicKey):
            key.verify(raw, data)
        else:
            return f"auth: the certificate's key ({type(key).__name__}) is not EC, RSA or Ed25519"
    except InvalidSignature:
        return "auth: the signature does not match this command, its args and this cell for the certificate's key"
    return None


def _shown(text: str, limit: int = 64) -> str:
    """A name from a certificate for a one-line reply: cut, control characters escaped."""
    return repr(text[:limit])[1:-1]
