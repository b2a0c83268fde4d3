"""Real sim frames for the TinyVLA tests: one scene, the gripper put at known points of an approach."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dronevla_cli.config import load_platform, load_world
from dronevla_cli.types import Detection

SCENE_SEED = 4242  # not a dataset scene seed (those are >= 1_000_000)


class ApproachScene:
    """The gripper on the straight approach line to `target`, `along_m` before it (the dataset's geometry)."""

    def __init__(self, seed: int = SCENE_SEED):
        from dronevla_cli.vla.dataset import _Scene

        self.platform, path = load_platform()
        self.world = load_world(self.platform, path)
        self.scene = _Scene(self.platform, self.world, seed)
        self.sim = self.scene.sim

    def frame_at(self, target: str, along_m: float, lateral_m: float = 0.0):
        sim = self.sim
        p_obj = sim.object_position(target)
        n = self.scene.approach_normal(p_obj)
        fwd = np.array([-n[0], -n[1], 0.0])
        side = np.array([-fwd[1], fwd[0], 0.0])
        self.scene.place_gripper(p_obj - fwd * along_m + side * lateral_m, math.atan2(fwd[1], fwd[0]))
        return sim.render(segmentation=True), sim.capture_margin_m(target)

    def detection(self, frame, target: str) -> Detection:
        """The target's box from the renderer's segmentation (what the oracle detector starts from)."""
        idx = [o.name for o in frame.objects].index(target)
        ys, xs = np.nonzero(frame.segmentation == idx)
        return Detection((float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())), 1.0, target,
                         target.replace("_", " "))  # fmt: skip

    def close(self):
        self.scene.close()


@pytest.fixture(scope="session")
def approach_scene():
    scene = ApproachScene()
    yield scene
    scene.close()


@pytest.fixture(scope="session")
def shipped_policy():
    from dronevla_cli.vla.policy import TinyVLAGraspPolicy

    return TinyVLAGraspPolicy(runtime="torch")  # the float32 reference the other runtimes are held to


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """Four real episodes from the dataset generator (64 frames)."""
    from dronevla_cli.vla.dataset import DatasetSpec, generate

    p, path = load_platform()
    out = tmp_path_factory.mktemp("vla") / "grasp"
    generate(DatasetSpec(episodes=4, seed=99), out, p, load_world(p, path))
    return out


@pytest.fixture(scope="session")
def shipped_onnx(tmp_path_factory, shipped_policy):
    """The shipped checkpoint exported to ONNX once for every test that needs it."""
    from dronevla_cli.vla.onnx_export import export_onnx

    return export_onnx(shipped_policy.model, tmp_path_factory.mktemp("onnx") / "tinyvla.onnx")
