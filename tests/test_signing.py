"""Signed commands (controller/bus/signing.py; docs/bus.md, Security): what the cell takes and what it
refuses, each refusal one line naming its reason. Certificates by benchmarks/tls_pki.py (openssl)."""

from __future__ import annotations

import base64
import json
import subprocess
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adapters.core.errors import BadInput
from benchmarks.tls_pki import make_expired, make_identity, make_pki
from controller.bus.signing import MAX_SKEW_S, CommandVerifier, Signer, sign_command, signed_bytes
from controller.cycle.commands import CommandDesk, CommandQueue

CELL = "cell0"
STOP = {"command": "stop", "args": {}}


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    """The CA, `operator` (listed), `visitor` (not), both two-CN orders, an expired `operator`, and an
    `operator` of another CA."""
    d = tmp_path_factory.mktemp("pki")
    ca, ids = make_pki(d, ["operator", "visitor"])
    ids["operator+visitor"] = make_identity(d, "operator+visitor", subject="/CN=operator/CN=visitor")
    ids["visitor+operator"] = make_identity(d, "visitor+operator", subject="/CN=visitor/CN=operator")
    ids["one-rdn"] = make_identity(d, "one-rdn", subject="/CN=operator+CN=visitor")   # one multi-valued RDN
    ids["expired"] = make_expired(d, "expired")
    other = tmp_path_factory.mktemp("other-ca")
    _, others = make_pki(other, ["operator"])
    ids["other-ca"] = others["operator"]
    return ca, ids


def verifier(pki, **kwargs) -> CommandVerifier:
    return CommandVerifier.from_files(CELL, pki[0], ["operator"], **kwargs)


def signed(pki, who: str = "operator", request=STOP, cell: str = CELL, **kwargs) -> dict:
    ids = pki[1]
    return Signer.from_files(ids[who].certificate, ids[who].private_key).sign(request, cell, **kwargs)


def check(v: CommandVerifier, request: dict) -> str | None:
    return v.check(request["command"], request.get("args") or {}, request.get("auth"))


def refused(v: CommandVerifier, request: dict, says: str) -> str:
    why = check(v, request)
    assert why is not None and says in why and "\n" not in why and why.startswith("auth: "), why
    return why


def test_a_listed_commanders_signature_is_taken_once(pki):
    v = verifier(pki)
    op = pki[1]["operator"]
    request = sign_command({"command": "gripper", "args": {"name": "omni2"}}, CELL, op.certificate, op.private_key)
    assert check(v, request) is None
    assert set(request["auth"]) == {"certificate", "t", "nonce", "signature"}
    assert abs(request["auth"]["t"] - time.time()) < 5 and len(request["auth"]["nonce"]) == 32
    refused(v, request, "nonce already used")   # the same bytes again: a replay
    assert check(v, signed(pki)) is None        # a new signature of the same command is a new command


@pytest.mark.parametrize("who", ["operator+visitor", "visitor+operator", "one-rdn"])
def test_a_certificate_with_two_common_names_is_refused_whichever_comes_first(pki, who):
    why = refused(verifier(pki), signed(pki, who), "has 2 common names")
    assert "CN=operator" in why and "CN=visitor" in why and "exactly one" in why


def test_the_certificate_must_be_a_listed_one_from_the_cells_ca_and_valid_now(pki):
    v = verifier(pki)
    refused(v, signed(pki, "visitor"), "CN 'visitor' is not in this cell's [bus] commanders")
    refused(v, signed(pki, "other-ca"), "not issued by this cell's CA")
    refused(v, signed(pki, "expired"), "the certificate expired at")
    early = verifier(pki, clock=lambda: time.time() - 86400)
    refused(early, signed(pki, t=int(time.time()) - 86400), "not valid before")


def test_a_certificate_for_servers_only_or_not_for_signatures_is_refused(pki):
    directory = Path(pki[0]).parent   # the CA's: make_identity signs with it
    for name, extensions, says in [("server-only", "extendedKeyUsage=serverAuth\n", "does not allow clientAuth"),
                                   ("no-signing", "keyUsage=keyEncipherment\n", "does not allow digitalSignature")]:
        ident = make_identity(directory, name, subject="/CN=operator", extensions=extensions)
        refused(verifier(pki), Signer.from_files(ident.certificate, ident.private_key).sign(STOP, CELL), says)


