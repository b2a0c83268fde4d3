"""The chain of commands that rebuilds the shipped TinyVLA checkpoint, with the seeds and counts it used.

    dronevla vla reproduce --workdir rebuild --dry-run      # print the 11 steps
    dronevla vla reproduce --workdir rebuild                # run them (hours on a 2-core CPU; see README)
    dronevla vla reproduce --workdir rebuild --from-step 6  # resume after step 5

Every step is an ordinary `dronevla` command run in `workdir` (the training configs name their
`init` as runs/<stage>/best.safetensors, relative to it). The counts are those of the shipped
checkpoint's header: 480 scenes of dataset seed 0 (1920 episodes; stages 1-2 train on its first 640),
124 geometric flights of missions 300-423 (stage 4's DAgger frames), 320 scenes of dataset seed 3
drawn at the zone's far face (stage 5): its 924 training scene seeds. The last step measures the
result on the frozen test split, beside the shipped checkpoint.
"""

from __future__ import annotations

from dataclasses import dataclass

from dronevla_cli.vla.splits import FROZEN_DATASET_SEEDS

FROZEN_EPISODES = 320  # the frozen set the result is measured on (`vla/splits.py`)


@dataclass(frozen=True)
class Step:
    """One command of the chain: what it makes and the `dronevla` arguments that make it."""

    makes: str
    args: tuple[str, ...]


def _train(out: str, config: str, *data: str) -> tuple[str, ...]:
    return ("vla", "train", *(a for d in data for a in ("--data", f"data/{d}")), "--out", f"runs/{out}",
            "--config", f"config/vla/{config}")  # fmt: skip


STEPS = (
    Step("data/grasp", ("vla", "dataset", "--episodes", "640", "--seed", "0", "--out", "data/grasp")),
    Step("runs/stage1", _train("stage1", "train.yaml", "grasp")),
    Step("runs/stage2", _train("stage2", "train_stage2.yaml", "grasp")),
    Step("data/grasp_1920", ("vla", "dataset", "--episodes", "1920", "--seed", "0",
                             "--out", "data/grasp_1920")),  # fmt: skip
    Step("runs/tinyvla", _train("tinyvla", "train_stage3.yaml", "grasp_1920")),
    Step("logs/flights", ("eval", "--trials", "124", "--seed", "300", "--policy", "geometric",
                          "--workers", "2", "--keep-logs", "logs/flights")),  # fmt: skip
    Step("data/flight", ("vla", "dataset", "--from-logs", "logs/flights", "--out", "data/flight")),
    Step("runs/stage4", _train("stage4", "train_stage4.yaml", "grasp_1920", "flight")),
    Step("data/grasp_edge", ("vla", "dataset", "--episodes", "1280", "--seed", "3", "--edge-share", "0.5",
                             "--out", "data/grasp_edge")),  # fmt: skip
    Step("runs/stage5", _train("stage5", "train_stage5.yaml", "grasp_1920", "flight", "grasp_edge")),
    Step("data/frozen", ("vla", "dataset", "--episodes", str(FROZEN_EPISODES), "--seed",
                         str(FROZEN_DATASET_SEEDS.start), "--out", "data/frozen")),  # fmt: skip
)
# Then: `dronevla vla eval --data data/frozen --checkpoint runs/stage5/tinyvla.safetensors` beside
# `dronevla vla eval --data data/frozen` (the shipped one); `vla reproduce` runs both at the end.
COMPARE = (("vla", "eval", "--data", "data/frozen", "--json"),
           ("vla", "eval", "--data", "data/frozen", "--checkpoint", "runs/stage5/tinyvla.safetensors",
            "--json"))  # fmt: skip


def command_line(args: tuple[str, ...]) -> str:
    """The step as a user would type it."""
    import shlex

    return "dronevla " + " ".join(shlex.quote(a) for a in args)


def training_scene_seeds() -> set[int]:
    """The scene seeds the chain trains on, from its own steps (what the checkpoint's header must list)."""
    from dronevla_cli.vla.dataset import DatasetSpec, scene_seeds

    seeds: set[int] = set()
    for step in STEPS:
        a = step.args
        if step.makes == "data/frozen":
            continue
        if a[:2] == ("vla", "dataset") and "--seed" in a:
            episodes, seed = int(a[a.index("--episodes") + 1]), int(a[a.index("--seed") + 1])
            seeds |= set(scene_seeds(seed, -(-episodes // DatasetSpec.episodes_per_scene)))
        elif a[0] == "eval":
            first, n = int(a[a.index("--seed") + 1]), int(a[a.index("--trials") + 1])
            seeds |= set(range(first, first + n))
    return seeds
