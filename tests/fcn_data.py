"""Tiny graspcell.dataset/1 directories for the learning tests, in exactly the collection layout.

`bars`: each crop shows one dark bar through its centre at a random orientation phi; a grasp is a
success when the jaws close across the bar (executed angle within 20 degrees of phi + 90). The right
angle is visible in the image, so a network can learn it, and only an augmentation that turns the
bin with the image keeps the labels right.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

FORMAT = "graspcell.dataset/1"


def bar_crop(rng: np.random.Generator, crop_px: int, phi: float) -> np.ndarray:
    img = np.empty((crop_px, crop_px, 3), dtype=np.uint8)
    img[:] = rng.integers(150, 210, size=3, dtype=np.uint8)          # table colour
    noise = rng.integers(-12, 13, size=img.shape)
    img = np.clip(img.astype(np.int16) + noise, 0, 255).astype(np.uint8)
    c = (crop_px - 1) / 2
    half = crop_px * 0.45
    p0 = (int(round(c - half * math.cos(phi))), int(round(c - half * math.sin(phi))))
    p1 = (int(round(c + half * math.cos(phi))), int(round(c + half * math.sin(phi))))
    colour = tuple(int(x) for x in rng.integers(20, 90, size=3))
    cv2.line(img, p0, p1, colour, thickness=max(3, crop_px // 8), lineType=cv2.LINE_AA)
    return img


def angle_gap(a: float, b: float) -> float:
    d = abs(a - b) % math.pi
    return min(d, math.pi - d)


def write_dataset(path: Path, n: int, *, crop_px: int = 80, seed: int = 0, shard_rows: int = 200,
                  fmt: str = FORMAT, name: str = "synthetic-bars", start_attempt: int = 0) -> Path:
    """A dataset of `n` bar attempts, about half successes."""
    rng = np.random.default_rng(seed)
    (path / "shards").mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    successes = 0
    shard = 0

    def flush():
        nonlocal rows, shard
        if not rows:
            return
        cols = {k: [r[k] for r in rows] for k in rows[0]}
        schema = pa.schema([
            ("attempt", pa.int64()), ("trial", pa.int64()), ("u", pa.float64()), ("v", pa.float64()),
            ("angle", pa.float64()), ("label", pa.bool_()), ("outcome", pa.string()), ("gripper", pa.string()),
            ("objects", pa.string()), ("scene_seed", pa.int64()), ("crop_png", pa.binary()), ("crop_px", pa.int32()),
            ("t_c_s", pa.float64()), ("t_e_s", pa.float64()), ("policy", pa.string()), ("truth", pa.string()),
        ])
        pq.write_table(pa.table(cols, schema=schema), path / "shards" / f"part-{shard:05d}.parquet")
        shard += 1
        rows = []

    for i in range(n):
        phi = float(rng.uniform(0, math.pi))
        across = (phi + math.pi / 2) % math.pi
        angle = float((across + rng.uniform(-0.3, 0.3)) % math.pi) if rng.random() < 0.5 else float(rng.uniform(0, math.pi))
        label = angle_gap(angle, across) < math.radians(20)
        successes += label
        ok, png = cv2.imencode(".png", cv2.cvtColor(bar_crop(rng, crop_px, phi), cv2.COLOR_RGB2BGR))
        assert ok
        rows.append({
            "attempt": start_attempt + i, "trial": i // 10, "u": float(rng.uniform(200, 1000)),
            "v": float(rng.uniform(150, 550)), "angle": angle, "label": bool(label),
            "outcome": "success" if label else "empty", "gripper": "rg6", "objects": "toys",
            "scene_seed": seed + i // 10, "crop_png": png.tobytes(), "crop_px": crop_px,
            "t_c_s": 0.001, "t_e_s": 10.0, "policy": "random", "truth": json.dumps({"phi": phi}),
        })
        if len(rows) == shard_rows:
            flush()
    flush()
    info = {
        "format": fmt, "name": name, "gripper": "rg6", "objects": "toys",
        "counts": {"attempts": n, "successes": int(successes), "shards": shard},
        "seeds": {"base": seed}, "crop_px": crop_px, "image": {"width": 1280, "height": 720},
        "config": {}, "code_version": "test", "created": "2026-01-01T00:00:00Z",
    }
    (path / "info.json").write_text(json.dumps(info), encoding="utf-8")
    return path
