"""dronevla: language-commanded aerial manipulation (DroneVLA, Mehboob et al.)."""

__version__ = "0.1.0"
