"""A running cell steered over the bus: late joiners, hot swap, refused commands, pause, liveliness,
info, frames and two cells side by side. Cells run `forever` on a thread with the scripted world in
real time (short motions) so a test can act mid-attempt; each test stops its cells with `stop`.
"""

from __future__ import annotations

import json

import pytest

from tests.bus_support import CellThread, Collector, endpoint, free_port, plain_session, query, bus_logging  # noqa: F401 (autouse)
from tests.conftest import scripted_config

pytestmark = pytest.mark.zenoh

IN_ATTEMPT = ("approach", "close", "lift", "verify")
SLOW = {"type": "scripted", "script": ["success", "empty", "success"], "real_time": True,
        "approach_s": 0.08, "close_s": 0.03, "lift_s": 0.05, "place_s": 0.03, "home_s": 0.03}


def live_config(cell: str, port: int, *, listen: bool = True, **sections):
    """A slowed scripted cell listening on `port` (or connecting to it)."""
    where = {"listen": [endpoint(port)], "connect": []} if listen else {"listen": [], "connect": [endpoint(port)]}
    bus = {"enabled": True, "hub_fallback": False, "match_wait_s": 0.0, **where, **sections.pop("bus", {})}
    sections.setdefault("world", SLOW)
    sections.setdefault("task", {"num_objects": 50, "attempts": 500})
    return scripted_config(cell={"id": cell}, bus=bus, **sections)


def command(session, cell: str, verb: str, **args) -> dict:
    [reply] = query(session, f"graspcell/{cell}/cmd", json.dumps({"command": verb, "args": args}))
    assert reply["schema"] == "graspcell.reply/1" and reply["cell"] == cell
    return reply


def states(got: Collector, cell: str | None = None) -> list[dict]:
    return got.messages("/status/state", cell)


def stop(session, cell_thread: CellThread, cell: str) -> dict:
    assert command(session, cell, "stop")["ok"]
    return cell_thread.join()


def test_late_joiner_gets_the_last_state_and_summary_from_the_cache():
    port = free_port()
    cell = CellThread(live_config("late", port), forever=True).start(listening_on=port)
    early = Collector()
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        sub = session.declare_subscriber("graspcell/late/status/**", early)
        assert early.wait_for(lambda c: len(c.messages("/status/summary")) >= 2)
        cached = {}
        for reply in session.get("graspcell/*/status/**", timeout=5):
            assert reply.ok is not None
            cached[str(reply.ok.key_expr)] = json.loads(reply.ok.payload.to_string())
        assert set(cached) == {"graspcell/late/status/state", "graspcell/late/status/attempt",
                               "graspcell/late/status/summary"}
        assert cached["graspcell/late/status/state"]["schema"] == "graspcell.state/1"
        assert cached["graspcell/late/status/summary"]["attempts"] >= 2
        # the cached messages are ones that were published (same seq as seen live)
        live_seqs = {m["seq"] for m in early.messages("/status/summary")}
        assert cached["graspcell/late/status/summary"]["seq"] in live_seqs | {max(live_seqs) + 1}
        only_state = [r.ok for r in session.get("graspcell/late/status/state", timeout=5) if r.ok]
        assert [str(s.key_expr) for s in only_state] == ["graspcell/late/status/state"]
        sub.undeclare()
        stop(session, cell, "late")


