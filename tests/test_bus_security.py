"""Who may command the cell (docs/bus.md, Security): TLS with certificates this test makes, Zenoh's
access control from `[bus] commanders`, the signed commands that such a cell takes only, and the warning
for a cell exposed without TLS.

A real cell (`run_job` on a thread) listens on tls/127.0.0.1 and tcp/127.0.0.1; the clients are the
real `graspcell send` / `watch` (through `cli.main` and `watch()`) and a plain zenoh query."""

from __future__ import annotations

import io
import json

import pytest
import structlog

from adapters.core.errors import BusError
from controller.bus.session import BusSession, SessionPlan, client_plan, peer_plan
from controller.bus.config import BusTlsConfig
from controller.bus.security import exposed_without_tls
from controller.cli.main import main
from controller.jobs.send import ask
from controller.jobs.watch import watch
from tests.bus_support import CellThread, endpoint, free_port, bus_logging  # noqa: F401 (autouse)
from tests.test_bus_live import live_config
from benchmarks.tls_pki import make_identity, make_pki

CELL = "tlscell"


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    directory = tmp_path_factory.mktemp("pki")
    ca, ids = make_pki(directory, [CELL, "operator", "visitor"])
    for first, second in (("operator", "visitor"), ("visitor", "operator")):   # issue 26 item 19
        ids[f"{first}+{second}"] = make_identity(directory, f"{first}+{second}", subject=f"/CN={first}/CN={second}")
    return ca, ids


@pytest.fixture
def tls_cell(pki):
    """The cell on tls/ (certificates, mutual TLS, commanders = ["operator"]) and on plain tcp/ loopback."""
    ca, ids = pki
    tls_port, tcp_port = free_port(), free_port()
    cfg = live_config(CELL, tls_port, bus={
        "listen": [f"tls/127.0.0.1:{tls_port}", endpoint(tcp_port)],
        "tls": {"ca": ca, "certificate": ids[CELL].certificate, "private_key": ids[CELL].private_key},
        "commanders": ["operator"]})
    cell = CellThread(cfg, forever=True).start(listening_on=tls_port)
    try:
        yield cell, f"tls/127.0.0.1:{tls_port}", endpoint(tcp_port)
    finally:
        cell.abandon()


def as_client(pki, who: str | None) -> list[str]:
    ca, ids = pki
    return ["--tls-ca", ca] + (["--tls-cert", ids[who].certificate, "--tls-key", ids[who].private_key] if who else [])


def send(capsys, connect: str, *words: str, timeout: str = "5", cell: str = CELL):
    rc = main(["send", cell, *words, "--connect", connect, "--timeout", timeout])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def client_tls(pki, who: str) -> BusTlsConfig:
    ca, ids = pki
    return BusTlsConfig(ca=ca, certificate=ids[who].certificate, private_key=ids[who].private_key)


@pytest.mark.zenoh
def test_only_a_listed_certificate_commands_and_an_unlisted_peer_still_watches(tls_cell, pki, capsys):
    cell, tls, tcp = tls_cell
    # an unlisted certificate: zenoh's access control drops the query; the cell never sees it
    rc, out, err = send(capsys, tls, "stop", *as_client(pki, "visitor"))
    assert rc == 1 and out == "" and err.count("\n") == 1 and "gave no reply" in err, err
    # a plain tcp peer has no certificate at all: refused the same way
    rc, _, err = send(capsys, tcp, "stop")
    assert rc == 1 and "gave no reply" in err, err
    # a wildcard query reaches the cmd queryable past the ACL's exact keys: the cell refuses to act on it
    with BusSession.open(client_plan([tls], tls=client_tls(pki, "visitor")), name="probe") as bus:
        replies = [json.loads(r.ok.payload.to_string()) for r in
                   bus.session.get("graspcell/**", payload=json.dumps({"command": "stop"}), timeout=5.0)
                   if r.ok is not None]
    cmd = [m for m in replies if m.get("schema") == "graspcell.reply/1"]
    assert cmd and all(not m["ok"] and "exact key" in m["error"] for m in cmd), replies
    # ...and the unlisted peer still subscribes: the cell keeps cycling after every refused stop
    out = io.StringIO()
    watch(connect=[tls], cell=CELL, fmt="json", count=40, duration_s=20, out=out, tls=client_tls(pki, "visitor"))
    seen = [json.loads(line) for line in out.getvalue().splitlines()]
    attempts = [m["attempt"] for m in seen if m["schema"] == "graspcell.attempt/1"]
    assert len(set(attempts)) >= 2 and all(m.get("state") != "done" for m in seen), seen
    # the listed certificate commands
    rc, out, _ = send(capsys, tls, "status", *as_client(pki, "operator"))
    assert rc == 0 and json.loads(out)["ok"] is True
    rc, out, _ = send(capsys, tls, "stop", *as_client(pki, "operator"))
    assert rc == 0 and json.loads(out)["ok"] is True
    cell.join()


