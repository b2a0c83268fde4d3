"""The approach frames every TinyVLA runtime is checked on: (target, metres along the approach, prompt,
the decision expected)."""

from dronevla_cli.types import GripperCommand

APPROACH_CASES = [
    ("red_cup", 0.20, "red cup", GripperCommand.OPEN),  # far out
    ("red_cup", 0.10, "bring me the red cup", GripperCommand.OPEN),  # close, not yet in the zone
    ("red_cup", 0.0, "red cup", GripperCommand.CLOSE),  # centred in the zone
    ("red_cup", 0.0, "the screwdriver", GripperCommand.OPEN),  # in the zone, but not what was asked for
    ("banana", 0.0, "banana", GripperCommand.CLOSE),
    ("banana", 0.15, "fetch the banana", GripperCommand.OPEN),
]
