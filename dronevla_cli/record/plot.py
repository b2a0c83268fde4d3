"""The paper's planning figure from a log: a top view and a 3D view of plan, trajectory, table and person."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dronevla_cli.record import topics as T  # noqa: N812  (the project-wide alias, COMMON)
from dronevla_cli.record.reader import MissionLog

LEG_COLOURS = {"home_to_object": "tab:blue", "object_to_person": "tab:orange", "object_to_place": "tab:orange",
               "to_home": "tab:green", "survey": "tab:gray"}  # fmt: skip


def plot_log(log: MissionLog, out: str | Path) -> Path:
    """Write a PNG: top view (room, table, objects, the person with body radius and safety margin,
    planned path per leg, achieved trajectory, handover point) beside a 3D view."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meta = log.metadata
    room = meta.get("world", {}).get("room", {})
    hx, hy = room.get("size_m", [6.0, 6.0])[0] / 2, room.get("size_m", [6.0, 6.0])[1] / 2
    fig = plt.figure(figsize=(14, 6.5))
    ax = fig.add_subplot(1, 2, 1)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    _draw_scene(ax, ax3, log)
    _draw_flight(ax, ax3, log)
    ax.set_xlim(-hx - 0.2, hx + 0.2)
    ax.set_ylim(-hy - 0.2, hy + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(f'top view: "{meta.get("prompt", "")}" (seed {meta.get("seed")})')
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    ax.grid(alpha=0.3)
    ax3.set_xlim(-hx, hx)
    ax3.set_ylim(-hy, hy)
    ax3.set_zlim(0, room.get("height_m", 3.0))
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_title("3D view: planned (dashed) and achieved (solid)")
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _draw_scene(ax, ax3, log: MissionLog) -> None:
    """The room, the table, the objects and the person (body radius, safety margin, heading)."""
    from matplotlib.patches import Circle, Rectangle

    world, mission = log.metadata.get("world", {}), log.metadata.get("mission", {})
    room = world.get("room", {}).get("size_m", [6.0, 6.0])
    table = world.get("table", {})
    person_spec = world.get("person", {})
    clearance = mission.get("safety", {}).get("clearance_m", 1.0)
    persons = log.messages.get(T.TRUTH_PERSON, [])
    objects = log.messages.get(T.TRUTH_OBJECTS, [])
    hx, hy = room[0] / 2, room[1] / 2
    ax.add_patch(Rectangle((-hx, -hy), room[0], room[1], fill=False, lw=2, color="k"))
    if table:
        (cx, cy), (sx, sy) = table["center_m"], table["size_m"]
        ax.add_patch(
            Rectangle((cx - sx / 2, cy - sy / 2), sx, sy, color="burlywood", alpha=0.6, label="table")
        )
        _table_3d(ax3, cx, cy, sx, sy, table.get("height_m", 0.75))
    if objects:
        for p in objects[0][1]["objects"].values():
            ax.plot(p[0], p[1], "o", ms=3, color="saddlebrown")
    if persons:
        p0, yaw = np.asarray(persons[0][1]["p_xy"]), persons[0][1]["yaw"]
        body = person_spec.get("body_radius_m", 0.25)
        xy = (float(p0[0]), float(p0[1]))
        ax.add_patch(Circle(xy, body, color="tab:red", alpha=0.5, label="person (body radius)"))
        ax.add_patch(
            Circle(
                xy, clearance, fill=False, ls="--", color="tab:red", label=f"safety margin ({clearance:g} m)"
            )
        )
        ax.arrow(p0[0], p0[1], 0.4 * np.cos(yaw), 0.4 * np.sin(yaw), width=0.02, color="tab:red")
        _cylinder_3d(ax3, p0, body, person_spec.get("height_m", 1.75), "tab:red")
        _cylinder_3d(ax3, p0, clearance, 0.05, "tab:red", alpha=0.15)


def _draw_flight(ax, ax3, log: MissionLog) -> None:
    """The planned path of every leg, the achieved trajectory from home, and where objects were released."""
    poses = log.poses(T.POSE) if log.messages.get(T.POSE) else []
    traj = np.array([p for _, p, _ in poses]) if poses else np.zeros((0, 3))
    paths = [
        (t, m["leg"], np.asarray(m["waypoints"], dtype=float))
        for t, m in log.messages.get(T.PLANNED_PATH, [])
    ]
    released = [m for _, m in log.messages.get(T.EVENT, []) if m.get("kind") == "released"]
    shown = set()
    for _, leg, wps in paths:
        colour = LEG_COLOURS.get(leg, "tab:purple")
        label = f"plan: {leg}" if leg not in shown else None
        shown.add(leg)
        ax.plot(wps[:, 0], wps[:, 1], "--", color=colour, lw=1.5, label=label)
        ax3.plot(wps[:, 0], wps[:, 1], wps[:, 2], "--", color=colour, lw=1.2)
    if len(traj):
        ax.plot(traj[:, 0], traj[:, 1], "-", color="k", lw=0.9, label="achieved trajectory")
        ax3.plot(traj[:, 0], traj[:, 1], traj[:, 2], "-", color="k", lw=0.8)
        ax.plot(*traj[0, :2], "k^", ms=8, label="home")
    for r in released:
        p = r["p_world"]
        ax.plot(p[0], p[1], "*", ms=14, color="gold", mec="k", label=f"release ({r.get('where')})")
        ax3.scatter([p[0]], [p[1]], [p[2]], marker="*", s=150, color="gold", edgecolor="k")


def _table_3d(ax, cx, cy, sx, sy, h) -> None:
    xs = [cx - sx / 2, cx + sx / 2, cx + sx / 2, cx - sx / 2, cx - sx / 2]
    ys = [cy - sy / 2, cy - sy / 2, cy + sy / 2, cy + sy / 2, cy - sy / 2]
    ax.plot(xs, ys, [h] * 5, color="saddlebrown")
    for x, y in zip(xs[:4], ys[:4], strict=True):
        ax.plot([x, x], [y, y], [0, h], color="saddlebrown", lw=0.8)


def _cylinder_3d(ax, c, r, h, colour, alpha=0.35) -> None:
    theta = np.linspace(0, 2 * np.pi, 30)
    z = np.array([0.0, h])
    t, zz = np.meshgrid(theta, z)
    ax.plot_surface(c[0] + r * np.cos(t), c[1] + r * np.sin(t), zz, color=colour, alpha=alpha, linewidth=0)