@pytest.mark.zenoh
def test_a_certificate_with_two_common_names_passes_the_acl_but_the_cell_refuses_its_commands(tls_cell, pki, capsys):
    """Zenoh names a peer by the first CN of its certificate: `CN=operator, CN=visitor` passes the ACL as
    `operator`. The cell's own check of the command's signature refuses a subject with two CNs."""
    cell, tls, _ = tls_cell
    rc, out, err = send(capsys, tls, "stop", *as_client(pki, "operator+visitor"))
    reply = json.loads(out)
    assert rc == 2 and not reply["ok"] and "2 common names (CN=operator, CN=visitor)" in reply["error"], reply
    # the cell (on a thread here, logging to the same stderr) logs its refusal; send says it in one line
    assert "command refused" in err and err.splitlines()[-1].startswith("graspcell send: tlscell refused stop: auth: "), err
    rc, _, err = send(capsys, tls, "stop", *as_client(pki, "visitor+operator"))   # the ACL reads visitor: dropped
    assert rc == 1 and "gave no reply" in err, err
    # a tool that shows the operator's certificate on the link but does not sign: refused by the cell
    with BusSession.open(client_plan([tls], tls=client_tls(pki, "operator")), name="unsigned") as bus:
        reply = ask(bus.session, CELL, "stop", {})
    assert not reply["ok"] and "takes signed commands only" in reply["error"], reply
    out = io.StringIO()   # the cell keeps cycling after the refused stops
    watch(connect=[tls], cell=CELL, fmt="json", count=20, duration_s=20, out=out, tls=client_tls(pki, "visitor"))
    seen = [json.loads(line) for line in out.getvalue().splitlines()]
    attempts = [m["attempt"] for m in seen if m["schema"] == "graspcell.attempt/1"]
    assert len(set(attempts)) >= 2 and all(m.get("state") != "done" for m in seen), seen
    rc, out, _ = send(capsys, tls, "stop", *as_client(pki, "operator"))   # send signs with --tls-cert/--tls-key
    assert rc == 0 and json.loads(out)["ok"] is True
    cell.join()


@pytest.mark.zenoh
def test_a_client_that_cannot_check_the_cell_or_show_a_certificate_is_refused(tls_cell, pki, tmp_path, capsys):
    cell, tls, _ = tls_cell
    other_ca, _ = make_pki(tmp_path, [])
    # trusts another CA: the client rejects the cell's certificate during the handshake
    rc, _, err = send(capsys, tls, "status", "--tls-ca", other_ca, timeout="1")
    assert rc == 1 and err.count("\n") == 1 and "nothing answers" in err and "handshake" in err, err
    # no CA at all (past the CLI's own check): zenoh's default roots do not know the test CA either
    no_ca = BusTlsConfig(certificate=client_tls(pki, "operator").certificate,
                         private_key=client_tls(pki, "operator").private_key)
    with pytest.raises(BusError, match="nothing answers"):
        BusSession.open(client_plan([tls], timeout_s=1.0, tls=no_ca), name="no-ca").close()
    # the right CA but no certificate of its own: the mutual-TLS cell refuses it
    rc, _, err = send(capsys, tls, "status", *as_client(pki, None), timeout="1")
    assert rc == 1 and "nothing answers" in err, err
    assert cell.thread.is_alive()


