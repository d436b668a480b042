"""What the cell publishes for people to look at (controller/listeners/frames.py, controller/listeners/images.py):
the frame with the chosen grasp in its description, the quality-map overlay, the verify views; rate
limited, latest wins, never in the cycle's way."""

from __future__ import annotations

import json
import threading
import time

import cv2
import numpy as np
import pytest

from controller.listeners import images
from controller.listeners.frames import LatestSlot
from policies.base import QualityMap
from policies.scripted import bumps
from tests.bus_support import CellThread, Collector, endpoint, free_port, plain_session, bus_logging  # noqa: F401 (autouse)
from tests.test_bus_live import live_config, stop


def test_the_overlay_colours_the_map_cells_and_leaves_the_rest_clear():
    scores = np.zeros((18, 3, 4), np.float32)
    scores[9, 1, 2] = 0.9    # the best cell, closing at bin 9 (95 degrees)
    scores[0, 0, 0] = 0.1
    qmap = QualityMap(scores, np.array([20.0, 40, 60, 80]), np.array([20.0, 40, 60]))
    overlay = images.quality_overlay(qmap, 200, 160, scale=2.0)
    assert overlay.shape == (160, 200, 4)
    alpha = overlay[..., 3]
    assert alpha[2 * 40, 2 * 60 + 15] > alpha[2 * 20 + 15, 2 * 20 + 15] > 0   # best more opaque than the weak
    assert alpha[2 * 70, 2 * 95] == 0 and alpha[0:15, :].max() == 0             # beyond the map: clear
    # the best cell carries a white mark along its angle (near-vertical at 95 degrees)
    tile = overlay[2 * 40 - 15: 2 * 40 + 15, 2 * 60 - 3: 2 * 60 + 4]
    assert (tile[..., :3].min(axis=2) > 200).sum() >= 10
    back = cv2.imdecode(np.frombuffer(images.png(overlay), np.uint8), cv2.IMREAD_UNCHANGED)
    assert back.shape == (160, 200, 4) and np.array_equal(back[..., 3], alpha)


def test_frames_are_scaled_down_never_up_and_verify_views_sit_side_by_side():
    rgb = np.zeros((720, 1280, 3), np.uint8)
    small, scale = images.scaled(rgb, 640)
    assert small.shape == (360, 640, 3) and scale == 0.5
    same, one = images.scaled(rgb[:100, :200], 640)
    assert same.shape == (100, 200, 3) and one == 1.0
    both = images.side_by_side(np.zeros((30, 40), np.uint8), np.full((20, 40), 9, np.uint8), gap_px=4)
    assert both.shape == (30, 84) and both[0, 41] == 255 and both[0, 50] == 9 and both[25, 50] == 255
    assert images.jpeg(small, 80)[:2] == b"\xff\xd8"


def test_the_mailbox_keeps_only_the_newest_job_and_counts_what_it_dropped():
    slot = LatestSlot()
    slot.offer(lambda: "first")
    slot.offer(lambda: "second")
    assert slot.take()() == "second" and slot.dropped == 1
    got = []
    taker = threading.Thread(target=lambda: got.append(slot.take()))
    taker.start()
    slot.close()
    taker.join(5)
    assert got == [None]


def test_the_mailbox_hands_on_the_job_still_waiting_when_it_closes():
    """A short run on a busy machine ends before the encoder took a frame: its last picture still goes."""
    slot = LatestSlot()
    slot.offer(lambda: "last")
    slot.close()
    assert slot.take()() == "last"
    assert slot.take() is None


def test_the_mailbox_replaces_a_job_only_with_one_of_its_kind():
    slot = LatestSlot()
    slot.offer(lambda: "frame 1", "frame")
    slot.offer(lambda: "verify", "verify")
    slot.offer(lambda: "frame 2", "frame")
    assert slot.dropped == 1
    assert [slot.take()(), slot.take()()] == ["verify", "frame 2"]   # in the order offered


def test_scripted_quality_map_peaks_at_each_candidate_in_its_angle_bin():
    from policies.angles import angle_to_bin
    from policies.base import Grasp

    q = bumps([Grasp(50.0, 30.0, 1.0, 0.8)], (0, 0, 128, 64), 16)
    i, j = np.unravel_index(q.scores.max(axis=0).argmax(), q.scores.shape[1:])
    assert abs(q.us[j] - 50) <= 8 and abs(q.vs[i] - 30) <= 8
    assert q.scores.max(axis=(1, 2)).argmax() == angle_to_bin(1.0) and np.isclose(q.scores.max(), 0.8, atol=0.05)


