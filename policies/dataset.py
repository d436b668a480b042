"""The dataset format graspcell.dataset/1 and its reader: `info.json` plus append-only Parquet shards.

    DIR/info.json                    what the dataset is (format, name, gripper, objects, counts, seeds, config)
    DIR/shards/part-00000.parquet    attempts, one row each (columns: SCHEMA)
    DIR/journal.jsonl                attempts not yet in a shard (present only while collecting or after a crash)

Readable without graspcell: `pyarrow.parquet.read_table("DIR/shards")` or `pandas.read_parquet("DIR/shards")`
(files whose names start with `.` are temporary and ignored by both). Crops are PNG bytes of RGB images;
`cv2.imdecode` returns them as BGR, `decode_crop` as RGB.

This is the one implementation of the format: the training data pipeline (policies/fcn/data.py) reads
through it, and the controller's writer (controller/dataset.py) and checker (controller/dataset_check.py)
stand on it. It needs numpy, cv2 and pyarrow only (no torch), and nothing of the controller.
"""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path
from typing import Any, Iterator

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from adapters.core.errors import DatasetError

FORMAT = "graspcell.dataset/1"
INFO = "info.json"
SHARDS = "shards"
JOURNAL = "journal.jsonl"
SHARD_NAME = re.compile(r"^part-(\d{5})\.parquet$")

SCHEMA = pa.schema([
    ("attempt", pa.int64()),      # unique in the dataset, assigned by the writer from 0
    ("trial", pa.int64()),
    ("u", pa.float64()),          # grasp centre, pixels of the full frame
    ("v", pa.float64()),
    ("angle", pa.float64()),      # closing direction in [0, pi), from +u towards +v
    ("label", pa.bool_()),        # outcome == "success"
    ("outcome", pa.string()),
    ("gripper", pa.string()),
    ("objects", pa.string()),
    ("scene_seed", pa.int64()),
    ("crop_png", pa.binary()),    # crop centred on the grasp, RGB PNG
    ("crop_px", pa.int32()),      # side of that crop
    ("t_c_s", pa.float64()),
    ("t_e_s", pa.float64()),
    ("policy", pa.string()),
    ("truth", pa.string()),       # simulator ground truth as JSON text ("null" on a real cell)
])
COLUMNS = tuple(SCHEMA.names)
INFO_KEYS = ("format", "name", "gripper", "objects", "counts", "seeds", "crop_px", "image", "config",
             "code_version", "created")
BATCH_ROWS = 256   # rows per pyarrow batch: bounds the memory of one read


def read_info(root: str | Path) -> dict[str, Any]:
    """The dataset's info.json, checked for its format version and required keys."""
    path = Path(root) / INFO
    if not Path(root).is_dir():
        raise DatasetError(f"{root}: no such dataset directory; run `graspcell collect --out {root}` first")
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing; {root} is not a graspcell dataset") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path}: not readable JSON: {exc}") from None
    if not isinstance(info, dict):
        raise DatasetError(f"{path}: must hold a JSON object")
    fmt = info.get("format")
    if fmt != FORMAT:
        raise DatasetError(f"{path}: format {fmt!r} is not one this graspcell reads (it reads {FORMAT!r})")
    missing = [k for k in INFO_KEYS if k not in info]
    if missing:
        raise DatasetError(f"{path}: missing keys: {', '.join(missing)}")
    counts = info["counts"]
    if not isinstance(counts, dict) or any(not isinstance(counts.get(k), int) or counts[k] < 0
                                           for k in ("attempts", "successes", "shards")):
        raise DatasetError(f"{path}: counts must hold non-negative integers attempts, successes, shards")
    return info


def shard_paths(root: str | Path) -> list[Path]:
    """The committed shards in order; DatasetError on a name that is not part-NNNNN.parquet."""
    folder = Path(root) / SHARDS
    if not folder.is_dir():
        return []
    paths = []
    for p in folder.iterdir():
        if p.name.startswith("."):
            continue  # a temporary file of an interrupted write
        if not SHARD_NAME.match(p.name):
            raise DatasetError(f"{p}: not a shard name (expected part-NNNNN.parquet)")
        paths.append(p)
    return sorted(paths)


def read_shard(path: Path, columns: list[str]) -> pa.Table:
    """Some columns of one shard, whole; DatasetError (one line) for a shard that is damaged or lacks them."""
    try:
        return pq.read_table(path, columns=columns)
    except (pa.ArrowException, OSError, KeyError) as exc:
        reason = (str(exc).splitlines() or [exc.__class__.__name__])[0][:100]
        raise DatasetError(f"{path}: not a readable Parquet shard with columns {', '.join(columns)}: {reason}") from None


def shard_batches(path: Path, columns: list[str] | None = None, batch_rows: int = BATCH_ROWS) -> Iterator[pa.RecordBatch]:
    """Record batches of one shard, `batch_rows` rows at a time."""
    return pq.ParquetFile(path).iter_batches(batch_size=batch_rows, columns=columns)


def iter_batches(root: str | Path, columns: list[str] | None = None, batch_rows: int = BATCH_ROWS) -> Iterator[pa.RecordBatch]:
    """Record batches of every shard in order, one shard open at a time (never all loaded at once)."""
    for path in shard_paths(root):
        yield from shard_batches(path, columns, batch_rows)


def iter_rows(root: str | Path, columns: list[str] | None = None) -> Iterator[dict[str, Any]]:
    for batch in iter_batches(root, columns):
        yield from batch.to_pylist()


def read_journal(root: str | Path) -> list[dict[str, Any]]:
    """Rows in the journal; a torn last line (a crash while writing it) is left out."""
    path = Path(root) / JOURNAL
    rows = []
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        return rows
    for line in text.split(b"\n"):
        if not line.strip():
            continue
        try:
            rows.append(row_from_json(json.loads(line)))
        except (ValueError, KeyError, TypeError):
            break  # only the last line can be torn: nothing after it was ever acknowledged
    return rows


def row_to_json(row: dict[str, Any]) -> str:
    """One journal line (without its newline): the row as JSON, the crop's PNG bytes in base64."""
    out = dict(row)
    out["crop_png"] = base64.b64encode(row["crop_png"]).decode("ascii")
    return json.dumps(out, separators=(",", ":"))


def row_from_json(obj: dict[str, Any]) -> dict[str, Any]:
    row = {k: obj[k] for k in COLUMNS}
    row["crop_png"] = base64.b64decode(obj["crop_png"])
    return row


def decode_crop(png: bytes | None) -> np.ndarray | None:
    """The crop as an H x W x 3 RGB array, or None when the bytes are not a colour image."""
    if not png:
        return None
    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    if bgr is None or bgr.ndim != 3 or bgr.shape[2] != 3:
        return None
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
