"""The drone's simulated RGB-D camera: colour, metric depth (with stereo-like noise) and segmentation.

    cam = SimCamera(model, data, platform.camera, world.objects, rng=np.random.default_rng(1))
    frame = cam.render(t)          # types.Frame: rgb, depth_m, intrinsics, T_world_cam, segmentation, ...

The caller keeps the kinematics in `data` current (Simulation.render does): the image, and the camera
pose `T_world_cam` stored with it, are those of `data` at the call.

Conventions, each checked by tests/sim/test_simulation.py against a projected known point:
- Intrinsics: fx = fy = (H / 2) / tan(fovy / 2); cx = (W - 1) / 2, cy = (H - 1) / 2, pixel centres at
  integer coordinates (OpenCV's), so u = fx * x / z + cx, v = fy * y / z + cy in the optical frame.
- `T_world_cam` maps optical-frame points (x right, y down, z forward) to the world. MuJoCo's camera
  looks along its -z with y up, so the optical frame is MuJoCo's rotated by pi about its x axis.
- Depth is MuJoCo's linearised depth buffer: distance along the optical axis (z), not along the ray.
  Noise sigma = base_m + k * z^2 and holes, the realism profile's (`depth:`); quantised to 1 mm like a
  D435; readings outside `depth_range_m` are 0 (invalid).
- Segmentation holds, per pixel, the index into `world.objects` of the object seen there, or -1;
  `person_mask` is True where the person is seen.

A frame is two GL passes through MuJoCo's public rendering API (mjv_updateScene, mjr_render,
mjr_readPixels): lit colour read together with its depth buffer, then segmentation ids. mujoco.Renderer
needs a pass of its own for depth; with it a 320x240 frame took about 20 ms on a 2-core machine's
software GL, against about 12 ms in two passes.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator, Sequence

from dronevla_cli.sim.gl import RenderBackendError, ensure_gl_backend

ensure_gl_backend()  # MuJoCo reads MUJOCO_GL once, on import

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from dronevla_cli.config import CameraConfig, DepthRealism, ObjectSpec  # noqa: E402
from dronevla_cli.sim.depth_model import dark_holes, stereo_shadow  # noqa: E402
from dronevla_cli.sim.mjcf import CAMERA, object_body  # noqa: E402
from dronevla_cli.types import CameraIntrinsics, Frame  # noqa: E402

_OBJ_GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)  # a plain int: comparing an array with the enum is slow
# Optical axes expressed in MuJoCo camera axes: x stays, y and z flip.
_MJCAM_FROM_OPTICAL = np.diag([1.0, -1.0, -1.0])


def _context_of_size(model: mujoco.MjModel, width: int, height: int) -> mujoco.MjrContext:
    """A rendering context whose offscreen buffer is the camera's size, not the model's (640 x 480 or
    more): every pass clears and resolves the whole buffer, so a 320 x 240 camera paid for 4x its pixels.
    The model's own setting is put back at once (another renderer of the model may need it)."""
    glob = model.vis.global_
    saved = glob.offwidth, glob.offheight
    glob.offwidth, glob.offheight = width, height
    try:
        return mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
    finally:
        glob.offwidth, glob.offheight = saved


