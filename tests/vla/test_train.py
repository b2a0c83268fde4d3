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

    t = pq.read_table(tiny_dataset / "data" / "chunk-000" / "file-000.parquet").to_pydict()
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
    # A second stage from the first: its header names the data and the start by name and digest, no path.
    import hashlib
    import json

    from safetensors import safe_open

    init = tmp_path / "best.safetensors"
    again = TrainConfig(epochs=1, max_steps=1, batch_size=32, val_fraction=0.0, threads=1, model=small,
                        init=str(init))  # fmt: skip
    train(data, again, tmp_path / "stage2", log=lambda s: None)
    with safe_open(str(tmp_path / "stage2" / "tinyvla.safetensors"), framework="np") as f:
        header = f.metadata()["train"]
    rec = json.loads(header)
    assert rec["dataset"] == tiny_dataset.name and rec["config"]["init"] == "best.safetensors"
    assert rec["config"]["init_sha256"] == hashlib.sha256(init.read_bytes()).hexdigest()
    assert str(tmp_path) not in header and "/tmp" not in header
    # Its scenes are the whole chain's: the start's header scenes joined with its own data's.
    with safe_open(str(init), framework="np") as f:
        first = json.loads(f.metadata()["train"])
    assert set(rec["scene_seeds"]) == set(first["scene_seeds"]) | set(data["info"]["dronevla"]["scene_seeds"])
    assert rec["init_dataset_seed"] == first["dataset_seed"]


def test_the_training_probes_learn_under_bf16_and_never_ship(tiny_dataset, tmp_path):
    from safetensors import safe_open

    data = load(tiny_dataset)
    data["path"] = str(tiny_dataset)
    assert data["margin_m"].shape == data["labels"].shape
    # Which object each prompt names, and which the approach is to, come with the frames.
    assert all(n in data["objects"] for n in data["named"]) and set(data["target"]) <= set(data["objects"])
    small = {"patch_size": 32, "vision_dim": 64, "vision_heads": 2, "vision_layers": 1, "text_dim": 64,
             "text_heads": 2, "text_layers": 1, "head_hidden": 64}  # fmt: skip
    cfg = TrainConfig(epochs=8, batch_size=32, lr=2e-3, warmup_frac=0.0, val_fraction=0.0, threads=1,
                      precision="bf16", aux_margin_weight=1.0, aux_identity_weight=1.0,
                      model=small)  # fmt: skip
    record = train(data, cfg, tmp_path, log=lambda s: None)
    first, last = record["epochs"][0], record["epochs"][-1]
    for probe in ("fused_margin", "vision_margin", "text_identity", "vision_identity"):
        assert last[f"aux_{probe}_loss"] < 0.7 * first[f"aux_{probe}_loss"], probe
    assert record["epochs"][-1]["train_loss"] < 0.7 * record["epochs"][0]["train_loss"]
    with safe_open(str(tmp_path / "tinyvla.safetensors"), framework="pt") as f:
        keys = list(f.keys())
    assert keys and not any("identity" in k or "margin" in k for k in keys)  # probes are for training only


def test_the_threshold_avoids_closing_just_outside_the_zone():
    from dronevla_cli.vla.train import calibrate_threshold

    # Open frames just outside the zone score 0.6-0.7, as a model whose edge sits a little early does.
    p = np.array([0.05, 0.1, 0.6, 0.65, 0.7, 0.8, 0.9, 0.95, 0.97])
    y = np.array([0, 0, 0, 0, 0, 1, 1, 1, 1])
    margin = np.array([-0.3, -0.1, -0.01, -0.005, -0.002, 0.015, 0.02, 0.03, 0.03])
    t_acc, acc = calibrate_threshold(p, y)
    t_safe, acc_safe = calibrate_threshold(p, y, margin)
    assert 0.7 < t_acc <= 0.8 and acc == 1.0  # accuracy alone: between the classes
    assert t_safe > 0.7 and acc_safe == 1.0  # no near-outside frame is closed on
    p_overlap = p.copy()
    p_overlap[4] = 0.92  # one near-outside frame scores above some true Close frames
    t, a = calibrate_threshold(p_overlap, y, margin)
    assert t > 0.92 and a < 1.0  # it gives up recall rather than close early


def test_edge_share_draws_frames_around_the_zones_far_face(tmp_path):
    from dronevla_cli.config import load_platform, load_world
    from dronevla_cli.vla.dataset import EDGE_WINDOW_M, DatasetError, DatasetSpec, generate

    p, path = load_platform()
    world = load_world(p, path)
    info = generate(DatasetSpec(episodes=4, seed=99, edge_share=1.0), tmp_path / "edge", p, world)
    data = load(tmp_path / "edge")
    far = p.gripper.capture_zone.forward_m[1]
    free = np.asarray([k != "occluded" for k in data["kind"]])  # an occluded approach stops short
    assert free.any()
    along = data["along_m"][free]
    assert (np.abs(along - far) <= EDGE_WINDOW_M + 1e-9).all()  # every frame within 3 cm of the face
    assert info["dronevla"]["edge_share"] == 1.0
    assert "far face" in (tmp_path / "edge" / "README.md").read_text()
    assert info["total_frames"] == 64
    with np.testing.assert_raises(DatasetError):
        generate(DatasetSpec(episodes=1, seed=0, edge_share=1.5), tmp_path / "bad", p, world)
    assert not (tmp_path / "bad").exists()