def test_the_signature_covers_the_command_its_args_the_cell_t_and_nonce(pki):
    v = verifier(pki)
    good = signed(pki, request={"command": "gripper", "args": {"name": "omni2"}})
    bad = "does not match"
    refused(v, {**good, "args": {"name": "rg6"}}, bad)                               # tampered args
    refused(v, {**good, "command": "stop", "args": {}}, bad)                          # another command
    refused(v, signed(pki, cell="cell1"), bad)                                         # signed for another cell
    refused(v, {**good, "auth": {**good["auth"], "t": good["auth"]["t"] + 1}}, bad)
    refused(v, {**good, "auth": {**good["auth"], "nonce": "ab" * 16}}, bad)
    other = signed(pki, "operator", request={"command": "gripper", "args": {"name": "omni2"}})
    refused(v, {**good, "auth": {**good["auth"], "signature": other["auth"]["signature"]}}, bad)
    flipped = bytearray(base64.b64decode(good["auth"]["signature"]))
    flipped[-1] ^= 1
    refused(v, {**good, "auth": {**good["auth"], "signature": base64.b64encode(flipped).decode()}}, bad)
    assert check(v, good) is None   # none of the above spent its nonce


def test_a_stale_or_future_t_is_refused(pki):
    v = verifier(pki)
    now = int(time.time())
    refused(v, signed(pki, t=now - MAX_SKEW_S - 5), "behind this cell's clock")
    refused(v, signed(pki, t=now + MAX_SKEW_S + 5), "ahead of this cell's clock")
    refused(v, signed(pki, t=10**400), "decades ahead")
    assert check(v, signed(pki, t=now - MAX_SKEW_S + 5)) is None


@pytest.mark.parametrize("auth, says", [
    (None, "takes signed commands only"),
    ("signed", "must be a JSON object"),
    ([], "must be a JSON object"),
    ({}, "missing certificate, t, nonce, signature"),
    ({"certificate": "x", "t": 1, "nonce": "00" * 16}, "missing signature"),
    ({"certificate": "x" * 7000, "t": 1, "nonce": "00" * 16, "signature": ""}, "at most 6144 characters"),
    ({"certificate": 5, "t": 1, "nonce": "00" * 16, "signature": ""}, "one PEM certificate"),
    ({"certificate": "x", "t": True, "nonce": "00" * 16, "signature": ""}, "whole seconds"),
    ({"certificate": "x", "t": 1.5, "nonce": "00" * 16, "signature": ""}, "whole seconds"),
    ({"certificate": "x", "t": 1, "nonce": "not hex!", "signature": ""}, "16 to 64 hex digits"),
    ({"certificate": "x", "t": 1, "nonce": "00" * 33, "signature": ""}, "16 to 64 hex digits"),
    ({"certificate": "x", "t": 1, "nonce": "00" * 16, "signature": "A" * 2000}, "at most 1400"),
])
def test_a_missing_or_malformed_auth_is_refused(pki, auth, says):
    refused(verifier(pki), {**STOP, "auth": auth}, says)


def test_garbage_in_a_well_formed_auth_is_refused(pki):
    v = verifier(pki)
    good = signed(pki)["auth"]
    pem = good["certificate"]
    cases = [
        ({"certificate": "-----BEGIN CERTIFICATE-----\nAAAA\n-----END CERTIFICATE-----\n"}, "not a PEM X.509"),
        ({"certificate": "\ud800"}, "not a PEM X.509"),
        ({"certificate": pem + pem}, "one certificate, got 2"),
        ({"signature": "%%%"}, "not base64"),
    ]
    for change, says in cases:
        refused(v, {**STOP, "auth": {**good, **change}}, says)


auth_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(), st.text(max_size=40)),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=10), inner, max_size=5), max_leaves=10)
fields = st.fixed_dictionaries({}, optional={"certificate": auth_values | st.text(), "t": auth_values,
                                             "nonce": auth_values | st.from_regex(r"[0-9a-f]{32}", fullmatch=True),
                                             "signature": auth_values | st.binary(max_size=80).map(
                                                 lambda b: base64.b64encode(b).decode())})


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(auth_values, fields, fields.map(lambda f: {**f, "t": int(time.time())})))
def test_any_garbage_auth_gets_a_one_line_refusal(pki, auth):
    refused(verifier(pki), {**STOP, "auth": auth}, "")


