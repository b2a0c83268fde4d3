"""Issue 23's step toward unseen objects: randomised training objects that never draw the held-out
world's kinds, colours or names, nor the frozen split's seeds; the MiniLM text pathway (a config
option, recorded in the header, loaded back; the byte encoder stays the default). Tiny models and a
fake sentence embedder: MiniLM itself is never loaded here."""

from __future__ import annotations

import json
import zlib

import numpy as np
import pytest
import torch
import yaml

from dronevla_cli.config import load_platform, load_world
from dronevla_cli.resources import WORLDS_DIR
from dronevla_cli.vla import random_objects as ro
from dronevla_cli.vla.configuration_tinyvla import TinyVLAConfig
from dronevla_cli.vla.prompts import candidate_descriptions

SMALL = {"patch_size": 32, "vision_dim": 64, "vision_heads": 2, "vision_layers": 1, "text_dim": 64,
         "text_heads": 2, "text_layers": 1, "head_hidden": 64}  # fmt: skip


def _unseen_objects() -> list[dict]:
    return yaml.safe_load((WORLDS_DIR / "unseen.yaml").read_text())["objects"]


def test_random_objects_never_draw_the_held_out_worlds_kinds_colours_or_names():
    unseen = _unseen_objects()
    kinds, colour_words = ro.unseen_words()
    assert {"jar", "thermos", "flask", "battery", "marker", "vase", "plum", "lime", "glass"} <= kinds
    assert {"teal", "pink", "grey", "gray", "gold", "cyan", "magenta", "beige"} <= colour_words
    p, path = load_platform()
    lab_words = {w for o in load_world(p, path).objects for d in candidate_descriptions(o) for w in d.split()}
    saturated = [ro.hsv_of(o["rgba"]) for o in unseen if ro.hsv_of(o["rgba"])[1] >= 0.3]
    assert len(saturated) == 6  # teal, pink, lime, gold, cyan, magenta; grey and beige are near-grey
    names = {o["name"] for o in unseen}
    drawn = [o for k in range(300) for o in ro.random_objects(np.random.default_rng([23, k]))]
    assert len({o.category for o in drawn}) > 20 and len({o.color for o in drawn}) == len(ro.COLOURS)
    for o in drawn:
        assert o.category not in kinds and o.category not in lab_words, o.name
        assert o.color not in colour_words and o.name not in names
        h, s, _ = ro.hsv_of(o.rgba)
        assert s >= ro.MIN_SATURATION  # far from grey (0.05) and beige (0.22)
        assert all(ro.hue_distance(h, hu) >= ro.HUE_GAP_DEG for hu, _, _ in saturated), (o.name, h)
    assert {o.shape for o in drawn} == {"cylinder", "box", "sphere"}
    assert not any(o.graspable for o in drawn if o.category in ro.LARGE_KINDS)


def test_a_random_object_dataset_keeps_off_the_frozen_split(tmp_path):
    from dronevla_cli.vla.dataset import DatasetError, DatasetSpec, generate, load, scene_seeds
    from dronevla_cli.vla.splits import FROZEN_DATASET_SEEDS, frozen_scene_seeds, refuse_frozen

    for seed in (0, 3, 7, 8, 11, 12, 99):  # training seeds: none of their first 2,000 scenes is frozen
        assert not set(scene_seeds(seed, 2000)) & frozen_scene_seeds()
    p, path = load_platform()
    world = load_world(p, path)
    with pytest.raises(DatasetError, match="frozen"):
        generate(DatasetSpec(episodes=2, seed=FROZEN_DATASET_SEEDS.start + 1, random_objects=1.0),
                 tmp_path / "refused", p, world)  # fmt: skip
    assert not (tmp_path / "refused").exists()
    out = tmp_path / "random"
    spec = DatasetSpec(episodes=4, seed=12, frames_per_episode=3, episodes_per_scene=2, random_objects=1.0)
    info = generate(spec, out, p, world)
    d = info["dronevla"]
    assert d["random_object_scenes"] == 2 and d["random_objects"] == 1.0
    refuse_frozen(info)  # no frozen seed, no object of unseen.yaml: training may use it
    unseen_names = {o["name"] for o in _unseen_objects()}
    lab_names = {o.name for o in world.objects}
    data = load(out)
    assert data["images"].shape == (12, 224, 224, 3)
    assert set(data["target"]) and not set(data["target"]) & (lab_names | unseen_names)
    assert not set(d["descriptions"]) & unseen_names
    random_names = set(d["descriptions"]) - lab_names
    assert all(d["descriptions"][n] == [n.replace("_", " ")] for n in random_names)
    assert "--random-objects 1" in (out / "README.md").read_text()