def test_gripper_hot_swap_applies_at_the_next_observe_never_inside_a_grasp():
    port = free_port()
    cell = CellThread(live_config("swap", port), forever=True).start(listening_on=port)
    got = Collector()
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        sub = session.declare_subscriber("graspcell/swap/status/**", got)
        assert got.wait_for(lambda c: any(m["state"] == "approach" for m in states(c)))
        reply = command(session, "swap", "gripper", name="omni2")
        assert reply["ok"] is True and reply["error"] is None
        assert reply["applies"] == "at the next observe" and reply["gripper"] == "omni2"
        assert got.wait_for(lambda c: sum(m["gripper"] == "omni2" for m in states(c)) >= 8)
        [info] = query(session, "graspcell/swap/info")
        assert info["config"]["gripper"]["type"] == "omni2"
        sub.undeclare()
        stop(session, cell, "swap")

    seen = states(got)
    first_new = next(i for i, m in enumerate(seen) if m["gripper"] == "omni2")
    # the swap happened while in observe: the first message with omni2 leaves observe
    assert seen[first_new]["prev"] == "observe" and seen[first_new - 1]["state"] == "observe"
    assert all(m["gripper"] == "omni2" for m in seen[first_new:])
    by_attempt: dict[int, set[str]] = {}
    for m in seen:
        if m["state"] in IN_ATTEMPT:
            by_attempt.setdefault(m["attempt"], set()).add(m["gripper"])
    assert all(len(g) == 1 for g in by_attempt.values()), by_attempt
    attempts = got.messages("/status/attempt")
    assert {a["gripper"] for a in attempts} == {"omni4", "omni2"}
    for a in attempts:
        assert a["gripper"] == by_attempt[a["attempt"]].copy().pop()


MALFORMED = [
    (None, "empty payload"),
    (b"", "empty payload"),
    (b"not json", "not JSON"),
    (b"\xff\xfe\x00", "not UTF-8"),
    (b"[1, 2]", "JSON object"),
    (b'{"args": {}}', "'command' must be a string"),
    (b'{"command": 5}', "'command' must be a string"),
    (b'{"command": "fly"}', "unknown command 'fly'"),
    (b'{"command": "gripper"}', "missing argument 'name'"),
    (b'{"command": "gripper", "args": "omni2"}', "'args' must be a JSON object"),
    (b'{"command": "gripper", "args": {"name": "rg7"}}', "allowed: rg6, omni2, omni4"),
    (b'{"command": "gripper", "args": {"name": 2}}', "must be a string"),
    (b'{"command": "policy", "args": {"name": "no_such_policy"}}', "unknown 'no_such_policy'"),
    (b'{"command": "pause", "args": {"now": "yes"}}', "unknown argument(s) now"),
    (b'{"command": "resume"}', "not paused"),
    (b'{"command": "policy", "args": {"name": "fcn", "model": "/no/such/model.safetensors"}}', "not found"),
    (b'{"command": "stop", "pad": "' + b"x" * 20000 + b'"}', "payload too large"),
    (b'{"command": "stop", "x": ' + b"[" * 1000 + b"]" * 1000 + b"}", "nested deeper than"),   # was: no reply
    (b'{"command": "status", "command": "stop"}', "duplicate key 'command'"),               # was: a stop
    (b'{"command": "policy", "args": {"name": "fcn", "model": "/etc/passwd"}}', "model directories"),  # was: ok
]


def test_every_malformed_command_is_refused_and_the_cell_keeps_running():
    port = free_port()
    cell = CellThread(live_config("robust", port), forever=True).start(listening_on=port)
    got = Collector()
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        sub = session.declare_subscriber("graspcell/robust/status/state", got)
        assert got.wait_for(lambda c: len(states(c)) >= 3)
        for payload, reason in MALFORMED:
            [reply] = query(session, "graspcell/robust/cmd", payload)
            assert reply["ok"] is False, payload
            assert isinstance(reply["error"], str) and reason in reply["error"], (payload, reply["error"])
        seen = len(states(got))
        assert got.wait_for(lambda c: len(states(c)) >= seen + 10), "the cell stopped publishing"
        assert cell.thread.is_alive()
        status = command(session, "robust", "status")
        assert status["ok"] and status["state"] in ("idle", "observe", "plan", *IN_ATTEMPT, "place", "reset")
        assert status["gripper"] == "omni4" and status["summary"]["schema"] == "graspcell.summary/1"
        seqs = [m["seq"] for m in states(got)]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
        sub.undeclare()
        stop(session, cell, "robust")


