"""Frame-level evaluation of a TinyVLA checkpoint on a dataset folder.

    dronevla vla eval --data data/grasp-heldout [--checkpoint runs/tinyvla/best.safetensors] [--json]

Reports accuracy, precision and recall of Close, the confusion matrix, accuracy per episode kind and
by how far the named object is from the capture zone's edge (where the errors are), and whether any
scene seed of the data was also in the checkpoint's training data.
"""

from __future__ import annotations

import time

import numpy as np

from dronevla_cli.vla.splits import describe_split

# Bands of the named object's capture-zone margin (m; < 0 outside) that the report breaks accuracy into:
# 1 cm bands within 2 cm of the zone's edge on both sides, where the label flips and the errors are.
MARGIN_BANDS = ((-np.inf, -0.05), (-0.05, -0.02), (-0.02, -0.01), (-0.01, 0.0), (0.0, 0.01), (0.01, 0.02),
                (0.02, np.inf))  # fmt: skip
EDGE_BAND_M = 0.02  # "the band": frames within this of the zone's edge, either side


def _band_name(lo: float, hi: float) -> str:
    """E.g. "outside by 2-5 cm", "inside by >= 2 cm" (of the capture zone)."""
    where = "inside" if lo >= 0 else "outside"
    a, b = sorted((abs(lo) * 100, abs(hi) * 100))
    if b == np.inf:
        return f"{where} by >= {a:.0f} cm"
    return f"{where} by {a:.0f}-{b:.0f} cm"


def _scores(pred: np.ndarray, y: np.ndarray) -> dict:
    """Frames, accuracy, and precision / recall of Close (None where undefined) of a selection."""
    tp, fp, fn = int(np.sum(pred & y)), int(np.sum(pred & ~y)), int(np.sum(~pred & y))
    n = len(y)
    return {"frames": n, "accuracy": float(np.mean(pred == y)) if n else None,
            "precision_close": tp / (tp + fp) if tp + fp else None,
            "recall_close": tp / (tp + fn) if tp + fn else None,
            "close_frames": int(y.sum()),
            "always_open_accuracy": float(np.mean(~y)) if n else None}  # fmt: skip


def by_margin(pred: np.ndarray, y: np.ndarray, margin_m: np.ndarray) -> dict:
    """`_scores` per band of MARGIN_BANDS that holds frames, and "within 2 cm of the edge" (both sides)."""
    out = {}
    for lo, hi in MARGIN_BANDS:
        sel = (margin_m >= lo) & (margin_m < hi)
        if sel.any():
            out[_band_name(lo, hi)] = _scores(pred[sel], y[sel])
    edge = np.abs(margin_m) < EDGE_BAND_M
    if edge.any():
        out["within 2 cm of the edge"] = _scores(pred[edge], y[edge])
    return out


def runtime_proba(checkpoint, runtime: str, images: np.ndarray, prompts: list[str],
                  student=None) -> tuple[np.ndarray, float]:  # fmt: skip
    """(P(Close) per frame as the grasp policy computes it in flight with `runtime`, one frame at a time;
    the policy's threshold: the checkpoint's, or the student's for `openvino-student`)."""
    from dronevla_cli.vla.policy import TinyVLAGraspPolicy

    policy = TinyVLAGraspPolicy(checkpoint, runtime=runtime, student_path=student)
    p = np.array([policy.p_close(img, prompt) for img, prompt in zip(images, prompts, strict=True)])
    return p, policy.threshold


def evaluate(model, meta: dict, data: dict, threshold: float | None = None, runtime: str = "torch",
             student=None) -> dict:  # fmt: skip
    """The eval report (the `--json` object) of `model` on `data` (from `dataset.load`).

    `threshold` None: the checkpoint's calibrated threshold (0.5 if it has none; the student's own
    for `openvino-student`). `runtime` other
    than torch: the frames go through the grasp policy with that runtime (`policy.RUNTIMES`)."""
    from dronevla_cli.vla.train import predict_proba

    t0 = time.perf_counter()
    if runtime == "torch":
        p = predict_proba(model, data["images"], data["prompts"])
        own_threshold = float(meta.get("train", {}).get("threshold", 0.5))
    else:
        p, own_threshold = runtime_proba(meta.get("path"), runtime, data["images"], data["prompts"], student)
    threshold = own_threshold if threshold is None else threshold
    pred = p >= threshold
    at_half = float(np.mean((p >= 0.5) == (data["labels"] == 1))) if len(p) else None
    y = data["labels"] == 1
    tp, fp = int(np.sum(pred & y)), int(np.sum(pred & ~y))
    fn, tn = int(np.sum(~pred & y)), int(np.sum(~pred & ~y))
    kinds = np.array(data["kind"])
    per_kind = {}
    for k in dict.fromkeys(kinds.tolist()):
        sel = kinds == k
        per_kind[k] = {"frames": int(sel.sum()), "accuracy": float(np.mean(pred[sel] == y[sel]))}
    train_seeds = set(meta.get("train", {}).get("scene_seeds", []))
    data_seeds = set(data["info"]["dronevla"]["scene_seeds"])
    seeds = data["info"]["dronevla"].get("seed")
    seeds = seeds if isinstance(seeds, list) else [seeds]
    n = len(y)
    return {
        "checkpoint": meta.get("path"), "data": data.get("path"), "runtime": runtime,
        "student": None if student is None else str(student),
        "accuracy": (tp + tn) / n if n else None,
        "precision_close": tp / (tp + fp) if tp + fp else None,
        "recall_close": tp / (tp + fn) if tp + fn else None,
        "frames": n, "episodes": len(data["episodes"]), "close_frames": int(y.sum()),
        "confusion": {"true_close": {"close": tp, "open": fn}, "true_open": {"close": fp, "open": tn}},
        # Always answering Open: the baseline the accuracy stands beside (most frames are Open).
        "always_open_accuracy": float(np.mean(~y)) if n else None,
        "per_kind": per_kind, "by_margin": by_margin(pred, y, data["margin_m"]), "threshold": threshold,
        "accuracy_at_0_5": at_half, "split": describe_split(seeds, data_seeds),
        "scene_seeds_shared_with_training": len(train_seeds & data_seeds) if train_seeds else None,
        "boundary_band_m": data["info"]["dronevla"].get("boundary_band_m"),
        "wall_s": round(time.perf_counter() - t0, 1),
    }  # fmt: skip
