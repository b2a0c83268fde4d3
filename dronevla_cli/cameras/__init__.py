"""Cameras that are not the simulator's: an Intel RealSense (pyrealsense2) and frames played back from a log.

Each gives `latest() -> Frame | None` (DESIGN: the Camera protocol); `distortion.py` has the lens
models they report.
"""
