"""`graspcell run --record FILE` and `graspcell replay FILE`: a real scripted cell on loopback records
its bus streams as MCAP; the file opens with the `mcap` reader; the replay puts the same messages back
on a real Zenoh bus for a plain subscriber. (Into the dashboard, in a browser: test_dashboard_browser.py.)"""

from __future__ import annotations

import json
import threading

import pytest
from mcap.reader import make_reader

from controller.cli.main import main
from controller.config.compose import load_config
from controller.jobs.replay import replay
from tests.bus_support import Collector, endpoint, free_port, plain_session, query, wait_listening, bus_logging  # noqa: F401 (autouse)

pytestmark = pytest.mark.zenoh

SCRIPTED_ON_THE_BUS = ["--config", "config/scripted.toml", "--set", "bus.enabled=true", "--set", "bus.hub_fallback=false",
                       "--set", "bus.publish_frames=true", "--set", "bus.publish_maps=true",
                       "--set", "bus.frame_rate_hz=100", "--set", "policy.quality_map=true"]


def record(tmp_path, port: int) -> tuple:
    path = tmp_path / "run.mcap"
    # pictures go best effort (DROP congestion): on a busy machine a few are lost by design, so the
    # run is long enough that every kind of picture still reaches the file
    rc = main(["run", *SCRIPTED_ON_THE_BUS, "--set", f'bus.listen=["{endpoint(port)}"]', "--trials", "3",
               "--out", str(tmp_path / "out"), "--record", str(path), "--log-level", "warning"])
    assert rc == 0
    return path, [json.loads(line) for line in (tmp_path / "out" / "attempts.jsonl").read_text().splitlines()]


def test_a_recorded_run_opens_with_the_mcap_reader_one_channel_per_bus_key(tmp_path, request):
    path, attempts = record(tmp_path, free_port())
    stream = path.open("rb")
    request.addfinalizer(stream.close)
    reader = make_reader(stream)
    summary = reader.get_summary()
    assert reader.get_header().profile == "graspcell"
    topics = {c.topic: c for c in summary.channels.values()}
    counts = {c.topic: summary.statistics.channel_message_counts[c.id] for c in summary.channels.values()}
    for key in ("status/state", "status/attempt", "status/summary", "camera/rgb", "camera/quality", "camera/verify"):
        assert f"graspcell/cell0/{key}" in topics, sorted(topics)
    assert topics["graspcell/cell0/status/state"].message_encoding == "json"
    assert topics["graspcell/cell0/camera/rgb"].message_encoding == "image/jpeg"
    # every attempt the journal kept is on its channel, the JSON payload as published
    assert counts["graspcell/cell0/status/attempt"] == len(attempts) > 0
    recorded = [json.loads(m.data) for _, c, m in reader.iter_messages(topics=["graspcell/cell0/status/attempt"])]
    assert [(m["schema"], m["attempt"], m["outcome"]) for m in recorded] == \
        [("graspcell.attempt/1", a["attempt"], a["outcome"]) for a in attempts]
    assert [m["seq"] for m in recorded] == list(range(1, len(recorded) + 1))
    # the pictures as bytes, their descriptions beside them
    _, _, frame = next(reader.iter_messages(topics=["graspcell/cell0/camera/rgb"]))
    assert frame.data[:3] == b"\xff\xd8\xff"
    _, _, described = next(reader.iter_messages(topics=["attachment:graspcell/cell0/camera/rgb"]))
    assert json.loads(described.data)["schema"] == "graspcell.frame/1" and described.sequence == frame.sequence


