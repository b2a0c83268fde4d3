"""Choose MuJoCo's OpenGL backend before mujoco is imported, and say clearly when rendering cannot work.

    from dronevla_cli.sim.gl import ensure_gl_backend, check_renderer
    ensure_gl_backend()   # before the first `import mujoco`
    check_renderer()      # raises RenderBackendError naming what to install

MuJoCo reads `MUJOCO_GL` once, when it is imported. Headless (no `DISPLAY`) we pick EGL: Mesa's software
EGL renders on a machine without a GPU, whereas OSMesa is often not installed (NOTES.md).
"""

from __future__ import annotations

import os
import sys

_HOW_TO_FIX = {
    "egl": "install an EGL driver (Debian/Ubuntu: `apt-get install libegl1 libgl1-mesa-dri libegl-mesa0`), "
    "or, on a machine with a display, set MUJOCO_GL=glfw",
    "osmesa": "install OSMesa (Debian/Ubuntu: `apt-get install libosmesa6`), or set MUJOCO_GL=egl "
    "(`apt-get install libegl1 libgl1-mesa-dri libegl-mesa0`)",
    "glfw": "glfw needs a display (check DISPLAY); headless, unset MUJOCO_GL or set MUJOCO_GL=egl "
    "(`apt-get install libegl1 libgl1-mesa-dri libegl-mesa0`)",
}


class RenderBackendError(RuntimeError):
    """MuJoCo's offscreen renderer cannot be created; the message says what to install or set."""


def ensure_gl_backend() -> str:
    """Set MUJOCO_GL=egl when it is unset and there is no display; return the backend in effect.

    Does nothing when MUJOCO_GL is already set (the user's choice wins). Must run before mujoco is first
    imported; if mujoco is already imported the environment is left alone and the current value returned.
    """
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY") and "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = "egl"
    return os.environ.get("MUJOCO_GL", "glfw")


def check_renderer(width: int = 64, height: int = 48) -> None:
    """Create (and close) a tiny offscreen renderer; raise RenderBackendError if that fails."""
    backend = ensure_gl_backend()
    try:
        import mujoco

        model = mujoco.MjModel.from_xml_string(
            "<mujoco><worldbody><geom type='sphere' size='0.1'/></worldbody></mujoco>"
        )
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # any failure here means "no usable GL"
        raise RenderBackendError(
            f"cannot create MuJoCo's offscreen renderer with MUJOCO_GL={backend}: "
            f"{type(exc).__name__}: {exc}; {_HOW_TO_FIX.get(backend, _HOW_TO_FIX['egl'])}"
        ) from exc
    renderer.close()
