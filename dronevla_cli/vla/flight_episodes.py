"""Whole flights as LeRobotDataset v3.0 episodes: data for a policy that flies, not only grasps.

    dronevla eval --trials 20 --seed 300 --policy geometric --keep-logs logs/flights
    dronevla logs export logs/flights --lerobot data/flights

Each mission log is one episode, one frame per control tick (the log's `/vehicle/telemetry`, at
`rates.control_hz`), with the prompt as its task:
- `observation.images.camera`: the camera frame last received at that tick (the first frame for the
  ticks before it; the logged JPEG, as
  the Image struct; frames arrive at the perception rate, so a frame repeats over 3-4 ticks and
  the zstd-compressed parquet stores it about once);
- `observation.state`: the estimated pose, velocity, yaw and gripper state (telemetry);
- `action`: the setpoint sent at that tick (`/vehicle/setpoint`: position or velocity, yaw or yaw
  rate, and which of the two it is; a velocity setpoint carries the current position and yaw) and
  the gripper command (from the mission's gripper events);
- per episode in meta/episodes: `success`, `outcome`, the log's name and seed.
Logs are found and opened as `vla dataset --from-logs` does (`flight_data`); a log with no mission
summary (a run cut short) or no telemetry is skipped and reported.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from dronevla_cli.record import topics as tp
from dronevla_cli.record.reader import time_key
from dronevla_cli.vla import lerobot_v3
from dronevla_cli.vla.dataset import DatasetError, decode_png, refuse_existing
from dronevla_cli.vla.flight_data import FlightDataReport, log_files

CAMERA_KEY = "observation.images.camera"
STATE_NAMES = ["x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s", "yaw_rad", "gripper_closed"]
ACTION_NAMES = ["x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s", "yaw_rad", "yaw_rate_rad_s",
                "gripper_close", "velocity_mode"]  # fmt: skip
ROBOT_TYPE = "dronevla_quadrotor_gripper"


def flight_features(width: int, height: int) -> dict:
    return {
        CAMERA_KEY: {"dtype": "image", "shape": [height, width, 3], "names": ["height", "width", "channel"],
                     "info": "the latest camera frame at the tick (JPEG bytes as logged)"},
        "observation.state": {"dtype": "float32", "shape": [len(STATE_NAMES)], "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": [len(ACTION_NAMES)], "names": ACTION_NAMES,
                   "info": "the setpoint sent: position targets (velocity_mode 0) or velocity targets (1)"},
    }  # fmt: skip


def _gripper_commands(log) -> list[tuple[float, float]]:
    """(t, 1.0 close / 0.0 open) from the mission's gripper and release events."""
    out = []
    for t, e in log.messages.get(tp.EVENT, []):
        if e.get("kind") == "gripper" and e.get("command") in ("open", "close"):
            out.append((t, float(e["command"] == "close")))
        elif e.get("kind") == "released":
            out.append((t, 0.0))
    return out


def _action(sp: dict | None, last: list[float] | None, tel: dict, grip: float) -> list[float]:
    """The action row: the setpoint of this tick; none sent: the last one held (before any: hold here)."""
    here = [float(x) for x in tel["p_world"]]
    if sp is None and last is not None:
        return last[:8] + [grip, last[9]]
    if sp is None:
        return here + [0.0, 0.0, 0.0, float(tel["yaw"]), 0.0, grip, 0.0]
    v = [float(x) for x in (sp.get("v_world") or [0.0, 0.0, 0.0])]
    if sp.get("mode") == "velocity":  # no position target: where the vehicle is
        return here + v + [float(tel["yaw"]), float(sp.get("yaw_rate") or 0.0), grip, 1.0]
    return [float(x) for x in sp["p_world"]] + v + [float(sp.get("yaw") or 0.0), 0.0, grip, 0.0]


def episode_frames(log) -> dict[str, list]:
    """The per-tick columns of one mission log; DatasetError if it cannot make an episode."""
    if not log.messages.get(tp.SUMMARY):
        cut = f" ({log.error})" if log.truncated else ""
        raise DatasetError(f"no mission summary: the run did not finish{cut}")
    ticks = log.messages.get(tp.TELEMETRY, [])
    images = log.messages.get(tp.RGB, [])
    if not ticks or not images:
        raise DatasetError("no telemetry or no camera frames")
    setpoints = {time_key(t): m for t, m in log.messages.get(tp.SETPOINT, [])}
    grips = _gripper_commands(log)
    cols: dict[str, list] = {CAMERA_KEY: [], "observation.state": [], "action": [], "timestamp": []}
    k_img, k_grip, grip = 0, 0, 0.0
    hold = None
    t0 = ticks[0][0]
    for t, tel in ticks:
        while k_img + 1 < len(images) and images[k_img + 1][0] <= t + 1e-9:
            k_img += 1
        while k_grip < len(grips) and grips[k_grip][0] <= t + 1e-9:
            grip, k_grip = grips[k_grip][1], k_grip + 1
        hold = _action(setpoints.get(time_key(t)), hold, tel, grip)
        p, v = tel["p_world"], tel["v_world"]
        cols["observation.state"].append([*p, *v, tel["yaw"], float(bool(tel.get("gripper_closed")))])
        cols["action"].append(hold)
        cols[CAMERA_KEY].append(images[k_img][1].data)  # the same bytes object while a frame is held
        cols["timestamp"].append(round(t - t0, 6))
    return cols


def export_flights(logs: list[Path], out: Path, progress: Callable[[int, int], None] | None = None,
                   **writer_options) -> FlightDataReport:  # fmt: skip
    """Write each usable mission log as one episode of a LeRobotDataset v3.0 in `out`."""
    from dronevla_cli.record.replay import ReplayError, open_log

    out = Path(out)
    refuse_existing(out)
    files = log_files(logs)
    writer, used, skipped = None, [], []
    for i, f in enumerate(files):
        try:
            log = open_log(f)
            cols = episode_frames(log)
        except (ReplayError, DatasetError, KeyError, TypeError, ValueError) as exc:
            skipped.append((str(f), str(exc)))
        else:
            rates = log.metadata.get("platform", {}).get("rates", {})
            if writer is None:
                img = images_shape(log)
                writer = lerobot_v3.V3Writer(out, flight_features(*img), int(rates.get("control_hz", 50)),
                                             ROBOT_TYPE, decode_image=decode_png, compression="zstd",
                                             **writer_options)  # fmt: skip
            summary = log.messages[tp.SUMMARY][-1][1]
            meta = log.metadata
            writer.add_episode(meta.get("prompt", ""), cols, log=f.name, seed=meta.get("seed"),
                               success=bool(summary.get("success")), outcome=str(summary.get("outcome")),
                               mission=str(meta.get("mission", {}).get("name")))  # fmt: skip
            used.append(f.name)
        if progress:
            progress(i + 1, len(files))
    if writer is None:
        reasons = "; ".join(f"{Path(f).name}: {why}" for f, why in skipped[:3])
        raise DatasetError(f"none of the {len(files)} logs makes an episode ({reasons})")
    info = writer.finish({"source": "mission_logs", "logs": used,
                          "success": sum(e["success"] for e in writer.episodes)})  # fmt: skip
    return FlightDataReport(info, skipped)


def images_shape(log) -> tuple[int, int]:
    """(width, height) of the log's camera frames."""
    info = log.messages.get(tp.CAMERA_INFO)
    if info:
        return int(info[0][1]["width"]), int(info[0][1]["height"])
    img = log.messages[tp.RGB][0][1].decode()
    return img.shape[1], img.shape[0]