def test_pause_mid_attempt_waits_for_the_attempt_then_resume_continues():
    port = free_port()
    cell = CellThread(live_config("pausy", port), forever=True).start(listening_on=port)
    got = Collector()
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        sub = session.declare_subscriber("graspcell/pausy/status/state", got)
        assert got.wait_for(lambda c: any(m["state"] == "approach" for m in states(c)))
        reply = command(session, "pausy", "pause")
        assert reply["ok"] and reply["applies"] in ("after the attempt in flight", "now")
        assert got.wait_for(lambda c: any(m["state"] == "paused" for m in states(c)))
        paused_at = next(i for i, m in enumerate(states(got)) if m["state"] == "paused")
        assert states(got)[paused_at]["prev"] in ("place", "reset", "observe", "plan")
        assert command(session, "pausy", "status")["state"] == "paused"
        assert command(session, "pausy", "pause")["applies"] == "already requested"
        reply = command(session, "pausy", "resume")
        assert reply["ok"] and reply["applies"] == "now"
        assert got.wait_for(lambda c: any(m["state"] == "approach" for m in states(c)[paused_at:]))
        sub.undeclare()
        stop(session, cell, "pausy")


def test_liveliness_token_appears_while_the_cell_runs_and_goes_when_it_stops():
    port = free_port()
    tokens = Collector()
    with plain_session(listen=[endpoint(port)]) as session:
        watch = session.liveliness().declare_subscriber("graspcell/*/alive", tokens, history=True)
        cell = CellThread(live_config("lively", port, listen=False), forever=True).start()
        assert tokens.wait_for(lambda c: ("graspcell/lively/alive", "PUT") in c.raw)
        totals = stop(session, cell, "lively")
        assert tokens.wait_for(lambda c: ("graspcell/lively/alive", "DELETE") in c.raw)
        assert totals["trials"] >= 1
        watch.undeclare()


def test_info_answers_with_the_resolved_config_versions_and_schemas():
    port = free_port()
    cell = CellThread(live_config("informed", port), forever=True).start(listening_on=port)
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        [info] = query(session, "graspcell/informed/info")
        command(session, "informed", "status")
        stop(session, cell, "informed")
    assert info["schema"] == "graspcell.info/1" and info["cell"] == "informed"
    assert info["config"]["cell"]["id"] == "informed" and info["config"]["world"]["real_time"] is True
    assert {"graspcell.state/1", "graspcell.attempt/1", "graspcell.summary/1", "graspcell.reply/1"} <= set(info["schemas"])
    assert info["versions"]["eclipse-zenoh"] == "1.10.2" and info["versions"]["graspcell"]
    assert info["keys"]["cmd"] == "graspcell/informed/cmd"


def test_frames_are_published_as_jpeg_when_asked():
    port = free_port()
    frames = []
    import threading

    first = threading.Event()

    def on_frame(sample):
        frames.append((sample.payload.to_bytes(), str(sample.encoding)))
        first.set()

    cfg = live_config("camera", port, bus={"publish_frames": True})
    cell = CellThread(cfg, forever=True).start(listening_on=port)
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        sub = session.declare_subscriber("graspcell/camera/camera/rgb", on_frame)
        assert first.wait(10)
        sub.undeclare()
        stop(session, cell, "camera")
    data, encoding = frames[0]
    assert data[:2] == b"\xff\xd8" and "image/jpeg" in encoding


def test_two_cells_share_one_bus_without_crosstalk():
    port = free_port()
    # cell "left" listens on the port; "right" connects to it, as the hub fallback would do; the
    # watcher is a client of "left" only and still sees both (the hub forwards)
    left = CellThread(live_config("left", port), forever=True).start(listening_on=port)
    got = Collector()
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        sub = session.declare_subscriber("graspcell/*/status/**", got)
        assert got.wait_for(lambda c: len(states(c, "left")) >= 2)
        right = CellThread(live_config("right", port, listen=False), forever=True).start()
        assert got.wait_for(lambda c: len(states(c, "right")) >= 2)
        assert command(session, "left", "gripper", name="rg6")["ok"]
        assert got.wait_for(lambda c: sum(m["gripper"] == "rg6" for m in states(c, "left")) >= 3)
        assert got.wait_for(lambda c: len(states(c, "right")) >= 20)
        sub.undeclare()
        stop(session, right, "right")
        stop(session, left, "left")
    for key, message, _ in got.items:
        assert key.split("/")[1] == message["cell"]
    assert all(m["gripper"] == "omni4" for m in states(got, "right"))
    for name in ("left", "right"):
        for suffix in ("/status/state", "/status/summary"):
            seqs = [m["seq"] for m in got.messages(suffix, name)]
            assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), (name, suffix)


