"""Publishes what the camera saw, for people to look at: the frame with the chosen grasp, the policy's
grasp-quality map as an overlay, the depth image (colour-mapped), the verify views. Opt-in (`[bus] publish_frames`, `publish_maps`).

    frames = FramePublisher(bus, cfg)          # beside BusPublisher; declares its keys at run start
    runner = Runner(cell, listeners=[..., frames])

It must never slow the cycle, so the runner thread does almost nothing here: at most `frame_rate_hz`
times a second it hands the frame (a reference, no copy) to one encoder thread through a mailbox of
one place per kind of picture; an offer that finds the encoder still busy with an older one of its
kind replaces it (the older is dropped, and counted). Encoding (scaling, JPEG, the overlay PNG)
and the puts happen on the encoder thread, where OpenCV releases the GIL. Publishers use DROP congestion: a slow subscriber loses pictures, never
blocks the cell. Each picture's description (the `graspcell.frame/1`, `quality/1`, `verify/1` objects
of docs/bus.md#frames-and-maps) rides in the same sample as its zenoh attachment.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable

import numpy as np
import structlog
import zenoh

from controller.listeners import images
from controller.bus import messages as msgs
from controller.bus.session import BusSession, Publisher, keys
from controller.cycle.listener import CycleListener, CycleView
from controller.cycle.records import Attempt, ChosenGrasp, ChosenPush, Plan

log = structlog.get_logger("graspcell.frames")

Job = Callable[[], None]


class LatestSlot:
    """A mailbox of one job per kind of picture: `offer` never waits and replaces the job of its kind
    that was not taken yet (so a busy encoder loses older pictures, never a whole kind: a run's frames
    cannot all be replaced by its verify views); `take` waits, and hands the kinds on in the order
    they were offered."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._jobs: dict[str, Job] = {}
        self._closed = False
        self.dropped = 0

    def offer(self, job: Job, kind: str = "picture") -> None:
        with self._cond:
            if self._jobs.pop(kind, None) is not None:
                self.dropped += 1
            self._jobs[kind] = job
            self._cond.notify()

    def take(self) -> Job | None:
        """The next job; once closed, those still waiting (the run's last pictures: its end, the
        empty bin), then None."""
        with self._cond:
            while not self._jobs and not self._closed:
                self._cond.wait()
            if not self._jobs:
                return None
            kind = next(iter(self._jobs))
            return self._jobs.pop(kind)

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()


