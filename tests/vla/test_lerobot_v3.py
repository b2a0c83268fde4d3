"""Grasp datasets are native LeRobotDataset v3.0: checked against the specification, faults injected."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from dronevla_cli.vla.dataset import IMAGE_KEY, DatasetError, EpisodeWriter, dataset_card, load
from tests.lerobot_v3_spec import v3_problems


def _episodes_of(root):
    """The frames of a written dataset back as EpisodeWriter frames, with each episode's prompt and meta."""
    t = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet").to_pylist()
    eps = pq.read_table(root / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    keys = {"action": "action", "truth.along_m": "along_m", "truth.lateral_m": "lateral_m",
            "truth.vertical_m": "vertical_m", "truth.zone_margin_m": "margin_m"}  # fmt: skip
    for e in eps:
        rows = [r for r in t if r["episode_index"] == e["episode_index"]]
        frames = [{"image": r[IMAGE_KEY]["bytes"], "timestamp": r["timestamp"],
                   **{v: r[k] for k, v in keys.items()}} for r in rows]  # fmt: skip
        frames = [{**f, "action": int(f["action"])} for f in frames]
        yield e["tasks"][0], frames, {k: e[k] for k in ("kind", "target", "named", "scene_seed")}


@pytest.fixture(scope="module")
def split_dataset(tiny_dataset, tmp_path_factory):
    """tiny_dataset rewritten with small files and chunks: episodes spread over several files and chunks."""
    out = tmp_path_factory.mktemp("v3") / "split"
    writer = EpisodeWriter(out, data_file_size_mb=0.6, chunks_size=1)
    for prompt, frames, meta in _episodes_of(tiny_dataset):
        writer.add(prompt, frames, **meta)
    info = json.loads((tiny_dataset / "meta" / "info.json").read_text())
    d = info["dronevla"]
    writer.finish({k: v for k, v in d.items() if k != "close_frames"}, dataset_card)
    return out


def test_a_generated_dataset_is_lerobot_v3(tiny_dataset):
    assert v3_problems(tiny_dataset) == []
    info = json.loads((tiny_dataset / "meta" / "info.json").read_text())
    assert info["video_path"] is None and info["features"][IMAGE_KEY]["dtype"] == "image"
    schema = pq.read_schema(tiny_dataset / "data" / "chunk-000" / "file-000.parquet")
    assert schema.field("action").type == pa.float32() and schema.field("timestamp").type == pa.float32()
    stats = json.loads((tiny_dataset / "meta" / "stats.json").read_text())
    data = load(tiny_dataset)
    assert stats["action"]["mean"][0] == pytest.approx(data["labels"].mean())
    # Image stats per channel in [0, 1], exactly those of every pixel.
    assert np.ravel(stats[IMAGE_KEY]["mean"]) == pytest.approx(data["images"].mean(axis=(0, 1, 2)) / 255)
    assert np.ravel(stats[IMAGE_KEY]["std"]) == pytest.approx(data["images"].std(axis=(0, 1, 2)) / 255)
    assert stats[IMAGE_KEY]["count"] == [64]


def test_episodes_span_files_and_chunks_and_load_back_the_same(tiny_dataset, split_dataset):
    files = sorted(split_dataset.glob("data/chunk-*/file-*.parquet"))
    assert len(files) >= 2 and len({f.parent for f in files}) >= 2  # several files, several chunks
    assert max(pq.read_metadata(f).num_rows for f in files) > 16  # and several episodes in a file
    assert v3_problems(split_dataset) == []
    a, b = load(tiny_dataset), load(split_dataset)
    assert np.array_equal(a["images"], b["images"]) and np.array_equal(a["labels"], b["labels"])
    assert a["prompts"] == b["prompts"] and a["kind"] == b["kind"] and a["named"] == b["named"]


def _rewrite(path, fn):
    t = pq.read_table(path)
    pq.write_table(fn(t), path)


@pytest.mark.parametrize("fault", ["index_gap", "float64_timestamp", "no_stats", "info_key", "bad_to_index",
                                   "binary_image"])  # fmt: skip
def test_the_structure_check_catches_each_fault(split_dataset, tmp_path, fault):
    root = tmp_path / "broken"
    shutil.copytree(split_dataset, root)
    last = sorted(root.glob("data/chunk-*/file-*.parquet"))[-1]
    episodes = root / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
    info_path = root / "meta" / "info.json"
    if fault == "index_gap":
        _rewrite(last, lambda t: t.set_column(t.schema.get_field_index("index"), "index",
                                              pc.add(t["index"], 1)))  # fmt: skip
    elif fault == "float64_timestamp":
        _rewrite(last, lambda t: t.set_column(t.schema.get_field_index("timestamp"), "timestamp",
                                              t["timestamp"].cast(pa.float64())))  # fmt: skip
    elif fault == "binary_image":
        _rewrite(last, lambda t: t.set_column(t.schema.get_field_index(IMAGE_KEY), IMAGE_KEY,
                                              t[IMAGE_KEY].combine_chunks().field("bytes")))  # fmt: skip
    elif fault == "no_stats":
        _rewrite(episodes, lambda t: t.drop_columns([c for c in t.column_names if c.startswith("stats/act")]))
    elif fault == "bad_to_index":
        to = "dataset_to_index"
        _rewrite(episodes, lambda t: t.set_column(t.schema.get_field_index(to), to, pc.add(t[to], 1)))
    else:
        info = json.loads(info_path.read_text())
        del info["data_files_size_in_mb"]
        info_path.write_text(json.dumps(info))
    assert v3_problems(root), fault


def test_the_old_v21_layout_still_loads(tiny_dataset, tmp_path):
    """A dataset written by earlier versions (one parquet per episode, JSONL meta, binary PNG column)."""
    old = tmp_path / "v21"
    (old / "data" / "chunk-000").mkdir(parents=True)
    (old / "meta").mkdir()
    tasks: dict[str, int] = {}
    eps = []
    total = 0
    for ep, (prompt, frames, meta) in enumerate(_episodes_of(tiny_dataset)):
        ti = tasks.setdefault(prompt, len(tasks))
        pq.write_table(pa.table({
            "index": range(total, total + len(frames)), "episode_index": [ep] * len(frames),
            "frame_index": range(len(frames)), "timestamp": [f["timestamp"] for f in frames],
            "task_index": [ti] * len(frames), IMAGE_KEY: pa.array([f["image"] for f in frames], pa.binary()),
            "action": [f["action"] for f in frames], "truth.along_m": [f["along_m"] for f in frames],
            "truth.zone_margin_m": [f["margin_m"] for f in frames],
        }), old / "data" / "chunk-000" / f"episode_{ep:06d}.parquet")  # fmt: skip
        eps.append({"episode_index": ep, "tasks": [prompt], "length": len(frames), **meta})
        total += len(frames)
    (old / "meta" / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in eps))
    (old / "meta" / "tasks.jsonl").write_text("".join(json.dumps({"task_index": i, "task": t}) + "\n"
                                                      for t, i in tasks.items()))  # fmt: skip
    info = json.loads((tiny_dataset / "meta" / "info.json").read_text())
    info["codebase_version"] = "v2.1"
    (old / "meta" / "info.json").write_text(json.dumps(info))
    a, b = load(tiny_dataset), load(old)
    assert np.array_equal(a["images"], b["images"]) and np.array_equal(a["labels"], b["labels"])
    assert a["kind"] == b["kind"]
    info["codebase_version"] = "v1.6"
    (old / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetError, match="v1.6"):
        load(old)

