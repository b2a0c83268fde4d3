"""LeRobotDataset v3.0 on disk, written and read with pyarrow (the layout of lerobot's `datasets/utils.py`).

    writer = V3Writer(Path("data/grasp"), features, fps=15, robot_type="dronevla_quadrotor_gripper")
    writer.add_episode("bring me the red cup", {"action": [0.0, 1.0], ...}, kind="approach")
    info = writer.finish({"seed": 0})

    meta/info.json  meta/stats.json  meta/tasks.parquet  meta/episodes/chunk-000/file-000.parquet
    data/chunk-000/file-000.parquet (several episodes a file, a new file past `data_files_size_in_mb`)

Columns are typed as `features` declares, by the rule of lerobot's `get_hf_features_from_features`:
shape [1] is a scalar of its dtype, shape [n] a fixed-size list, `dtype: image` Hugging Face's Image
struct<bytes: binary, path: string>. Stats follow lerobot's `compute_episode_stats`: min, max, mean,
std, count and the quantiles q01..q99 per feature; images per channel in [0, 1], shape (3, 1, 1).
Image stats here are exact, from per-channel histograms of every pixel (lerobot samples frames).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000  # files per chunk folder (lerobot's DEFAULT_CHUNK_SIZE)
DATA_FILES_SIZE_MB = 100  # a data file is closed past this (DEFAULT_DATA_FILE_SIZE_IN_MB)
VIDEO_FILES_SIZE_MB = 200  # DEFAULT_VIDEO_FILE_SIZE_IN_MB (no videos are written here)
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
TASKS_PATH = "meta/tasks.parquet"
STATS_PATH = "meta/stats.json"
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
INDEX_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}  # fmt: skip


class FormatError(ValueError):
    """A folder is not a readable LeRobotDataset v3.0, or one cannot be written."""


def image_type():
    """Hugging Face's Image feature in Arrow: struct<bytes: binary, path: string>."""
    import pyarrow as pa

    return pa.struct([("bytes", pa.binary()), ("path", pa.string())])


def arrow_type(ft: dict):
    """The Arrow type lerobot (through `datasets`) expects for one feature."""
    import pyarrow as pa

    if ft["dtype"] == "image":
        return image_type()
    value = pa.from_numpy_dtype(np.dtype(ft["dtype"]))
    shape = list(ft["shape"])
    if shape == [1]:
        return value
    if len(shape) == 1:
        return pa.list_(value, shape[0])
    raise FormatError(f"only scalar, vector and image features are written, not shape {shape}")


def _hf_feature(ft: dict) -> dict:
    if ft["dtype"] == "image":
        return {"_type": "Image"}
    value = {"dtype": ft["dtype"], "_type": "Value"}
    if list(ft["shape"]) == [1]:
        return value
    return {"feature": value, "length": ft["shape"][0], "_type": "Sequence"}


def arrow_schema(features: dict):
    """The data files' schema, with the `huggingface` metadata `datasets` writes (the hub viewer reads it)."""
    import pyarrow as pa

    hf = {"info": {"features": {k: _hf_feature(ft) for k, ft in features.items()}}}
    fields = [pa.field(k, arrow_type(ft)) for k, ft in features.items()]
    return pa.schema(fields, metadata={"huggingface": json.dumps(hf)})


def numeric_stats(values: np.ndarray) -> dict:
    """lerobot's stats of an (N, ...) array over its first axis; NaNs (values not known) are left out."""
    v = np.asarray(values, dtype=np.float64)
    v = v.reshape(len(v), -1)
    known = ~np.isnan(v).any(axis=1)
    v = v[known]
    if len(v) == 0:
        raise FormatError("a feature has no known value to compute stats from")
    stats = {"min": v.min(axis=0), "max": v.max(axis=0), "mean": v.mean(axis=0), "std": v.std(axis=0),
             "count": np.array([len(v)])}  # fmt: skip
    for name, q in QUANTILES.items():
        stats[name] = np.quantile(v, q, axis=0)
    return stats