class FramePublisher(CycleListener):
    def __init__(self, bus: BusSession, cfg):
        self.bus = bus
        self.cfg = cfg.bus
        self.cell = cfg.cell.id
        self.seq = msgs.Sequencer()
        self._pubs: dict[str, Publisher] = {}
        self._slot = LatestSlot()
        self._thread: threading.Thread | None = None
        self._observation = None
        self._min_gap_s = 1.0 / self.cfg.frame_rate_hz
        self._next_t = {"frame": 0.0, "verify": 0.0}
        self.offered = 0      # handed to the encoder
        self.skipped = 0      # not offered: within the rate limit
        self.published = 0
        self.errors = 0

    @property
    def dropped(self) -> int:
        """Offered, then replaced by a newer one before the encoder got to it."""
        return self._slot.dropped

    # ------------------------------------------------------------ lifecycle
    def on_run_start(self, view: CycleView) -> None:
        c = self.cell
        wanted = []
        if self.cfg.publish_frames:
            wanted += [keys.frames(c), keys.verify_views(c), keys.depth(c)]
        if self.cfg.publish_maps:
            wanted.append(keys.quality(c))
        for key in wanted:
            self._pubs[key] = self.bus.publisher(key, reliable=False)
        self._thread = threading.Thread(target=self._encode_loop, name=f"frames-{c}", daemon=True)
        self._thread.start()

    def on_run_end(self, view: CycleView, totals: dict[str, Any]) -> None:
        self.close()
        log.debug("frame publisher done", offered=self.offered, dropped=self.dropped, skipped=self.skipped,
                  published=self.published, errors=self.errors)

    def close(self, timeout_s: float = 2.0) -> None:
        self._slot.close()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)

    # ------------------------------------------------------------ the runner thread: cheap
    def on_observe(self, view: CycleView, observation) -> None:
        self._observation = observation

    def on_transition(self, view: CycleView, event: str, source: str, target: str) -> None:
        if event == "observed" and target == "done":   # the bin is clear: show the empty bin, no plan follows
            self._offer_frame(view, event, None, None)

    def on_plan(self, view: CycleView, plan: Plan) -> None:
        self._observation = plan.observation
        event = "planned" if plan.chosen is not None else "push_planned" if plan.push is not None else "no_grasp"
        self._offer_frame(view, event, plan.chosen, plan.quality, plan.push)

    def on_attempt(self, view: CycleView, attempt: Attempt) -> None:
        if attempt.views is None or keys.verify_views(self.cell) not in self._pubs or not self._due("verify"):
            return
        before, after = attempt.views
        meta = {"trial": view.trial, "attempt": attempt.number,
                "event": "verified_ok" if attempt.success else "verified_empty", "success": attempt.success}
        self._offer(lambda: self._put_verify(before, after, meta), "verify")

    def _offer_frame(self, view: CycleView, event: str, chosen: ChosenGrasp | None, quality,
                     push: ChosenPush | None = None) -> None:
        obs = self._observation
        if obs is None or not self._pubs or not self._due("frame"):
            return
        # no copy here: an Observation's arrays are not written after capture (the dataset recorder,
        # too, reads them after the transition); the encoder takes what it needs
        rgb, depth = obs.rgb, obs.depth
        meta = {"trial": view.trial, "attempt": view.attempt if chosen is not None else None, "event": event,
                "frame_id": obs.frame_id, "gripper": view.gripper, "policy": view.policy,
                "source_width": obs.width, "source_height": obs.height,
                "bin_region": list(obs.bin_region) if obs.bin_region else None,
                "grasp": _grasp(chosen, obs.open_span_px), "push": _push(push, obs),
                "push_number": view.push if push is not None else None}
        self._offer(lambda: self._put_frame(rgb, meta, quality, depth), "frame")

    def _due(self, kind: str) -> bool:
        now = time.monotonic()
        if now < self._next_t[kind]:
            self.skipped += 1
            return False
        self._next_t[kind] = now + self._min_gap_s
        return True

    def _offer(self, job: Job, kind: str) -> None:
        self.offered += 1
        self._slot.offer(job, kind)

    # ------------------------------------------------------------ the encoder thread
    def _encode_loop(self) -> None:
        while (job := self._slot.take()) is not None:
            try:
                job()
            except Exception as exc:  # noqa: BLE001 - pictures are a courtesy: never take the cell down
                self.errors += 1
                if self.errors == 1:
                    log.error("frame publishing failed", cell=self.cell, error=f"{type(exc).__name__}: {exc}")

    def _put_frame(self, rgb: np.ndarray, meta: dict[str, Any], quality, depth: np.ndarray | None = None) -> None:
        small, scale = images.scaled(np.ascontiguousarray(rgb[..., :3]), self.cfg.frame_width)
        h, w = small.shape[:2]
        frame_key, map_key = keys.frames(self.cell), keys.quality(self.cell)
        frame_seq = None
        if frame_key in self._pubs:
            frame_seq = self.seq.next(frame_key)
            described = {**msgs.envelope(msgs.FRAME, self.cell, frame_seq), **meta, "width": w, "height": h,
                         "scale": round(scale, 6)}
            self._put(frame_key, images.jpeg(small, self.cfg.frame_quality), "image/jpeg", described)
        if map_key in self._pubs and quality is not None:
            overlay = images.quality_overlay(quality, w, h, scale)
            described = {**msgs.envelope(msgs.QUALITY, self.cell, self.seq.next(map_key)),
                         "trial": meta["trial"], "attempt": meta["attempt"], "frame_id": meta["frame_id"],
                         "frame_seq": frame_seq, "width": w, "height": h, "scale": round(scale, 6),
                         "rows": int(len(quality.vs)), "cols": int(len(quality.us)),
                         "best": round(float(np.nanmax(quality.scores)), 5) if quality.scores.size else None}
            self._put(map_key, images.png(overlay), "image/png", described)
        depth_key = keys.depth(self.cell)
        if depth_key in self._pubs and depth is not None:
            view, near, far = images.depth_view(depth, w, meta["bin_region"])
            described = {**msgs.envelope(msgs.DEPTH, self.cell, self.seq.next(depth_key)),
                         "trial": meta["trial"], "attempt": meta["attempt"], "frame_id": meta["frame_id"],
                         "frame_seq": frame_seq, "width": int(view.shape[1]), "height": int(view.shape[0]),
                         "near_m": round(near, 4), "far_m": round(far, 4)}
            self._put(depth_key, images.jpeg(view, self.cfg.frame_quality), "image/jpeg", described)

    def _put_verify(self, before: np.ndarray, after: np.ndarray, meta: dict[str, Any]) -> None:
        key = keys.verify_views(self.cell)
        both = images.side_by_side(before, after)
        described = {**msgs.envelope(msgs.VERIFY, self.cell, self.seq.next(key)), **meta,
                     "width": int(both.shape[1]), "height": int(both.shape[0])}
        self._put(key, images.png(both), "image/png", described)

    def _put(self, key: str, data: bytes, encoding: str, described: dict[str, Any]) -> None:
        try:
            self._pubs[key].put_bytes(data, encoding, attachment=msgs.encode(described))
            self.published += 1
        except zenoh.ZError:   # the session is closing
            self.errors += 1


def _push(chosen: ChosenPush | None, obs) -> dict[str, Any] | None:
    """The planned push in the captured frame's pixels: its start, direction and length (to draw an arrow)."""
    if chosen is None:
        return None
    p, cam = chosen.push, obs.camera
    length_px = cam.metres_to_pixels(p.length_m, max(float(cam.pose[2, 3]) - chosen.target.z_m, 0.1))
    return {"u_px": round(p.u, 2), "v_px": round(p.v, 2), "angle_rad": round(p.angle, 5),
            "length_m": round(p.length_m, 4), "length_px": round(length_px, 2), "reason": p.reason}


def _grasp(chosen: ChosenGrasp | None, open_span_px: float | None) -> dict[str, Any] | None:
    """The chosen grasp in the captured frame's pixels, with the open fingers' span (the opening)."""
    if chosen is None:
        return None
    g = chosen.grasp
    return {"u_px": round(g.u, 2), "v_px": round(g.v, 2), "angle_rad": round(g.angle, 5),
            "score": round(float(g.score), 5), "rank": chosen.rank,
            "opening_px": round(open_span_px, 2) if open_span_px else None}
