"""A LeRobotDataset v3.0 structure check written from the format's specification, not from our writer.

The specification: lerobot's `datasets/utils.py` (paths, info keys, defaults), `feature_utils.py`
(`get_hf_features_from_features`: the column types), `compute_stats.py` (the stats and their
shapes), `scripts/convert_dataset_v21_to_v30.py` (the meta/episodes columns). Nothing here imports
dronevla, so a fault in the writer cannot hide in a shared constant.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

INFO_KEYS = {"codebase_version", "robot_type", "fps", "features", "total_episodes", "total_frames",
             "total_tasks", "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "data_path",
             "video_path", "splits"}  # fmt: skip
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
INDEX_DTYPES = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64", "index": "int64",
                "task_index": "int64"}  # fmt: skip
STAT_NAMES = {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}
EPISODE_COLUMNS = {"episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
                   "dataset_from_index", "dataset_to_index"}  # fmt: skip
FILE_RE = re.compile(r"chunk-(\d{3})/file-(\d{3})\.parquet$")


def expected_type(ft: dict) -> pa.DataType:
    """The Arrow type `datasets` gives a feature (lerobot's get_hf_features_from_features)."""
    if ft["dtype"] == "image":
        return pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    value = pa.from_numpy_dtype(np.dtype(ft["dtype"]))
    shape = list(ft["shape"])
    return value if shape == [1] else pa.list_(value, shape[0])


def _check_info(info: dict) -> list[str]:
    p = [f"info.json lacks {k}" for k in sorted(INFO_KEYS - set(info))]
    if info.get("codebase_version") != "v3.0":
        p.append(f"codebase_version is {info.get('codebase_version')!r}, not 'v3.0'")
    if info.get("data_path") != DATA_PATH:
        p.append(f"data_path is {info.get('data_path')!r}")
    videos = [k for k, ft in info.get("features", {}).items() if ft.get("dtype") == "video"]
    if info.get("video_path") != (VIDEO_PATH if videos else None):
        p.append(f"video_path is {info.get('video_path')!r} with video features {videos}")
    if not (isinstance(info.get("fps"), int) and info["fps"] > 0):
        p.append("fps is not a positive integer")
    for key, dtype in INDEX_DTYPES.items():
        if info.get("features", {}).get(key, {}).get("dtype") != dtype:
            p.append(f"feature {key} is not declared {dtype}")
    if info.get("splits", {}).get("train") != f"0:{info.get('total_episodes')}":
        p.append("splits.train does not cover every episode")
    return p


def _check_stats(root: Path, info: dict) -> list[str]:
    p = []
    stats = json.loads((root / "meta" / "stats.json").read_text())
    for key, ft in info["features"].items():
        st = stats.get(key)
        if st is None or set(st) != STAT_NAMES:
            p.append(f"stats.json: {key} has {sorted(st or {})}, not {sorted(STAT_NAMES)}")
            continue
        shape = (3, 1, 1) if ft["dtype"] in ("image", "video") else tuple(ft["shape"])
        for name in STAT_NAMES - {"count"}:
            if np.asarray(st[name]).shape != shape:
                p.append(f"stats.json: {key}/{name} has shape {np.asarray(st[name]).shape}, not {shape}")
        if ft["dtype"] in ("image", "video") and not (0 <= np.min(st["min"]) <= np.max(st["max"]) <= 1):
            p.append(f"stats.json: {key} is not in [0, 1]")
        if not np.all(np.asarray(st["min"]) <= np.asarray(st["mean"])) or not np.all(
            np.asarray(st["mean"]) <= np.asarray(st["max"])
        ):
            p.append(f"stats.json: {key} mean outside [min, max]")
    return p


def _check_tasks(root: Path, info: dict) -> tuple[list[str], dict[int, str]]:
    t = pq.read_table(root / "meta" / "tasks.parquet")
    p = []
    if t.schema.field("task_index").type != pa.int64() or t.schema.field("task").type != pa.string():
        p.append(f"tasks.parquet columns are {t.schema}")
    pandas_meta = json.loads((t.schema.metadata or {}).get(b"pandas", b"{}"))
    if pandas_meta.get("index_columns") != ["task"]:
        p.append("tasks.parquet is not indexed by task (lerobot's load_tasks reads it with pandas)")
    if t.num_rows != info["total_tasks"]:
        p.append(f"tasks.parquet has {t.num_rows} rows, total_tasks {info['total_tasks']}")
    return p, dict(zip(t["task_index"].to_pylist(), t["task"].to_pylist(), strict=True))


def _check_episodes(root: Path, info: dict) -> tuple[list[str], list[dict]]:
    files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not files:
        return ["no meta/episodes/chunk-XXX/file-XXX.parquet"], []
    rows = [r for f in files for r in pq.read_table(f).to_pylist()]
    p = []
    need = EPISODE_COLUMNS | {f"stats/{k}/{s}" for k in info["features"] for s in STAT_NAMES}
    missing = need - set(rows[0])
    if missing:
        p.append(f"meta/episodes lacks {sorted(missing)[:5]}")
        return p, rows
    if [r["episode_index"] for r in rows] != list(range(info["total_episodes"])):
        p.append("meta/episodes' episode_index is not 0..total_episodes-1 in order")
    start = 0
    for r in rows:
        if r["dataset_from_index"] != start or r["dataset_to_index"] - r["dataset_from_index"] != r["length"]:
            p.append(f"episode {r['episode_index']}: from/to index {r['dataset_from_index']}.."
                     f"{r['dataset_to_index']} after {start}, length {r['length']}")  # fmt: skip
        start = r["dataset_to_index"]
    if start != info["total_frames"]:
        p.append(f"episodes end at index {start}, total_frames {info['total_frames']}")
    return p, rows


def _check_data(root: Path, info: dict, episodes: list[dict], tasks: dict[int, str]) -> list[str]:
    p = []
    files = sorted((root / "data").glob("chunk-*/file-*.parquet"))
    where = {(e["data/chunk_index"], e["data/file_index"]) for e in episodes}
    named = {root / DATA_PATH.format(chunk_index=c, file_index=f) for c, f in where}
    if set(files) != named:
        found = [str(f.relative_to(root)) for f in files]
        p.append(f"data files {found} differ from those meta/episodes names")
    for f in files:
        m = FILE_RE.search(f.as_posix())
        if int(m.group(2)) >= info["chunks_size"]:
            p.append(f"{f.name}: file index past chunks_size {info['chunks_size']}")
    by_ep = {e["episode_index"]: e for e in episodes}
    index = 0
    for f in files:
        t = pq.read_table(f)
        for key, ft in info["features"].items():
            if ft["dtype"] == "video":
                continue
            if key not in t.column_names:
                p.append(f"{f.name}: no column {key}")
            elif t.schema.field(key).type != expected_type(ft):
                p.append(f"{f.name}: {key} is {t.schema.field(key).type}, features say {expected_type(ft)}")
        if p:
            return p
        idx = t["index"].to_numpy()
        if not np.array_equal(idx, np.arange(index, index + len(idx))):
            p.append(f"{f.relative_to(root)}: index not continuous from {index}")
        index += len(idx)
        ep = t["episode_index"].to_numpy()
        for e in np.unique(ep):
            rows = idx[ep == e]
            meta = by_ep.get(int(e))
            span = None if meta is None else (meta["dataset_from_index"], meta["dataset_to_index"])
            if (rows[0], rows[-1] + 1) != span:
                p.append(f"{f.relative_to(root)}: episode {e} rows do not match meta/episodes")
                continue
            if not np.array_equal(t["frame_index"].to_numpy()[ep == e], np.arange(len(rows))):
                p.append(f"episode {e}: frame_index is not 0..length-1")
            if {tasks.get(i) for i in t["task_index"].to_numpy()[ep == e]} != set(meta["tasks"]):
                p.append(f"episode {e}: task_index does not name its tasks")
    if index != info["total_frames"]:
        p.append(f"{index} frames in data/, total_frames {info['total_frames']}")
    return p


def v3_problems(root: Path) -> list[str]:
    """Every way the folder `root` departs from LeRobotDataset v3.0; empty if it is sound."""
    root = Path(root)
    info = json.loads((root / "meta" / "info.json").read_text())
    problems = _check_info(info)
    if problems:
        return problems
    problems += _check_stats(root, info)
    task_problems, tasks = _check_tasks(root, info)
    ep_problems, episodes = _check_episodes(root, info)
    problems += task_problems + ep_problems
    if not ep_problems:
        problems += _check_data(root, info, episodes, tasks)
    return problems