class FrustumCull:
    """Which geoms cannot show in a camera's image: their bounding sphere lies wholly outside one of the
    view frustum's four side planes or in front of its near plane (a conservative test, with a margin).

    `hidden(data)` moves those geoms into a geom group the scene does not draw (`HIDDEN_GROUP`) for the
    duration of `mjv_updateScene`, then restores the groups: the scene holds only geoms that may cover a
    pixel, in their original order, so colour, depth and segmentation are the same pixel for pixel
    (tests/sim/test_camera_speed.py checks it) while software GL draws about a third of the geoms.
    Planes (an infinite bounding radius) are always drawn.
    """

    HIDDEN_GROUP = mujoco.mjNGROUP - 1
    MARGIN_M = 0.02  # on top of each bounding radius: GL's tessellation stays inside the sphere anyway

    def __init__(self, model: mujoco.MjModel, cam_id: int, aspect: float) -> None:
        self._model = model
        self._cam_id = cam_id
        ty = math.tan(0.5 * math.radians(float(model.cam_fovy[cam_id])))
        tx = ty * aspect
        # Outward normals in MuJoCo's camera frame (it looks along -z): right, left, top, bottom, near.
        normals = np.array(
            [[1.0, 0.0, tx], [-1.0, 0.0, tx], [0.0, 1.0, ty], [0.0, -1.0, ty], [0.0, 0.0, 1.0]]
        )
        self._normals_T = (normals / np.linalg.norm(normals, axis=1, keepdims=True)).T
        self._offset = np.array([0.0, 0.0, 0.0, 0.0, model.vis.map.znear * model.stat.extent])
        self._radius = model.geom_rbound + self.MARGIN_M
        self._cullable = model.geom_rbound > 0.0  # planes: rbound 0, unbounded
        self._groups = model.geom_group.copy()

    def outside(self, data: mujoco.MjData) -> np.ndarray:
        """(ngeom,) bool: the geoms that cannot appear in the image at `data`'s kinematics."""
        cam = self._cam_id
        p_cam = (data.geom_xpos - data.cam_xpos[cam]) @ data.cam_xmat[cam].reshape(3, 3)
        distance = p_cam @ self._normals_T + self._offset  # signed, > 0 outside each plane
        return self._cullable & (distance > self._radius[:, None]).any(axis=1)

    @contextlib.contextmanager
    def hidden(self, data: mujoco.MjData) -> Iterator[None]:
        groups = self._model.geom_group
        groups[self.outside(data)] = self.HIDDEN_GROUP
        try:
            yield
        finally:
            groups[:] = self._groups