def test_kind_weights_choose_which_hard_cases_are_drawn(tmp_path):
    from dronevla_cli.config import load_platform, load_world
    from dronevla_cli.vla.dataset import DatasetError, DatasetSpec, generate, parse_kind_weights

    assert parse_kind_weights("offset=3, approach=1") == (0.25, 0.75, 0.0, 0.0)
    bad_inputs = ("offst=1", "offset", "offset=x", "offset=-1", "offset=0", "offset=nan", "offset=1,offset=2",
                  "", ",", "approach=1e308,offset=1e308")  # fmt: skip
    for bad in bad_inputs:
        with np.testing.assert_raises(DatasetError):
            parse_kind_weights(bad)
    p, path = load_platform()
    world = load_world(p, path)
    spec = DatasetSpec(episodes=4, seed=99, frames_per_episode=4, kind_weights=parse_kind_weights("offset=1"))
    info = generate(spec, tmp_path / "offset", p, world)
    data = load(tmp_path / "offset")
    assert info["dronevla"]["episode_kinds"] == {"approach": 0, "offset": 4, "other": 0, "occluded": 0}
    assert (data["labels"] == 0).all() and (data["margin_m"] < 0).all()  # every line misses the target
    assert "--kinds offset=1" in (tmp_path / "offset" / "README.md").read_text()


def test_the_standard_mix_spreads_frames_over_the_whole_approach(tiny_dataset):
    data = load(tiny_dataset)
    assert data["along_m"].max() > 0.12  # frames far out on the approach, not only at the face


def test_prompt_swaps_add_open_frames_naming_another_object(tiny_dataset):
    from dronevla_cli.vla.prompts import named_object
    from dronevla_cli.vla.train import SWAPPED, with_prompt_swaps

    data = load(tiny_dataset)
    n = len(data["labels"])
    idx = np.arange(n)
    eligible = [k for k in idx if data["labels"][k] == 1 and data["named"][k] == data["target"][k]
                and data["kind"][k] != "occluded"]  # fmt: skip
    assert eligible  # the fixture has Close frames of the object approached
    swapped, rows = with_prompt_swaps(data, idx, 1.0, np.random.default_rng(0))
    assert len(rows) == len(eligible) and rows[0] == n
    assert sorted(swapped["image_of"][rows]) == eligible  # the same images, no copies
    assert swapped["images"] is data["images"]
    descriptions = data["info"]["dronevla"]["descriptions"]
    for k in rows:
        src = swapped["image_of"][k]
        assert swapped["labels"][k] == 0 and swapped["kind"][k] == SWAPPED
        assert swapped["target"][k] == data["target"][src] != swapped["named"][k]
        assert named_object(swapped["prompts"][k], descriptions) == swapped["named"][k]
        assert np.isnan(swapped["margin_m"][k])
    assert (swapped["labels"][:n] == data["labels"]).all() and swapped["prompts"][:n] == data["prompts"]
    half, rows_half = with_prompt_swaps(data, idx, 0.5, np.random.default_rng(0))
    assert len(rows_half) == round(0.5 * len(eligible))


def test_training_with_prompt_swaps_keeps_validation_as_the_dataset_is(tiny_dataset, tmp_path):
    data = load(tiny_dataset)
    data["path"] = str(tiny_dataset)
    small = {"patch_size": 32, "vision_dim": 64, "vision_heads": 2, "vision_layers": 1, "text_dim": 64,
             "text_heads": 2, "text_layers": 1, "head_hidden": 64}  # fmt: skip
    cfg = TrainConfig(epochs=2, batch_size=32, lr=2e-3, warmup_frac=0.0, val_fraction=0.25, threads=1,
                      aux_margin_weight=1.0, aux_identity_weight=1.0, prompt_swap=1.0,
                      model=small)  # fmt: skip
    record = train(data, cfg, tmp_path, log=lambda s: None)
    assert record["prompt_swaps"] > 0
    # The swaps are extra training rows; validation is whole episodes of the dataset as it is.
    assert record["train_frames"] - record["prompt_swaps"] + record["val_frames"] == len(data["labels"])
    assert all(np.isfinite(e["aux_fused_margin_loss"]) for e in record["epochs"])  # NaN margins are masked


def test_prompt_swaps_need_the_worlds_descriptions(tiny_dataset):
    from dronevla_cli.vla.train import with_prompt_swaps

    data = load(tiny_dataset)
    data["info"] = {"dronevla": {}}  # a dataset whose card lists no descriptions
    with np.testing.assert_raises(ValueError):
        with_prompt_swaps(data, np.arange(len(data["labels"])), 1.0, np.random.default_rng(0))