def _fake_embed(texts):
    """A deterministic stand-in for MiniLM: one pseudo-random unit vector per text."""
    out = np.stack([np.random.default_rng(zlib.crc32(t.encode())).normal(size=384) for t in texts])
    return out / np.linalg.norm(out, axis=1, keepdims=True)


@pytest.fixture
def fake_minilm():
    from dronevla_cli.vla import text_minilm

    text_minilm.set_embedder(_fake_embed)
    yield text_minilm
    text_minilm.set_embedder(None)


def test_the_byte_encoder_stays_the_default_and_an_unknown_one_is_refused():
    assert TinyVLAConfig().text_encoder == "bytes"
    assert TinyVLAConfig.from_dict({k: v for k, v in TinyVLAConfig().to_dict().items()
                                    if k != "text_encoder"}).text_encoder == "bytes"  # older headers
    with pytest.raises(ValueError, match="text_encoder"):
        TinyVLAConfig(text_encoder="wordpiece")


def test_the_minilm_pathway_decodes_the_prompt_and_round_trips_a_checkpoint(fake_minilm, tmp_path):
    from safetensors import safe_open

    from dronevla_cli.vla.checkpoint import load_checkpoint, save_checkpoint
    from dronevla_cli.vla.tinyvla import TinyVLA
    from dronevla_cli.vla.tokenizer import ByteTokenizer

    prompts = ["Bring me the TEAL  jar", "the zöpfli thing", "cup"]
    ids, mask = (torch.from_numpy(a) for a in ByteTokenizer(64).encode(prompts))
    assert fake_minilm.decode_ids(ids, mask) == ["bring me the teal jar", "the zöpfli thing", "cup"]
    torch.manual_seed(0)
    model = TinyVLA(TinyVLAConfig(**SMALL, text_encoder="minilm")).eval()
    # MiniLM itself is not in the state dict: only the projection is TinyVLA's.
    assert not [k for k in model.state_dict() if k.startswith("text.") and "proj" not in k]
    x = torch.rand(3, 3, 224, 224)
    with torch.inference_mode():
        logits = model(x, ids, mask)
        t = model.text(ids, mask)
    assert logits.shape == (3, 2) and t.shape == (3, 64)
    assert not torch.allclose(t[0], t[2])  # another prompt, another latent
    path = save_checkpoint(model, tmp_path / "m.safetensors", {"note": "test"})
    with safe_open(str(path), framework="np") as f:
        header = f.metadata()
    assert json.loads(header["config"])["text_encoder"] == "minilm" and "MiniLM" in header["text_model"]
    again, meta = load_checkpoint(path)
    assert meta["config"]["text_encoder"] == "minilm" and "MiniLM" in meta["text_model"]
    with torch.inference_mode():
        assert torch.allclose(again(x, ids, mask), logits, atol=1e-5)


def test_training_from_a_byte_checkpoint_keeps_its_image_encoder_and_head(fake_minilm, tmp_path):
    from dronevla_cli.vla.checkpoint import save_checkpoint
    from dronevla_cli.vla.text_minilm import MiniLMTextEncoder
    from dronevla_cli.vla.tinyvla import TinyVLA
    from dronevla_cli.vla.train import TrainConfig, _initial_model

    start = TinyVLA(TinyVLAConfig(**SMALL))
    path = save_checkpoint(start, tmp_path / "bytes.safetensors")
    cfg = TrainConfig(init=str(path), model={**SMALL, "text_encoder": "minilm"})
    lines: list[str] = []
    model, _ = _initial_model(cfg, lines.append)
    assert isinstance(model.text, MiniLMTextEncoder) and any("fresh text pathway" in s for s in lines)
    s0, s1 = start.state_dict(), model.state_dict()
    assert all(torch.equal(s0[k], s1[k]) for k in s1 if not k.startswith("text."))
    with pytest.raises(ValueError, match="differs"):  # any other size change is still refused
        _initial_model(TrainConfig(init=str(path), model={**SMALL, "head_hidden": 32}), lines.append)


def test_a_whole_model_onnx_export_of_the_minilm_pathway_is_refused(fake_minilm, tmp_path):
    from dronevla_cli.vla.onnx_export import export_onnx
    from dronevla_cli.vla.tinyvla import TinyVLA

    with pytest.raises(RuntimeError, match="frame model"):
        export_onnx(TinyVLA(TinyVLAConfig(**SMALL, text_encoder="minilm")), tmp_path / "m.onnx")
