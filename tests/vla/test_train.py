"""Dataset generation and training on real sim frames: the layout, the labels, the loss going down."""

from __future__ import annotations

import json

import numpy as np

from dronevla_cli.vla.dataset import IMAGE_KEY, load
from dronevla_cli.vla.train import TrainConfig, train


def test_dataset_has_the_lerobot_layout_a_card_and_ground_truth_labels(tiny_dataset):
    info = json.loads((tiny_dataset / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 4 and info["total_frames"] == 64
    assert IMAGE_KEY in info["features"] and (tiny_dataset / "README.md").read_text().startswith("# dronevla")
    data = load(tiny_dataset)
    assert data["images"].shape == (64, 224, 224, 3)
    import pyarrow.parquet as pq

    t = pq.read_table(tiny_dataset / "data" / "chunk-000" / "episode_000000.parquet").to_pydict()
    margin = np.asarray(t["truth.zone_margin_m"])
    band = info["dronevla"]["boundary_band_m"]
    # Close exactly when the named object is inside the zone by the band; nothing left in the band.
    assert (np.asarray(t["action"]) == (margin >= band)).all()
    assert not ((margin >= 0) & (margin < band)).any()
    assert min(info["dronevla"]["scene_seeds"]) >= 1_000_000  # never a mission seed


def test_a_short_training_run_lowers_the_loss(tiny_dataset, tmp_path):
    data = load(tiny_dataset)
    data["path"] = str(tiny_dataset)
    # A narrow one-layer model: the same code path as the paper-sized one, a fraction of the compute.
    small = {"patch_size": 32, "vision_dim": 64, "vision_heads": 2, "vision_layers": 1, "text_dim": 64,
             "text_heads": 2, "text_layers": 1, "head_hidden": 64}  # fmt: skip
    cfg = TrainConfig(
        epochs=8, batch_size=32, lr=2e-3, warmup_frac=0.0, val_fraction=0.0, threads=1, model=small
    )
    record = train(data, cfg, tmp_path, log=lambda s: None)
    losses = record["epochs"]
    assert losses[-1]["train_loss"] < 0.7 * losses[0]["train_loss"]
    assert (tmp_path / "tinyvla.safetensors").stat().st_size < (tmp_path / "last.safetensors").stat().st_size