def test_tls_options_of_the_clients_are_checked_before_connecting(pki, tmp_path, capsys):
    ca, ids = pki
    cases = [
        (["--connect", "tls/127.0.0.1:9"], "needs --tls-ca FILE"),
        (["--connect", "tls/127.0.0.1:9", "--tls-ca", ca, "--tls-cert", ids["visitor"].certificate], "go together"),
        (["--connect", "tls/127.0.0.1:9", "--tls-ca", str(tmp_path / "nope.pem")], "--tls-ca: no such file"),
        (["--connect", "tls/127.0.0.1:9", "--tls-ca", __file__], "not a PEM file"),
    ]
    for args, says in cases:
        rc = main(["send", CELL, "status", *args])
        err = capsys.readouterr().err
        assert rc == 2 and says in err and err.count("\n") == 1, (args, err)


def test_bus_tls_settings_are_checked_when_the_config_loads(pki, tmp_path, capsys):
    ca, ids = pki
    cell = ids[CELL]
    cases = [
        ([f"bus.tls.ca={tmp_path / 'gone.pem'}"], "bus.tls.ca", "no such file"),
        ([f"bus.tls.certificate={__file__}", f"bus.tls.private_key={cell.private_key}"], "bus.tls.certificate",
         "not a PEM file"),
        (['bus.listen=["tls/0.0.0.0:7447"]'], "bus", "needs bus.tls.ca, bus.tls.certificate, bus.tls.private_key"),
        (['bus.listen=["tls/0.0.0.0:7447"]', f"bus.tls.ca={ca}"], "bus", "needs bus.tls.certificate"),
        (['bus.listen=["quic/0.0.0.0:7447"]'], "bus", "needs bus.tls.ca, bus.tls.certificate"),
        (['bus.connect=["tls/10.0.0.5:7447"]', f"bus.tls.ca={ca}"], "bus", "needs bus.tls.certificate"),
        ([f"bus.tls.certificate={cell.certificate}"], "bus", "certificate and private_key go together"),
        (['bus.commanders=["operator"]'], "bus", "need a tls/ (or quic/) endpoint"),
        (['bus.commanders=[""]'], "bus.commanders", "certificate common name"),
    ]
    for overrides, key, says in cases:
        rc = main(["config", "validate", *[w for o in overrides for w in ("--set", o)]])
        err = capsys.readouterr().err
        assert rc == 2 and f"{key}:" in err and says in err and err.count("\n") == 1, (overrides, err)
    ok = ['bus.listen=["tls/0.0.0.0:7447"]', f"bus.tls.ca={ca}", f"bus.tls.certificate={cell.certificate}",
          f"bus.tls.private_key={cell.private_key}", 'bus.commanders=["operator"]']
    assert main(["config", "validate", *[w for o in ok for w in ("--set", o)]]) == 0
    # connecting to a router over TLS without showing a certificate needs only the CA
    assert main(["config", "validate", "--set", 'bus.connect=["tls/10.0.0.5:7447"]', "--set", f"bus.tls.ca={ca}",
                 "--set", "bus.tls.mutual=false"]) == 0


def test_which_endpoints_expose_the_cell_without_tls():
    assert exposed_without_tls(["tcp/0.0.0.0:7447", "tcp/[::]:7447", "tcp/10.0.0.5:7447", "udp/0.0.0.0:7447",
                                "tcp/127.0.0.1:7447", "tcp/localhost:7447", "tcp/[::1]:7447", "tls/0.0.0.0:7448",
                                "quic/0.0.0.0:7448"]) \
        == ["tcp/0.0.0.0:7447", "tcp/[::]:7447", "tcp/10.0.0.5:7447", "udp/0.0.0.0:7447"]


@pytest.mark.zenoh
def test_listening_beyond_loopback_without_tls_warns_in_one_line_at_start(pki):
    tls = client_tls(pki, CELL)
    # 192.0.2.1 (TEST-NET-1) is on no interface here: the warning comes first, then zenoh cannot bind,
    # so nothing is ever exposed by this test
    with structlog.testing.capture_logs() as logs:
        with pytest.raises(BusError, match="192.0.2.1"):
            BusSession.open(peer_plan(["tcp/192.0.2.1:0"], [], section="bus"), name="exposed")
        with pytest.raises(BusError, match="192.0.2.1"):
            BusSession.open(SessionPlan("peer", ["tls/192.0.2.1:0"], [], False, False, 3.0, tls=tls), name="exposed-tls")
        BusSession.open(peer_plan([endpoint(0)], [], section="bus"), name="loopback").close()
    warnings = [e for e in logs if e["log_level"] == "warning"]
    assert len(warnings) == 1, logs
    assert warnings[0]["event"] == "bus listens beyond loopback without TLS"
    assert warnings[0]["endpoints"] == ["tcp/192.0.2.1:0"] and "commanders" in warnings[0]["fix"]