class Pictures:
    """Image samples by key suffix: (payload bytes, encoding, decoded attachment)."""

    def __init__(self) -> None:
        self.by_kind: dict[str, list[tuple[bytes, str, dict]]] = {"rgb": [], "quality": [], "verify": []}
        self._cond = threading.Condition()

    def __call__(self, sample) -> None:
        described = json.loads(sample.attachment.to_bytes()) if sample.attachment is not None else {}
        with self._cond:
            self.by_kind[str(sample.key_expr).rsplit("/", 1)[-1]].append(
                (sample.payload.to_bytes(), str(sample.encoding), described))
            self._cond.notify_all()

    def wait_for(self, predicate, timeout_s: float = 15.0) -> bool:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not predicate(self.by_kind):
                if not self._cond.wait(max(0.0, deadline - time.monotonic())) and time.monotonic() > deadline:
                    return False
            return True


@pytest.mark.zenoh
def test_frame_map_and_verify_views_are_published_with_their_descriptions():
    port = free_port()
    cfg = live_config("pics", port, bus={"publish_frames": True, "publish_maps": True, "frame_rate_hz": 50,
                                         "frame_width": 48},
                      policy={"type": "scripted", "quality_map": True, "fixed": False},
                      world={"type": "scripted", "frame_px": 96, "script": ["success", "empty"], "real_time": True,
                             "approach_s": 0.02, "close_s": 0.01, "lift_s": 0.02, "place_s": 0.01, "home_s": 0.01})
    pics = Pictures()
    cell = CellThread(cfg, forever=True).start(listening_on=port)
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        sub = session.declare_subscriber("graspcell/pics/camera/**", pics)
        assert pics.wait_for(lambda k: len(k["rgb"]) >= 3 and len(k["quality"]) >= 3 and len(k["verify"]) >= 2)
        sub.undeclare()
        stop(session, cell, "pics")
    frames = pics.by_kind["rgb"]
    for data, encoding, d in frames:
        assert data[:2] == b"\xff\xd8" and "image/jpeg" in encoding
        assert d["schema"] == "graspcell.frame/1" and d["cell"] == "pics"
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        assert img.shape[:2] == (d["height"], d["width"]) == (48, 48) and d["scale"] == 0.5
        assert d["source_width"] == 96 and d["event"] == "planned" and d["attempt"] >= 1
        g = d["grasp"]
        assert 0 <= g["u_px"] < 96 and 0 <= g["v_px"] < 96 and 0 <= g["angle_rad"] < np.pi
    seqs = [d["seq"] for _, _, d in frames]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    frame_seqs = set(seqs)
    for data, encoding, d in pics.by_kind["quality"]:
        assert data[:4] == b"\x89PNG" and d["schema"] == "graspcell.quality/1"
        assert cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED).shape == (48, 48, 4)
        assert d["rows"] == d["cols"] == 6 and 0 < d["best"] <= 1
    assert frame_seqs & {d["frame_seq"] for _, _, d in pics.by_kind["quality"]}
    verdicts = set()
    for data, encoding, d in pics.by_kind["verify"]:
        assert data[:4] == b"\x89PNG" and d["schema"] == "graspcell.verify/1"
        views = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        assert views.shape == (d["height"], d["width"]) and d["width"] > d["height"]
        verdicts.add(d["success"])
    assert verdicts == {True, False}   # the script alternates a success and an empty grasp


@pytest.mark.zenoh
def test_frames_are_rate_limited_while_the_cycle_runs_at_full_speed():
    port = free_port()
    cfg = live_config("fast", port, bus={"publish_frames": True, "publish_maps": True, "frame_rate_hz": 4},
                      policy={"type": "scripted", "quality_map": True},
                      world={"type": "scripted", "script": ["success", "empty"]},
                      task={"num_objects": 50, "attempts": 100_000})
    pics = Pictures()
    got = Collector()
    cell = CellThread(cfg, forever=True).start(listening_on=port)
    with plain_session(connect=[endpoint(port)], mode="client") as session:
        session.declare_subscriber("graspcell/fast/camera/**", pics)
        session.declare_subscriber("graspcell/fast/status/attempt", got)
        assert pics.wait_for(lambda k: len(k["rgb"]) >= 1)
        start, first = time.monotonic(), len(pics.by_kind["rgb"])
        time.sleep(1.5)
        frames, window = len(pics.by_kind["rgb"]) - first, time.monotonic() - start
        stop(session, cell, "fast")
    assert 1 <= frames <= 4 * window + 2
    assert len(got.items) > 10 * frames   # the cycle went on at its own pace meanwhile