@pytest.fixture(autouse=True)
def _no_cell_outlives_its_test():
    yield
    while CellThread.started:
        CellThread.started.pop().abandon()


def test_policy_swap_shows_in_later_state_messages():
    port = free_port()
    cell = CellThread(live_config("policy", port), forever=True).start(listening_on=port)
    got = Collector()
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        sub = session.declare_subscriber("graspcell/policy/status/state", got)
        assert got.wait_for(lambda c: len(states(c)) >= 2)
        reply = command(session, "policy", "policy", name="random")
        assert reply["ok"] and reply["applies"] == "at the next observe" and reply["policy"] == "random"
        assert got.wait_for(lambda c: sum(m["policy"] == "random" for m in states(c)) >= 5)
        sub.undeclare()
        stop(session, cell, "policy")
    seen = states(got)
    first = next(i for i, m in enumerate(seen) if m["policy"] == "random")
    assert seen[first]["prev"] == "observe" and all(m["policy"] == "random" for m in seen[first:])


def test_a_second_cell_on_a_taken_port_falls_back_to_the_first_as_its_hub():
    port = free_port()
    first = CellThread(live_config("hub", port, bus={"hub_fallback": True}), forever=True).start(listening_on=port)
    got = Collector()
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        sub = session.declare_subscriber("graspcell/*/status/state", got)
        assert got.wait_for(lambda c: len(states(c, "hub")) >= 2)
        # the same listen endpoint: without the fallback this cell could not open its session
        second = CellThread(live_config("spoke", port, bus={"hub_fallback": True}), forever=True).start()
        assert got.wait_for(lambda c: len(states(c, "spoke")) >= 5), "the hub did not forward the second cell"
        assert command(session, "spoke", "status")["ok"]
        sub.undeclare()
        stop(session, second, "spoke")
        stop(session, first, "hub")


def test_a_second_cell_with_the_same_id_is_warned_about():
    from structlog.testing import capture_logs

    port = free_port()
    first = CellThread(live_config("twin", port), forever=True).start(listening_on=port)
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        query(session, "graspcell/twin/info")  # the first is up and declared
        with capture_logs() as logs:
            second = CellThread(live_config("twin", port, listen=False, task={"num_objects": 1, "attempts": 1}))
            second.start().join()
        assert any("already on the bus" in e["event"] for e in logs), logs
        stop(session, first, "twin")


def test_state_messages_show_a_swap_pending_until_it_applies():
    port = free_port()
    world = {**SLOW, "approach_s": 0.3}   # a long approach: the request lands inside the attempt
    cell = CellThread(live_config("pending", port, world=world), forever=True).start(listening_on=port)
    got = Collector()
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        sub = session.declare_subscriber("graspcell/pending/status/state", got)
        assert got.wait_for(lambda c: any(m["state"] == "approach" for m in states(c)))
        assert command(session, "pending", "gripper", name="rg6")["ok"]
        assert got.wait_for(lambda c: any(m["gripper"] == "rg6" for m in states(c)))
        sub.undeclare()
        stop(session, cell, "pending")
    seen = states(got)
    first_new = next(i for i, m in enumerate(seen) if m["gripper"] == "rg6")
    waiting = [m for m in seen[:first_new] if m["pending"].get("gripper") == "rg6"]
    assert waiting and all(m["gripper"] == "omni4" for m in waiting)
    assert "gripper" not in seen[first_new]["pending"]