def one_tls_port(tmp_path, names: list[str]):
    """Cells sharing one tls/ port (the first to start is the hub, the others fall back to it): the port,
    its endpoint, `cell(name, commanders)` (a config) and `who(name)` (send's --tls-* for that name)."""
    ca, ids = make_pki(tmp_path, names)
    port = free_port()
    hub_ep = f"tls/127.0.0.1:{port}"

    def cell(name: str, commanders: list[str]):
        return live_config(name, port, bus={
            "listen": [hub_ep], "hub_fallback": True, "commanders": commanders,
            "tls": {"ca": ca, "certificate": ids[name].certificate, "private_key": ids[name].private_key}})

    def who(name: str) -> list[str]:
        return ["--tls-ca", ca, "--tls-cert", ids[name].certificate, "--tls-key", ids[name].private_key]

    return port, hub_ep, cell, who


@pytest.mark.zenoh
def test_a_cell_behind_a_tls_hub_judges_commands_by_the_hub_that_forwards_them(tmp_path, capsys):
    """Two cells on one tls/ port: the second falls back to the first (the hub) over TLS. Zenoh's ACL sees
    the neighbour link, so the second cell must list the hub's CN to take commands the hub forwards."""
    port, hub_ep, cell, who = one_tls_port(tmp_path, ["hub", "second", "operator"])
    operator = who("operator")
    hub = CellThread(cell("hub", ["operator"]), forever=True).start(listening_on=port)
    try:
        strict = CellThread(cell("second", ["operator"]), forever=True).start()
        rc, out, _ = send(capsys, hub_ep, "status", *operator, cell="hub")
        assert rc == 0 and json.loads(out)["ok"]
        rc, _, err = send(capsys, hub_ep, "status", *operator, cell="second")
        assert rc == 1 and "gave no reply" in err, err   # forwarded by CN=hub, which "second" does not list
        strict.commands.put("stop")
        strict.join()
        trusting = CellThread(cell("second", ["operator", "hub"]), forever=True).start()
        rc, out, _ = send(capsys, hub_ep, "stop", *operator, cell="second")
        assert rc == 0 and json.loads(out)["ok"]
        trusting.join()
    finally:
        hub.abandon()


@pytest.mark.zenoh
def test_behind_a_hub_that_checks_nothing_the_cell_judges_who_signed_not_the_hub(tmp_path, capsys):
    """The hub lists no commanders, so its ACL lets any of its TLS clients' commands through, and the second
    cell's ACL sees only the hub's link (CN=hub, listed). The signature still names who sent the command."""
    port, hub_ep, cell, who = one_tls_port(tmp_path, ["hub", "second", "operator", "visitor"])
    hub = CellThread(cell("hub", []), forever=True).start(listening_on=port)
    try:
        second = CellThread(cell("second", ["operator", "hub"]), forever=True).start()
        rc, out, _ = send(capsys, hub_ep, "stop", *who("visitor"), cell="second")
        reply = json.loads(out)
        assert rc == 2 and "CN 'visitor' is not in this cell's [bus] commanders" in reply["error"], reply
        rc, out, _ = send(capsys, hub_ep, "stop", *who("operator"), cell="second")
        assert rc == 0 and json.loads(out)["ok"]
        second.join()
    finally:
        hub.abandon()


@pytest.mark.zenoh
def test_the_dashboard_reaches_a_tls_cell_and_its_buttons_sign_with_its_certificate(tls_cell, pki):
    """`graspcell dashboard --tls-*`: the feed's session is on TLS and its commands are signed (before, it
    took the options and ignored them: no session reached the cell, and an unsigned stop is refused)."""
    from controller.dashboard.board import Board
    from controller.dashboard.feed import Feed

    cell, tls, _ = tls_cell
    feed = Feed(Board(), [tls], tls=client_tls(pki, "operator"))
    feed.start()
    try:
        assert feed.wait_open(10.0)
        assert feed.command(CELL, "status", {})["ok"] is True
        stopped = feed.command(CELL, "stop", {})
        assert stopped["ok"] is True, stopped
    finally:
        feed.close()
    cell.join()