class SimCamera:
    """One offscreen GL context bound to the camera `camera_name`, reused for every frame."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        config: CameraConfig,
        objects: Sequence[ObjectSpec],
        rng: np.random.Generator,
        camera_name: str = CAMERA,
        depth: DepthRealism | None = None,
    ):
        self._model = model
        self._data = data
        self._config = config
        self._depth = DepthRealism() if depth is None else depth  # the realism profile's noise and holes
        self._rng = rng
        self._cam_id = model.camera(camera_name).id
        w, h = config.width, config.height
        if w > model.vis.global_.offwidth or h > model.vis.global_.offheight:
            raise ValueError(f"camera {w}x{h} exceeds the model's offscreen buffer")
        try:
            self._gl = mujoco.GLContext(w, h)
            self._gl.make_current()
            self._ctx = _context_of_size(model, w, h)
        except Exception as exc:  # any failure here means "no usable GL"
            raise RenderBackendError(
                f"cannot create an offscreen GL context with MUJOCO_GL="
                f"{os.environ.get('MUJOCO_GL', '(unset)')}: {exc}; headless, set MUJOCO_GL=egl before mujoco "
                "is first imported (see dronevla_cli.sim.gl)"
            ) from exc
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, 4 * model.ngeom))
        self._cull = FrustumCull(model, self._cam_id, w / h)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[FrustumCull.HIDDEN_GROUP] = 0  # (MuJoCo's default hides it too)
        self._mjv_cam = mujoco.MjvCamera()
        self._mjv_cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._mjv_cam.fixedcamid = self._cam_id
        self._rect = mujoco.MjrRect(0, 0, w, h)
        self._rgb_buf = np.empty((h, w, 3), dtype=np.uint8)
        self._depth_buf = np.empty((h, w), dtype=np.float32)
        self._seg_buf = np.empty((h, w, 3), dtype=np.uint8)
        # The reversed-Z depth buffer -> metres, as mujoco.Renderer converts it.
        extent = model.stat.extent
        near, far = model.vis.map.znear * extent, model.vis.map.zfar * extent
        self._depth_c = 0.5 * (far + near) / (far - near) - 0.5
        self._depth_d = far * near / (far - near)

        f = 0.5 * h / math.tan(0.5 * math.radians(float(model.cam_fovy[self._cam_id])))
        self.intrinsics = CameraIntrinsics(width=w, height=h, fx=f, fy=f, cx=0.5 * (w - 1), cy=0.5 * (h - 1))
        self.objects = tuple(o.info() for o in objects)
        # Per geom id: the index into `objects` (-1: none) and whether it is the person.
        self._geom_object = np.full(model.ngeom, -1, dtype=np.int32)
        for i, spec in enumerate(objects):
            self._geom_object[model.geom(object_body(spec.name)).id] = i
        self._geom_person = np.array(
            [(model.geom(g).name or "").startswith(("person_", "bystander_")) for g in range(model.ngeom)],
            dtype=bool,
        )
        # The vehicle's own parts (gripper, frame) seen by its camera: their depth is removed, as a
        # robot self-filter does with a calibrated mask, so that the fingers in front of an object
        # are never taken for the object's surface.
        self._geom_self = np.array(
            [(model.geom(g).name or "").startswith("drone_") for g in range(model.ngeom)], dtype=bool
        )
        self.self_mask: np.ndarray | None = None
        self._noise_pool: np.ndarray | None = None
        self._noise_shape: tuple[int, int] | None = None
        self._closed = False

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._ctx.free()
            self._gl.free()

    # --- single passes (also what the benchmark times) -----------------------------------------------

    def update_scene(self) -> None:
        """Take the geometry and camera pose from `data`; the passes below then draw it.

        Geoms wholly outside the camera's view are left out of the scene (`FrustumCull`): they would
        give no pixel, and every geom drawn costs software GL its vertex work and a draw call."""
        with self._cull.hidden(self._data):
            mujoco.mjv_updateScene(
                self._model,
                self._data,
                self._option,
                None,
                self._mjv_cam,
                mujoco.mjtCatBit.mjCAT_ALL,
                self._scene,
            )

    def _draw(self, segmentation: bool) -> None:
        self._gl.make_current()
        flags = self._scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segmentation
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segmentation
        try:
            mujoco.mjr_render(self._rect, self._scene, self._ctx)
        finally:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False

    def render_color_depth(self, *, rgb: bool = True, depth: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """One lit pass: (H, W, 3) uint8 colour and (H, W) float32 depth in metres (noisy, 0 = invalid)."""
        self._draw(segmentation=False)
        mujoco.mjr_readPixels(
            self._rgb_buf if rgb else None, self._depth_buf if depth else None, self._rect, self._ctx
        )
        # GL's rows start at the bottom.
        colour = np.ascontiguousarray(self._rgb_buf[::-1]) if rgb else np.empty((0, 0, 3), np.uint8)
        z = self._depth_to_metres(self._depth_buf[::-1]) if depth else np.empty((0, 0), np.float32)
        return colour, z

    def render_rgb(self) -> np.ndarray:
        return self.render_color_depth(depth=False)[0]

    def render_depth(self) -> np.ndarray:
        return self.render_color_depth(rgb=False)[1]

    def _depth_to_metres(self, buffer: np.ndarray, noise: bool = True) -> np.ndarray:
        # float32 is plenty here: the buffer's own resolution is about 0.05 mm at 6 m. The steps write in
        # place (the same float32 operations, in the same order, as the plain expressions).
        z = buffer + np.float32(self._depth_c)
        np.divide(np.float32(self._depth_d), z, out=z)
        if noise:
            dn = self._depth
            sigma = np.float32(dn.slope_per_m) * z
            sigma *= z
            sigma += np.float32(dn.base_m)
            sigma *= self._unit_noise(z.shape)
            z += sigma
        z *= np.float32(1000.0)
        np.round(z, out=z)
        z *= np.float32(0.001)
        lo, hi = self._config.depth_range_m
        z[(z < lo) | (z > hi)] = 0.0
        return z

    def _unit_noise(self, shape: tuple[int, int]) -> np.ndarray:
        """Standard-normal noise per pixel: a seeded draw from a pool (a fresh draw costs ~2 ms a frame),
        rolled by a seeded shift. Each pool image is kept tiled 2 x 2, so the roll is a view into it."""
        if self._noise_pool is None or self._noise_shape != shape:
            pool = self._rng.standard_normal((4, *shape), dtype=np.float32)
            self._noise_pool, self._noise_shape = np.tile(pool, (1, 2, 2)), shape
        k = int(self._rng.integers(4))
        dy, dx = int(self._rng.integers(shape[0])), int(self._rng.integers(shape[1]))
        h, w = shape
        # np.roll(pool[k], (dy, dx), axis=(0, 1))[i, j] = pool[k][(i - dy) % h, (j - dx) % w]
        return self._noise_pool[k, h - dy : 2 * h - dy, w - dx : 2 * w - dx]

    def render_segmentation(self) -> tuple[np.ndarray, np.ndarray]:
        """(object index per pixel, -1 elsewhere; int32) and the person mask (bool), both (H, W)."""
        self._draw(segmentation=True)
        mujoco.mjr_readPixels(self._seg_buf, None, self._rect, self._ctx)
        scene = self._scene
        n = scene.ngeom
        # The colour of a pixel is the segid + 1 of the geom drawn there (0: background), 24 bits over RGB.
        if n < 255:
            segid = np.ascontiguousarray(self._seg_buf[::-1, :, 0])  # the other channels are zero
        else:
            ids = self._seg_buf[::-1].astype(np.int32)
            segid = np.minimum(ids[..., 0] + (ids[..., 1] << 8) + (ids[..., 2] << 16), n)
        to_object = np.full(max(n + 1, 256), -1, dtype=np.int32)
        to_person = np.zeros(max(n + 1, 256), dtype=bool)
        to_self = np.zeros(max(n + 1, 256), dtype=bool)
        for i in range(n):
            g = scene.geoms[i]
            if g.objtype == _OBJ_GEOM and g.segid >= 0:
                to_object[g.segid + 1] = self._geom_object[g.objid]
                to_person[g.segid + 1] = self._geom_person[g.objid]
                to_self[g.segid + 1] = self._geom_self[g.objid]
        # np.take: the same lookup as to_self[segid], in a third of the time
        self.self_mask = np.take(to_self, segid)
        return np.take(to_object, segid), np.take(to_person, segid)

    def _holes(self, rgb: np.ndarray, depth: np.ndarray) -> None:
        """The realism profile's stereo holes, in place (sim/depth_model.py); none in the ideal world."""
        dn = self._depth
        if dn.edge_holes:
            depth[stereo_shadow(depth, self.intrinsics.fx, dn.baseline_m)] = 0.0
        if dn.dark_hole_rate > 0.0 and dn.dark_level > 0.0:
            depth[dark_holes(rgb, dn.dark_level, dn.dark_hole_rate, self._rng)] = 0.0

    def T_world_cam(self) -> np.ndarray:  # noqa: N802 - transform naming convention
        """4x4 pose of the optical frame in the world, from `data`'s current kinematics."""
        T = np.eye(4)  # noqa: N806
        T[:3, :3] = self._data.cam_xmat[self._cam_id].reshape(3, 3) @ _MJCAM_FROM_OPTICAL
        T[:3, 3] = self._data.cam_xpos[self._cam_id]
        return T

    # --- one frame ---------------------------------------------------------------------------------------

    def render(self, t: float, segmentation: bool = True) -> Frame:
        """A Frame (RGB, depth, and unless told not to segmentation and person mask) stamped `t`."""
        self.update_scene()
        rgb, depth = self.render_color_depth()
        seg, person_mask = self.render_segmentation() if segmentation else (None, None)
        if self.self_mask is None:
            self.render_segmentation()  # the self mask is fixed in the image: learn it once
        depth[self.self_mask] = 0.0
        self._holes(rgb, depth)
        return Frame(
            t=t,
            rgb=rgb,
            depth_m=depth,
            intrinsics=self.intrinsics,
            T_world_cam=self.T_world_cam(),
            segmentation=seg,
            objects=self.objects,
            person_mask=person_mask,
        )
