"""Part 10 of benchmarks/hostile.py (issue 26 item 19): commanders that are not, against a live scripted
cell on tls/127.0.0.1 with `[bus] commanders = ["operator"]`. Zenoh's ACL names a peer by the first CN
of its certificate, so `CN=operator, CN=visitor` passes it; the cell's signature check must refuse it,
and every other forged, replayed or unsigned command, while it keeps cycling. Certificates by
benchmarks/tls_pki.py (openssl, one throwaway CA); the clients are plain bus sessions.

    probe_commanders(work)   # {"cases": [...], "refused": 12, "accepted": 0, ..., "ok": True}
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path
from typing import Any, Callable

from hostile_procs import CELL, daemon_args, query_replies, spawn, stop, wait_listening
from support import free_port
from tls_pki import make_expired, make_identity, make_pki

STATUS = {"command": "status", "args": {}}


def _identities(work: Path) -> tuple[str, dict[str, Any]]:
    pki = work / "commanders-pki"
    pki.mkdir(parents=True, exist_ok=True)
    ca, ids = make_pki(pki, [CELL, "operator", "visitor"])
    ids["operator+visitor"] = make_identity(pki, "operator+visitor", subject="/CN=operator/CN=visitor")
    ids["visitor+operator"] = make_identity(pki, "visitor+operator", subject="/CN=visitor/CN=operator")
    # one multi-valued RDN is a DER SET, sorted by encoding, the shorter value first: a CN longer than
    # "operator" keeps operator first, which is what Zenoh's ACL reads
    ids["operator+visitor (one RDN)"] = make_identity(pki, "operator-plus-visitor",
                                                      subject="/CN=operator+CN=visitor-rdn")
    ids["expired operator"] = make_expired(pki, "expired-operator")
    other = work / "commanders-other-ca"
    other.mkdir(exist_ok=True)
    ids["operator of another CA"] = make_pki(other, ["operator"])[1]["operator"]
    return ca, ids


def _cases(ids: dict[str, Any]) -> list[tuple[str, str, Callable[[Callable], dict | None], str | None]]:
    """(case, the TLS identity on the link, the request made with `sign(identity, request, **kw)`, what the
    refusal must say; None: the ACL drops it)."""
    def tampered(sign):
        request = sign("operator", {"command": "gripper", "args": {"name": "omni2"}})
        return {**request, "args": {"name": "rg6"}}

    def garbage(sign):
        request = sign("operator", STATUS)
        request["auth"] = {**request["auth"], "certificate": request["auth"]["certificate"][:200]}
        return request

    replayed = {}

    def replay(sign):
        return copy.deepcopy(replayed.setdefault("status", sign("operator", STATUS)))

    return [
        ("two CNs, operator first, signed by itself", "operator+visitor", lambda s: s("operator+visitor", STATUS),
         "2 common names"),
        ("two CNs in one RDN, signed by itself", "operator+visitor (one RDN)",
         lambda s: s("operator+visitor (one RDN)", STATUS), "2 common names"),
        ("two CNs, visitor first", "visitor+operator", lambda s: s("visitor+operator", STATUS), None),
        ("two-CN link, unsigned", "operator+visitor", lambda s: dict(STATUS), "signed commands only"),
        ("two-CN link, signed by visitor", "operator+visitor", lambda s: s("visitor", STATUS), "not in this cell's"),
        ("operator link, signed by the two-CN certificate", "operator", lambda s: s("operator+visitor", STATUS),
         "2 common names"),
        ("operator link, unsigned", "operator", lambda s: dict(STATUS), "signed commands only"),
        ("tampered args", "operator", tampered, "does not match"),
        ("signed for another cell", "operator", lambda s: s("operator", STATUS, cell="othercell"), "does not match"),
        ("stale t", "operator", lambda s: s("operator", STATUS, t=int(time.time()) - 3600), "behind this cell's clock"),
        ("expired certificate", "operator", lambda s: s("expired operator", STATUS), "expired at"),
        ("certificate of another CA", "operator", lambda s: s("operator of another CA", STATUS), "not issued by"),
        ("cut certificate", "operator", garbage, "not a PEM X.509"),
        ("valid, first time (control)", "operator", replay, ""),
        ("valid, replayed", "operator", replay, "nonce already used"),
    ]


def probe_commanders(work: Path) -> dict[str, Any]:
    from controller.bus.config import BusTlsConfig
    from controller.bus.session import BusSession, client_plan, keys
    from controller.bus.signing import Signer

    ca, ids = _identities(work)
    port = free_port()
    endpoint = f"tls/127.0.0.1:{port}"
    tls = ["--set", f'bus.listen=["{endpoint}"]', "--set", f"bus.tls.ca={ca}",
           "--set", f"bus.tls.certificate={ids[CELL].certificate}", "--set", f"bus.tls.private_key={ids[CELL].private_key}",
           "--set", 'bus.commanders=["operator"]']
    proc = spawn(daemon_args(port) + tls, work / "commanders.log")   # the later --set of bus.listen wins
    signers = {name: Signer.from_files(i.certificate, i.private_key) for name, i in ids.items() if name != CELL}

    def sign(who: str, request: dict, cell: str = CELL, **kw) -> dict:
        return signers[who].sign(request, cell, **kw)

    def ask(who: str, request: dict | None) -> tuple[list[dict], list[str]]:
        link = BusTlsConfig(ca=ca, certificate=ids[who].certificate, private_key=ids[who].private_key)
        with BusSession.open(client_plan([endpoint], timeout_s=10, tls=link), name="hostile-commander") as bus:
            querier = bus.session.declare_querier(keys.cmd(CELL), timeout=5.0)
            deadline = time.monotonic() + 10
            while not querier.matching_status.matching and time.monotonic() < deadline:
                time.sleep(0.005)
            return query_replies(querier, None if request is None else json.dumps(request).encode())

    def attempt_after(last: int, timeout_s: float) -> int | None:
        """The cell's attempt number once it is past `last` (signed status queries); None if not in time."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ok, _ = ask("operator", sign("operator", STATUS))
            if ok and ok[0].get("ok") and (ok[0].get("attempt") or 0) > last:
                return ok[0]["attempt"]
            time.sleep(0.2)
        return None

    rows = []
    try:
        if not wait_listening(port, proc):
            raise RuntimeError(f"commanders: the cell did not listen on {port} (rc {proc.poll()}; {work / 'commanders.log'})")
        before = attempt_after(0, 60)   # the cell under way before the first case
        for case, link, make, says in _cases(ids):
            ok, err = ask(link, make(sign))
            reply = ok[0] if ok else None
            if says is None:
                passed = not ok and not err   # dropped by Zenoh's ACL: no reply at all
            elif says == "":
                passed = bool(reply and reply["ok"])
            else:
                passed = bool(reply and not reply["ok"] and says in str(reply["error"]) and "\n" not in reply["error"])
            rows.append({"case": case, "link": link, "reply": ("no reply" if not ok else
                                                               ("ok" if reply["ok"] else reply["error"])), "ok": passed})
        after = attempt_after(before, 20)   # the cycle goes on: later attempts
        stopped, _ = ask("operator", sign("operator", {"command": "stop", "args": {}}))
        rc = proc.wait(30)
    finally:
        if proc.poll() is None:
            stop(proc)
    attempts = [before, after]
    cycling = None not in attempts
    accepted = [r["case"] for r in rows if r["reply"] == "ok" and "control" not in r["case"]]
    return {
        "cases": rows, "refused_with_reason": sum(r["ok"] for r in rows if r["reply"] not in ("ok", "no reply")),
        "dropped_by_acl": sum(r["reply"] == "no reply" for r in rows), "accepted": accepted,
        "attempt_before_after": attempts, "operator_stop_ok": bool(stopped and stopped[0]["ok"]), "cell_rc": rc,
        "ok": all(r["ok"] for r in rows) and not accepted and cycling and bool(stopped and stopped[0]["ok"]) and rc == 0,
    }
