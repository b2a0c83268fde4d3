"""Frame-level evaluation of a TinyVLA checkpoint on a dataset folder.

    dronevla vla eval --data data/grasp-heldout [--checkpoint runs/tinyvla/best.safetensors] [--json]

Reports accuracy, precision and recall of Close, the confusion matrix, accuracy per episode kind,
and whether any scene seed of the data was also in the checkpoint's training data.
"""

from __future__ import annotations

import time

import numpy as np


def evaluate(model, meta: dict, data: dict, threshold: float | None = None) -> dict:
    """The eval report (the `--json` object) of `model` on `data` (from `dataset.load`).

    `threshold` None: the checkpoint's calibrated threshold (0.5 if it has none)."""
    from dronevla_cli.vla.train import predict_proba

    if threshold is None:
        threshold = float(meta.get("train", {}).get("threshold", 0.5))
    t0 = time.perf_counter()
    p = predict_proba(model, data["images"], data["prompts"])
    pred = p >= threshold
    at_half = float(np.mean((p >= 0.5) == (data["labels"] == 1))) if len(p) else None
    y = data["labels"] == 1
    tp, fp = int(np.sum(pred & y)), int(np.sum(pred & ~y))
    fn, tn = int(np.sum(~pred & y)), int(np.sum(~pred & ~y))
    kind = {e["episode_index"]: e["kind"] for e in data["episodes"]}
    kinds = np.array([kind[int(i)] for i in data["episode_index"]])
    per_kind = {}
    for k in dict.fromkeys(kinds.tolist()):
        sel = kinds == k
        per_kind[k] = {"frames": int(sel.sum()), "accuracy": float(np.mean(pred[sel] == y[sel]))}
    train_seeds = set(meta.get("train", {}).get("scene_seeds", []))
    data_seeds = set(data["info"]["dronevla"]["scene_seeds"])
    n = len(y)
    return {
        "checkpoint": meta.get("path"), "data": data.get("path"),
        "accuracy": (tp + tn) / n if n else None,
        "precision_close": tp / (tp + fp) if tp + fp else None,
        "recall_close": tp / (tp + fn) if tp + fn else None,
        "frames": n, "episodes": len(data["episodes"]), "close_frames": int(y.sum()),
        "confusion": {"true_close": {"close": tp, "open": fn}, "true_open": {"close": fp, "open": tn}},
        "per_kind": per_kind, "threshold": threshold, "accuracy_at_0_5": at_half,
        "scene_seeds_shared_with_training": len(train_seeds & data_seeds) if train_seeds else None,
        "boundary_band_m": data["info"]["dronevla"].get("boundary_band_m"),
        "wall_s": round(time.perf_counter() - t0, 1),
    }  # fmt: skip