def pixel_histogram(img: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 -> (3, 256) counts of each value per channel."""
    return np.stack([np.bincount(img[:, :, c].ravel(), minlength=256) for c in range(img.shape[2])])


def image_stats(hist: np.ndarray, n_frames: int) -> dict:
    """Per-channel stats in [0, 1] from (3, 256) pixel counts, each of shape (3, 1, 1); count = frames."""
    levels = np.arange(256) / 255.0
    total = hist.sum(axis=1)
    mean = hist @ levels / total
    std = np.sqrt(np.maximum(hist @ levels**2 / total - mean**2, 0.0))
    cum = np.cumsum(hist, axis=1)
    lo = np.array([levels[np.flatnonzero(h)[0]] for h in hist])
    hi = np.array([levels[np.flatnonzero(h)[-1]] for h in hist])
    stats = {"min": lo, "max": hi, "mean": mean, "std": std}
    for name, q in QUANTILES.items():
        stats[name] = np.array([levels[np.searchsorted(c, q * c[-1])] for c in cum])
    stats = {k: v.reshape(-1, 1, 1) for k, v in stats.items()}
    stats["count"] = np.array([n_frames])
    return stats


def _as_lists(stats: dict) -> dict:
    return {k: np.asarray(v).tolist() for k, v in stats.items()}


class V3Writer:
    """Writes episodes of frames into a new LeRobotDataset v3.0 folder; `finish` writes meta/.

    `features` are the columns besides lerobot's index columns (timestamp, frame_index,
    episode_index, index, task_index), which the writer fills in. An image column's values are PNG
    bytes; `decode_image` turns them into (H, W, 3) uint8 for the stats."""

    def __init__(self, out: Path, features: dict, fps: int, robot_type: str, decode_image=None,
                 data_file_size_mb: int = DATA_FILES_SIZE_MB, chunks_size: int = CHUNKS_SIZE,
                 compression: str = "snappy"):  # fmt: skip
        self.out = Path(out)
        self.fps = int(fps)
        self.robot_type = robot_type
        self.features = {**features, **INDEX_FEATURES}
        self.schema = arrow_schema(self.features)
        self.decode_image = decode_image
        self.file_limit_b = data_file_size_mb * 1024 * 1024
        self.data_file_size_mb = data_file_size_mb
        self.chunks_size = chunks_size
        self.compression = compression  # zstd where frames repeat (its window finds the copies)
        self.tasks: dict[str, int] = {}
        self.episodes: list[dict] = []
        self.total = 0
        self._values: dict[str, list[np.ndarray]] = {k: [] for k, ft in self.features.items()
                                                     if ft["dtype"] != "image"}  # fmt: skip
        self._hist = {k: np.zeros((3, 256), dtype=np.int64) for k, ft in self.features.items()
                      if ft["dtype"] == "image"}  # fmt: skip
        self._file = (0, 0)
        self._writer = None
        self._file_b = 0

    def _path(self, template: str, where: tuple[int, int]) -> Path:
        return self.out / template.format(chunk_index=where[0], file_index=where[1])

    def _next_file(self) -> None:
        self._writer.close()
        self._writer = None
        chunk, file = self._file
        self._file = (chunk + 1, 0) if file + 1 >= self.chunks_size else (chunk, file + 1)
        self._file_b = 0

    def _write(self, table) -> tuple[int, int]:
        import pyarrow.parquet as pq

        size_b = table.nbytes
        if self._writer is not None and self._file_b + size_b >= self.file_limit_b:
            self._next_file()  # lerobot's rule: the file would pass the limit and holds something
        if self._writer is None:
            path = self._path(DATA_PATH, self._file)
            path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(path, self.schema, compression=self.compression)
        self._writer.write_table(table)
        self._file_b += size_b
        return self._file

    def add_episode(self, task: str, columns: dict[str, list], **meta) -> int:
        """One episode: each feature's values in frame order (`timestamp` among them), the task, and
        what its row in meta/episodes says besides lerobot's columns. Returns its episode index."""
        import pyarrow as pa

        n = len(columns["timestamp"])
        if n < 1 or any(len(v) != n for v in columns.values()):
            raise FormatError("an episode needs at least one frame and the same number of values per column")
        ep = len(self.episodes)
        task_index = self.tasks.setdefault(task, len(self.tasks))
        cols = {**columns, "frame_index": list(range(n)), "episode_index": [ep] * n,
                "index": list(range(self.total, self.total + n)), "task_index": [task_index] * n}  # fmt: skip
        arrays, ep_stats = [], {}
        for key, ft in self.features.items():
            if ft["dtype"] == "image":
                hist = np.zeros((3, 256), dtype=np.int64)
                last, last_hist = None, None
                for png in cols[key]:
                    if png is not last:  # a frame held over several ticks is decoded once
                        last, last_hist = png, pixel_histogram(self.decode_image(png))
                    hist += last_hist
                self._hist[key] += hist
                ep_stats[key] = image_stats(hist, n)
                arrays.append(pa.array([{"bytes": b, "path": None} for b in cols[key]], type=image_type()))
                continue
            values = np.asarray(cols[key], dtype=ft["dtype"])
            self._values[key].append(values)
            ep_stats[key] = numeric_stats(values)
            if values.ndim > 1:  # a vector feature: a fixed-size list column
                arrays.append(pa.FixedSizeListArray.from_arrays(pa.array(values.ravel()), values.shape[1]))
            else:
                arrays.append(pa.array(values, type=arrow_type(ft)))
        try:
            chunk, file = self._write(pa.Table.from_arrays(arrays, schema=self.schema))
        except OSError as exc:
            raise FormatError(f"cannot write {self.out}: {exc}") from None
        row = {"episode_index": ep, "tasks": [task], "length": n, "data/chunk_index": chunk,
               "data/file_index": file, "dataset_from_index": self.total, "dataset_to_index": self.total + n,
               **meta, "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0}  # fmt: skip
        for key, st in ep_stats.items():
            row.update({f"stats/{key}/{name}": v for name, v in _as_lists(st).items()})
        self.episodes.append(row)
        self.total += n
        return ep

    def stats(self) -> dict:
        """meta/stats.json: each feature's stats over every frame of the dataset."""
        out = {k: _as_lists(numeric_stats(np.concatenate(v))) for k, v in self._values.items()}
        out.update({k: _as_lists(image_stats(h, self.total)) for k, h in self._hist.items()})
        return out

    def finish(self, extra: dict | None = None) -> dict:
        """Close the data file, write meta/ (`extra` goes into info.json under `dronevla`); returns info."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not self.episodes:
            raise FormatError("no episode was written")
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        (self.out / "meta").mkdir(parents=True, exist_ok=True)
        tasks = pa.table({"task_index": pa.array(list(self.tasks.values()), pa.int64()),
                          "task": pa.array(list(self.tasks), pa.string())})  # fmt: skip
        pq.write_table(tasks.replace_schema_metadata(_pandas_index_metadata("task", tasks)),
                       self.out / TASKS_PATH)  # fmt: skip
        episodes = self._path(EPISODES_PATH, (0, 0))
        episodes.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(self.episodes), episodes)
        (self.out / STATS_PATH).write_text(json.dumps(self.stats(), indent=1))
        n = len(self.episodes)
        features = {k: {**ft, "fps": self.fps} for k, ft in self.features.items()}
        info = {
            "codebase_version": CODEBASE_VERSION, "robot_type": self.robot_type, "total_episodes": n,
            "total_frames": self.total, "total_tasks": len(self.tasks), "chunks_size": self.chunks_size,
            "data_files_size_in_mb": self.data_file_size_mb, "video_files_size_in_mb": VIDEO_FILES_SIZE_MB,
            "fps": self.fps, "splits": {"train": f"0:{n}"}, "data_path": DATA_PATH, "video_path": None,
            "features": features,
        }  # fmt: skip
        if extra is not None:
            info["dronevla"] = extra
        (self.out / "meta" / "info.json").write_text(json.dumps(info, indent=1))
        return info


def _pandas_index_metadata(index: str, table) -> dict:
    """The `pandas` schema metadata that makes `pandas.read_parquet` restore `index` as the index, as
    lerobot's `write_tasks` (a DataFrame indexed by task) leaves it and `load_tasks` expects."""
    import pyarrow as pa

    columns = [{"name": f.name, "field_name": f.name,
                "pandas_type": "unicode" if f.type == pa.string() else str(f.type),
                "numpy_type": "object" if f.type == pa.string() else str(f.type), "metadata": None}
               for f in table.schema]  # fmt: skip
    meta = {"index_columns": [index], "column_indexes": [{"name": None, "field_name": None,
            "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
            "columns": columns, "creator": {"library": "pyarrow", "version": pa.__version__},
            "pandas_version": "2.2.3"}  # fmt: skip
    return {"pandas": json.dumps(meta)}


def read_info(root: Path) -> dict:
    path = Path(root) / "meta" / "info.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FormatError(f"{root} is not a dataset folder (no meta/info.json)") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise FormatError(f"{path}: not readable JSON ({exc})") from None


def read_tasks(root: Path) -> dict[int, str]:
    import pyarrow.parquet as pq

    t = pq.read_table(Path(root) / TASKS_PATH).to_pydict()
    return dict(zip(t["task_index"], t["task"], strict=True))


def read_episodes(root: Path) -> list[dict]:
    """meta/episodes rows in episode order, without their stats columns."""
    import pyarrow.parquet as pq

    rows = []
    for f in sorted((Path(root) / "meta" / "episodes").glob("chunk-*/file-*.parquet")):
        t = pq.read_table(f)
        t = t.select([c for c in t.column_names if not c.startswith("stats/")])
        rows += t.to_pylist()
    return sorted(rows, key=lambda r: r["episode_index"])


def data_files(root: Path, info: dict, episodes: list[dict]) -> list[Path]:
    """The data files the episodes name, in order; FormatError if one is missing."""
    seen: dict[tuple[int, int], Path] = {}
    for e in episodes:
        where = (e["data/chunk_index"], e["data/file_index"])
        if where not in seen:
            seen[where] = Path(root) / info["data_path"].format(chunk_index=where[0], file_index=where[1])
    missing = [str(p) for p in seen.values() if not p.exists()]
    if missing:
        raise FormatError(f"{root}: data files named in meta/episodes are missing: {', '.join(missing[:3])}")
    return [seen[k] for k in sorted(seen)]


def iter_tables(root: Path, columns: list[str] | None = None) -> Iterator:
    """The data files of a v3.0 folder as pyarrow tables, in index order."""
    import pyarrow.parquet as pq

    info = read_info(root)
    for f in data_files(root, info, read_episodes(root)):
        yield pq.read_table(f, columns=columns)