def test_the_desk_refuses_an_unsigned_command_and_takes_a_signed_one(pki):
    from controller.cycle.listener import CycleView

    commands = CommandQueue()
    commands.publish(CycleView(cell_id=CELL, trial=1, scene_seed=0, state="observe", attempt=1, gripper="omni4",
                               policy="scripted", objects_left=5, pause_requested=False, end_requested=None,
                               stopping=False, pending_gripper=None, pending_policy=None, cfg=None))
    desk = CommandDesk(commands, status=lambda: {}, verify=verifier(pki).check)
    reply = desk.handle(json.dumps(STOP))
    assert not reply["ok"] and reply["command"] == "stop" and reply["error"].startswith("auth: "), reply
    assert commands.drain() == []
    reply = desk.handle(json.dumps(signed(pki, "operator+visitor")))
    assert not reply["ok"] and "2 common names" in reply["error"], reply
    reply = desk.handle(json.dumps(signed(pki)))
    assert reply["ok"] and [r.kind for r in commands.drain()] == ["stop"], reply
    # a cell without commanders reads no auth at all
    assert CommandDesk(commands, status=lambda: {}).handle(json.dumps({**STOP, "auth": "junk"}))["ok"]


def test_the_signed_bytes_are_what_openssl_verifies(pki, tmp_path):
    """A tool in another language signs the same bytes: openssl checks graspcell's signature."""
    ids = pki[1]
    request = signed(pki, request={"command": "policy", "args": {"name": "h\u00e9uristic", "model": None}})
    auth = request["auth"]
    data = signed_bytes(CELL, "policy", request["args"], auth["t"], auth["nonce"])
    assert data.startswith(b'{"args":{"model":null,"name":"h\\u00e9uristic"},"cell":"cell0","command":"policy"')
    (tmp_path / "data.bin").write_bytes(data)
    (tmp_path / "sig.der").write_bytes(base64.b64decode(auth["signature"]))
    subprocess.run(["openssl", "x509", "-in", ids["operator"].certificate, "-pubkey", "-noout", "-out",
                    "operator.pub"], cwd=tmp_path, check=True, capture_output=True)
    out = subprocess.run(["openssl", "dgst", "-sha256", "-verify", "operator.pub", "-signature", "sig.der", "data.bin"],
                         cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0 and "Verified OK" in out.stdout, out


@pytest.mark.parametrize("kind", ["rsa", "ed25519"])
def test_rsa_and_ed25519_keys_sign_too(pki, tmp_path, kind):
    directory = Path(pki[0]).parent
    key = ["-newkey", "rsa:2048"] if kind == "rsa" else ["-newkey", "ed25519"]
    run = lambda *a: subprocess.run(["openssl", *a], cwd=tmp_path, check=True, capture_output=True)  # noqa: E731
    run("req", *key, "-nodes", "-keyout", "k.key", "-out", "k.csr", "-subj", "/CN=operator")
    run("x509", "-req", "-in", "k.csr", "-CA", f"{directory}/ca.pem", "-CAkey", f"{directory}/ca.key",
        "-CAcreateserial", "-out", "k.pem", "-days", "1")
    request = Signer.from_files(str(tmp_path / "k.pem"), str(tmp_path / "k.key")).sign(STOP, CELL)
    assert check(verifier(pki), request) is None


def test_a_bad_certificate_or_key_file_is_one_line(pki, tmp_path):
    ids = pki[1]
    op, other = ids["operator"], ids["visitor"]
    (tmp_path / "junk.pem").write_text("-----BEGIN CERTIFICATE-----\nnot base64\n-----END CERTIFICATE-----\n")
    (tmp_path / "big.pem").write_bytes(b"x" * (70 << 10))
    cases = [
        ((str(tmp_path / "gone.pem"), op.private_key), "certificate '", "no such file"),
        ((str(tmp_path / "junk.pem"), op.private_key), "certificate '", "not a PEM X.509 certificate"),
        ((str(tmp_path / "big.pem"), op.private_key), "certificate '", "larger than 64 KiB"),
        ((op.private_key, op.private_key), "certificate '", "not a PEM X.509 certificate"),
        ((op.certificate, op.certificate), "private key '", "not an unencrypted PEM private key"),
        ((op.certificate, other.private_key), "private key '", "is not the key of the certificate"),
        ((str(tmp_path), op.private_key), "certificate '", "no such file"),
    ]
    for (certificate, key), what, says in cases:
        with pytest.raises(BadInput) as caught:
            Signer.from_files(certificate, key)
        message = str(caught.value)
        assert message.startswith(what) and says in message and "\n" not in message, message
    with pytest.raises(BadInput, match="args cannot be signed"):
        signed(pki, request={"command": "gripper", "args": {"name": float("nan")}})
