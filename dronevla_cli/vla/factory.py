"""Build the grasp policy a platform config names; imports torch only when TinyVLA is asked for.

policy = build_grasp_policy(platform.perception.grasp_policy, platform.gripper, T_body_cam)
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from dronevla_cli.config import GraspPolicyConfig, GripperConfig, grasp_policy_config

POLICIES = ("vla", "geometric")  # the config's `perception.grasp_policy.type`
# What `run --policy` / `eval --policy` accept: vla-only is TinyVLA with no veto, geometry only watching.
POLICY_CHOICES = ("vla", "vla-only", "geometric")


def choose_policy(cfg: GraspPolicyConfig, choice: str) -> GraspPolicyConfig:
    """`cfg` set to the `--policy` choice: "vla" (TinyVLA, geometry may veto), "vla-only" (TinyVLA alone
    decides; geometry still computes and logs what it would have said) or "geometric"."""
    if choice not in POLICY_CHOICES:
        raise ValueError(f"unknown grasp policy {choice!r}; choose one of: {', '.join(POLICY_CHOICES)}")
    # One config class per policy (a union on `type:`): switching policy starts from the other's defaults.
    if choice == "geometric":
        return cfg if cfg.type == "geometric" else grasp_policy_config("geometric")
    vla = cfg if cfg.type == "vla" else grasp_policy_config("vla")
    return vla.model_copy(update={"veto": choice == "vla"})


def policy_name(cfg: GraspPolicyConfig) -> str:
    """The `--policy` choice a config amounts to (what eval's tables are labelled with)."""
    return "vla-only" if cfg.type == "vla" and not getattr(cfg, "veto", True) else cfg.type


@lru_cache(maxsize=4)
def _tinyvla(checkpoint: str | None, runtime: str, threshold: float | None):
    """One loaded model per process and setting: a batch of missions loads it once."""
    from dronevla_cli.vla.policy import TinyVLAGraspPolicy

    return TinyVLAGraspPolicy(checkpoint, runtime=runtime, threshold=threshold)


def build_grasp_policy(cfg: GraspPolicyConfig, gripper: GripperConfig, T_body_cam: np.ndarray,  # noqa: N803
                       asynchronous: bool = False):  # fmt: skip
    """The configured `GraspPolicy`; `asynchronous` (real flights) puts it on a worker thread."""
    from dronevla_cli.vla.geometric import GeometricGraspPolicy

    if cfg.type == "geometric":
        policy = GeometricGraspPolicy(gripper, T_body_cam)
    else:
        from dronevla_cli.vla.policy import ConfirmedGraspPolicy

        # The model is shared (cached); the count of Close frames in a row is this mission's own.
        model = _tinyvla(cfg.checkpoint, cfg.runtime, cfg.threshold)
        policy = ConfirmedGraspPolicy(model, cfg.confirm_frames)
        from dronevla_cli.vla.policy import CheckedGraspPolicy

        # The cross-check keeps geometry's own margin: with none (tried), a fuzzy VLA closed where
        # the depth estimate was 1 cm off and the target outside, in 3 of 3 missions. Without the
        # veto, geometry only watches: every frame's decision says what it would have done.
        policy = CheckedGraspPolicy(policy, GeometricGraspPolicy(gripper, T_body_cam), veto=cfg.veto)
    if asynchronous:
        from dronevla_cli.vla.policy import AsyncGraspPolicy

        policy = AsyncGraspPolicy(policy)
    return policy
