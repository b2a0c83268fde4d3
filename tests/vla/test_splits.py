"""The frozen test split: nothing that trains or calibrates TinyVLA may draw on its seeds."""

from __future__ import annotations

import json
import re

import pytest
from typer.testing import CliRunner

from dronevla_cli.cli import app
from dronevla_cli.resources import CONFIG_DIR
from dronevla_cli.vla.splits import (
    FROZEN_DATASET_SEEDS,
    FROZEN_MISSION_SEEDS,
    FrozenSplitError,
    describe_split,
    frozen_overlap,
    refuse_frozen,
)

runner = CliRunner()


@pytest.fixture(scope="module")
def frozen_dataset(tmp_path_factory):
    """One real episode of the first frozen seed, rendered as `vla dataset` does (band kept)."""
    out = tmp_path_factory.mktemp("frozen") / "frozen"
    r = runner.invoke(app, ["vla", "dataset", "--episodes", "1", "--seed", str(FROZEN_DATASET_SEEDS.start),
                            "--frames-per-episode", "4", "--out", str(out)])  # fmt: skip
    assert r.exit_code == 0, r.output
    return out


def test_the_shipped_checkpoint_never_trained_on_the_frozen_split():
    from safetensors import safe_open

    from dronevla_cli.vla.checkpoint import SHIPPED_CHECKPOINT

    with safe_open(SHIPPED_CHECKPOINT, "np") as f:  # the header only: no model built
        train = json.loads(f.metadata()["train"])
    assert len(train["scene_seeds"]) == 924
    assert frozen_overlap(train["dataset_seed"], train["scene_seeds"]) == []
    # The check itself: the same record with one frozen mission seed or dataset seed added is caught.
    assert frozen_overlap(train["dataset_seed"], [*train["scene_seeds"], FROZEN_MISSION_SEEDS.start + 7])
    assert frozen_overlap([*train["dataset_seed"], FROZEN_DATASET_SEEDS.stop - 1], train["scene_seeds"])


def test_no_shipped_recipe_names_a_frozen_seed():
    seeds = []
    for path in sorted((CONFIG_DIR / "vla").glob("*.yaml")):
        seeds += [int(s) for s in re.findall(r"--seed (\d+)", path.read_text())]
    assert seeds, "the recipes name the seeds they draw"
    assert not [s for s in seeds if s in FROZEN_DATASET_SEEDS or s in FROZEN_MISSION_SEEDS]


def test_a_frozen_dataset_keeps_the_band_and_is_refused_for_training_and_quantizing(frozen_dataset, tmp_path):
    info = json.loads((frozen_dataset / "meta" / "info.json").read_text())
    assert info["dronevla"]["boundary_band_m"] == 0.0
    assert describe_split([info["dronevla"]["seed"]], info["dronevla"]["scene_seeds"]) == "frozen"
    with pytest.raises(FrozenSplitError, match="frozen test split"):
        refuse_frozen(info)
    for argv in (["vla", "train", "--data", str(frozen_dataset), "--out", str(tmp_path / "run")],
                 ["vla", "quantize", "--data", str(frozen_dataset), "--out", str(tmp_path / "q.onnx")]):
        r = runner.invoke(app, argv)
        assert r.exit_code == 2 and "frozen test split" in r.stderr, r.output
        assert not (tmp_path / "run").exists() and not (tmp_path / "q.onnx").exists()


def test_flight_frames_of_frozen_missions_are_refused():
    # A dataset made --from-logs lists its missions' seeds as scene seeds.
    flights = {"dronevla": {"seed": None, "scene_seeds": [300, 301, FROZEN_MISSION_SEEDS.start]}}
    with pytest.raises(FrozenSplitError, match="1 scene seeds"):
        refuse_frozen(flights, use="calibration")
    refuse_frozen({"dronevla": {"seed": None, "scene_seeds": [300, 301]}})  # training missions pass
    # The held-out world's objects, at any seed.
    with pytest.raises(FrozenSplitError, match="teal_jar"):
        refuse_frozen({"dronevla": {"seed": 7, "scene_seeds": [1_000_001], "descriptions": {"teal_jar": []}}})
    assert describe_split([None], [300, FROZEN_MISSION_SEEDS.start]) == "mixed"


def test_the_reproduce_chain_draws_exactly_the_checkpoints_training_scenes():
    from safetensors import safe_open

    from dronevla_cli.vla.checkpoint import SHIPPED_CHECKPOINT
    from dronevla_cli.vla.reproduce import STEPS, training_scene_seeds

    with safe_open(SHIPPED_CHECKPOINT, "np") as f:
        train = json.loads(f.metadata()["train"])
    assert training_scene_seeds() == set(train["scene_seeds"])  # 480 + 124 + 320 scenes
    r = runner.invoke(app, ["vla", "reproduce", "--workdir", "unused", "--dry-run"])
    assert r.exit_code == 0, r.output
    assert r.stdout.count("dronevla ") == len(STEPS) + 2 and "--trials 124 --seed 300" in r.stdout
    r = runner.invoke(app, ["vla", "reproduce", "--workdir", "unused", "--from-step", "99"])
    assert r.exit_code == 2 and "13 steps" in r.stderr
