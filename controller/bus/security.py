"""Who may reach and command the cell: `[bus.tls]` and `[bus] commanders` as zenoh settings, and the
endpoints that expose the cell without TLS. Zenoh-free: the settings are plain JSON values that
`controller/bus/session.py` inserts into the session config (docs/bus.md, Security).

    tls_settings(cfg.bus.tls)              # {"transport/link/tls/root_ca_certificate": ..., ...}
    access_control(["operator"])           # {"access_control": {...}}: only CN=operator may query cmd
    exposed_without_tls(["tcp/0.0.0.0:7447", "tls/0.0.0.0:7448"])   # ["tcp/0.0.0.0:7447"]
"""

from __future__ import annotations

from typing import Any

from adapters.core.errors import BadInput
from controller.bus import endpoints
from controller.bus.config import BusTlsConfig
from controller.bus.pem import check_pem_file

CMD_KEYS = "graspcell/*/cmd"
"""Every cell's command key: the hub forwards commands to the cells behind it, so it guards theirs too."""

_TLS = "transport/link/tls/"


def tls_settings(tls: BusTlsConfig | None) -> dict[str, Any]:
    """Zenoh's `transport/link/tls/*` for these files; {} when none are set."""
    if tls is None or not (tls.ca or tls.certificate):
        return {}
    settings: dict[str, Any] = {_TLS + "verify_name_on_connect": tls.verify_name}
    if tls.ca:
        settings[_TLS + "root_ca_certificate"] = tls.ca
    if tls.certificate:
        settings.update({_TLS + "listen_certificate": tls.certificate, _TLS + "listen_private_key": tls.private_key,
                         _TLS + "connect_certificate": tls.certificate, _TLS + "connect_private_key": tls.private_key})
    # one switch in zenoh for both sides: a listener asks for the peer's certificate, a connector shows
    # its own (without it the connector sends none and a mutual listener drops it: "peer sent no certificates")
    settings[_TLS + "enable_mtls"] = bool(tls.mutual and tls.certificate)
    return settings


def access_control(commanders: list[str]) -> dict[str, Any]:
    """Zenoh ACL: queries on every `cmd` key are dropped at ingress unless the peer's certificate CN
    is listed; everything else (subscribing, info, the status cache, liveliness) stays allowed.

    Zenoh 1.10 decides per transport: a deny rule that matches one of its subjects denies, unless
    another of its subjects allows. Everyone matches the wildcard subject (denied); a listed CN also
    matches `commanders` (allowed). A query on a wider key (`graspcell/**`) is not covered by the deny
    rule: the cell's command desk answers only its exact `cmd` key (controller/listeners/bus.py)."""
    if not commanders:
        return {}
    rule = {"messages": ["query"], "flows": ["ingress"], "key_exprs": [CMD_KEYS]}
    return {"access_control": {
        "enabled": True,
        "default_permission": "allow",
        "rules": [{"id": "cmd_denied", "permission": "deny", **rule},
                  {"id": "cmd_allowed", "permission": "allow", **rule}],
        "subjects": [{"id": "anyone"}, {"id": "commanders", "cert_common_names": list(commanders)}],
        "policies": [{"rules": ["cmd_denied"], "subjects": ["anyone"]},
                     {"rules": ["cmd_allowed"], "subjects": ["commanders"]}],
    }}


def exposed_without_tls(listen: list[str]) -> list[str]:
    """The listen endpoints that other hosts can reach over a link without TLS."""
    return [e for e in listen if not endpoints.uses_tls(e) and not endpoints.is_loopback(e)]


def add_tls_options(parser) -> None:
    """`--tls-ca`, `--tls-cert`, `--tls-key` of a bus client (watch, send)."""
    parser.add_argument("--tls-ca", metavar="FILE",
                        help="for tls/ and quic/ endpoints: the CA certificate (PEM) that signed the cell's")
    parser.add_argument("--tls-cert", metavar="FILE", help="this client's certificate (PEM), for cells with "
                                                           "[bus.tls] mutual; its CN is what [bus] commanders list")
    parser.add_argument("--tls-key", metavar="FILE", help="the private key (PEM) of --tls-cert")


def client_signer(tls: BusTlsConfig | None):
    """The `signing.Signer` of a tool's client certificate (its files read now: a bad one is one
    BadInput line before anything connects); None without one. `cryptography` is loaded only then."""
    if tls is None or not tls.certificate:
        return None
    from controller.bus.signing import Signer

    return Signer.from_files(tls.certificate, tls.private_key)


def client_tls(connect: list[str], ca: str | None, certificate: str | None, key: str | None) -> BusTlsConfig | None:
    """The TLS of a tool (watch, send) from its `--tls-*` options; None when it uses none."""
    if bool(certificate) != bool(key):
        raise BadInput("--tls-cert and --tls-key go together (the client's certificate and its private key)")
    for flag, path in (("--tls-ca", ca), ("--tls-cert", certificate), ("--tls-key", key)):
        if path:
            try:
                check_pem_file(path)
            except ValueError as exc:
                raise BadInput(f"{flag}: {exc}") from None
    tls_endpoint = next((e for e in connect if endpoints.uses_tls(e)), None)
    if tls_endpoint and not ca:
        raise BadInput(f"--connect {tls_endpoint}: needs --tls-ca FILE, the CA certificate that signed the cell's")
    if not (ca or certificate):
        return None
    return BusTlsConfig(ca=ca or "", certificate=certificate or "", private_key=key or "", mutual=bool(certificate))