def test_replay_puts_the_recorded_messages_back_on_the_bus(tmp_path):
    path, attempts = record(tmp_path, free_port())
    port = free_port()
    cfg = load_config("config/scripted.toml", ["bus.enabled=true", "bus.hub_fallback=false",
                                               f'bus.listen=["{endpoint(port)}"]'])
    got, pictures = Collector(), []
    played: dict = {}
    player = threading.Thread(target=lambda: played.update(replay(path, cfg, speed=50.0, wait_s=10.0)))
    player.start()
    wait_listening(port)
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        session.declare_subscriber("graspcell/cell0/status/**", got)
        session.declare_subscriber("graspcell/cell0/camera/rgb", lambda s: pictures.append(s))
        player.join(30)
    assert not player.is_alive()
    assert played["cells"] == ["cell0"]
    # the player has put everything; the last samples may still be on their way to this client
    got.wait_for(lambda c: len(c.messages("/status/attempt")) >= len(attempts)
                 and any(m["done"] for m in c.messages("/status/summary")[-1:]), timeout_s=10)
    replayed = got.messages("/status/attempt")
    assert [(m["attempt"], m["outcome"]) for m in replayed] == [(a["attempt"], a["outcome"]) for a in attempts]
    assert got.messages("/status/summary")[-1]["done"] is True
    assert pictures and pictures[0].payload.to_bytes()[:3] == b"\xff\xd8\xff"
    assert json.loads(pictures[0].attachment.to_bytes())["schema"] == "graspcell.frame/1"
    assert str(pictures[0].encoding).startswith("image/jpeg")


def test_a_replay_refuses_commands(tmp_path):
    path, _ = record(tmp_path, free_port())
    port = free_port()
    cfg = load_config("config/scripted.toml", ["bus.enabled=true", "bus.hub_fallback=false",
                                               f'bus.listen=["{endpoint(port)}"]'])
    closing = threading.Event()
    player = threading.Thread(target=replay, args=(path, cfg), kwargs={"speed": 0.01, "wait_s": 10.0, "closing": closing})
    player.start()
    try:
        wait_listening(port)
        with plain_session(connect=[endpoint(port)], mode="client") as session:
            [reply] = query(session, "graspcell/cell0/cmd", json.dumps({"command": "pause"}), timeout_s=10)
            assert reply["ok"] is False and "replay" in reply["error"]
    finally:
        closing.set()
        player.join(10)


@pytest.mark.parametrize("argv, words", [
    (["run", "--config", "config/scripted.toml", "--record", "{tmp}/nowhere/run.mcap"], "does not exist"),
    (["run", "--config", "config/scripted.toml", "--record", "{tmp}/run.txt"], ".mcap"),
    (["run", "--config", "config/scripted.toml", "--record", "{tmp}/run.mcap"], "bus.enabled=true"),
    (["replay", "{tmp}/none.mcap"], "no such recording"),
    (["replay", "{tmp}/not.mcap"], "not an MCAP file"),
    (["replay", "{tmp}/not.mcap", "--speed", "0"], "--speed 0.0: must be positive"),
])
def test_bad_recording_arguments_exit_2_in_one_line(tmp_path, capsys, argv, words):
    (tmp_path / "not.mcap").write_text("hello")
    rc = main([a.replace("{tmp}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2 and words in err and len(err.strip().splitlines()) == 1, err


def test_watch_shows_the_replayed_run(tmp_path):
    import io

    from controller.jobs.watch import watch

    path, attempts = record(tmp_path, free_port())
    port = free_port()
    cfg = load_config("config/scripted.toml", ["bus.enabled=true", "bus.hub_fallback=false",
                                               f'bus.listen=["{endpoint(port)}"]'])
    with path.open("rb") as f:
        status = sum(n for c, n in _counts(make_reader(f)).items() if "/status/" in c)
    player = threading.Thread(target=replay, args=(path, cfg), kwargs={"speed": 20.0, "wait_s": 10.0})
    player.start()
    out = io.StringIO()
    try:
        wait_listening(port)
        watch(connect=[endpoint(port)], fmt="json", duration_s=20, out=out, count=status + 1)   # + its presence
    finally:
        player.join(30)
    lines = [json.loads(line) for line in out.getvalue().splitlines()]
    seen = [(m["attempt"], m["outcome"]) for m in lines if m["schema"] == "graspcell.attempt/1"]
    assert seen == [(a["attempt"], a["outcome"]) for a in attempts]
    assert {"cell": "cell0", "alive": True}.items() <= next(m for m in lines if m["schema"] == "graspcell.presence/1").items()


def _counts(reader) -> dict[str, int]:
    summary = reader.get_summary()
    return {c.topic: summary.statistics.channel_message_counts[c.id] for c in summary.channels.values()}
