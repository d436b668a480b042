"""`graspcell train`: train the grasp network on one dataset or a mix, write the model.

    graspcell train --data data/2Finger-RigidSoft-5K --out models/rigidsoft
    graspcell train --data data/toys:50% --data data/ycb:100% --out models/mix --epochs 30 --seed 1

Writes MODEL.safetensors, its sidecar MODEL.json (architecture, angle bins, input size, datasets with
fractions and class balance, seed, validation metrics, training settings and history, code version)
and MODEL.curves.png (loss and validation accuracy per epoch).
"""

from __future__ import annotations

import datetime as dt
import json
import platform
import time
from pathlib import Path
from typing import Any, Callable

import structlog

from adapters.core.errors import BadInput, DatasetError
from controller.results import code_version

log = structlog.get_logger("graspcell.train")


def open_datasets(specs: list[str], val_split: float, seed: int):
    """The mix; each dataset's info.json is read once, by the dataset format's reader (format, keys, counts)."""
    from policies.fcn.data import DataMix

    return DataMix.open(specs, val_split=val_split, seed=seed)


def train_job(data: list[str], out: str | Path, *, val_split: float = 0.1, epochs: int = 20, seed: int = 0,
              architecture: str = "fast", batch_size: int = 128, lr: float | None = None, patience: int = 4,
              augment: bool = True, alexnet_weights: str = "", threads: int | None = None, class_weight: str = "none",
              progress: bool = True, echo: Callable[[str], None] = print) -> dict[str, Any]:
    """Train and save; returns the sidecar written."""
    from policies.fcn import checkpoint
    from policies.fcn.network import ARCHITECTURES
    from policies.fcn.train import TrainSettings, history_dicts, plot_curves, settings_dict, train

    if epochs < 1:
        raise BadInput(f"--epochs {epochs}: must be at least 1")
    if batch_size < 1:
        raise BadInput(f"--batch-size {batch_size}: must be at least 1")
    if architecture not in ARCHITECTURES:
        raise BadInput(f"--arch {architecture}: allowed: {', '.join(ARCHITECTURES)}")
    if class_weight not in ("none", "balanced"):
        raise BadInput(f"--class-weight {class_weight}: allowed: none, balanced")
    if alexnet_weights and architecture != "paper":
        raise BadInput("--alexnet: only the `paper` architecture has an AlexNet backbone; add --arch paper")
    weights = checkpoint.weights_path(out)
    if weights.exists() and weights.is_dir():
        raise BadInput(f"--out {out}: is a directory; give a model file path such as models/mine")

    mix = open_datasets(data, val_split, seed)
    n_train, n_val = mix.count("train"), mix.count("val")
    if n_train == 0 or n_val == 0:
        raise DatasetError(f"--data: {n_train} training and {n_val} validation attempts; need some of each "
                           "(more data, or another --val-split)")
    pos_train, pos_val = mix.positives("train"), mix.positives("val")
    balance = {"train": {"attempts": n_train, "successes": pos_train, "success_fraction": pos_train / n_train},
               "val": {"attempts": n_val, "successes": pos_val, "success_fraction": pos_val / n_val}}
    names = ", ".join(f"{d['name']} x{d['fraction']:g}" for d in mix.describe())
    echo(f"data: {names}; crops {mix.crop_px} px")
    echo(f"class balance: train {pos_train}/{n_train} successes ({pos_train / n_train:.1%}), "
         f"validation {pos_val}/{n_val} ({pos_val / n_val:.1%})")
    settings = TrainSettings(architecture=architecture, epochs=epochs, batch_size=batch_size, lr=lr, seed=seed,
                             patience=patience, augment=augment, alexnet_weights=alexnet_weights, threads=threads,
                             class_weight=class_weight)
    start = time.perf_counter()
    result = train(mix, settings, progress=progress, log=echo)
    seconds = time.perf_counter() - start
    val = result.validation()
    sidecar = checkpoint.make_sidecar(
        result.net, crop_px=mix.crop_px, image_width=mix.image_width,
        datasets=mix.describe(), seed=seed, val_split=val_split, class_balance=balance,
        validation=val, training={**settings_dict(settings), "best_epoch": result.best_epoch,
                                  "stopped_early": result.stopped_early, "seconds": round(seconds, 2),
                                  "samples_per_s": round(result.samples_per_s, 1),
                                  "history": history_dicts(result.history)},
        parameters=checkpoint.num_parameters(result.net), code_version=code_version(),
        python=platform.python_version(), created=dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
    )
    path = checkpoint.save_model(result.net, weights, sidecar)
    curves = plot_curves(result.history, path.with_suffix(".curves.png"),
                         title=f"{architecture} on {names}")
    echo(f"best epoch {val['epoch']}: validation accuracy {val['accuracy']:.3f} "
         f"(balanced {val['balanced_accuracy']:.3f}), loss {val['loss']:.4f}")
    echo(f"wrote {path}, {checkpoint.sidecar_path(path)}, {curves}")
    log.info("model written", path=str(path), validation=val, seconds=round(seconds, 1))
    return json.loads(checkpoint.sidecar_path(path).read_text(encoding="utf-8"))
