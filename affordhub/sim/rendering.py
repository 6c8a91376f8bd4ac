"""Headless CPU rendering: choose MuJoCo's OpenGL backend before `mujoco` is imported.

MuJoCo reads `MUJOCO_GL` once, at import. Every affordhub module that needs MuJoCo imports it through
`from affordhub.sim.rendering import mujoco`, so the backend is chosen here first:

- an explicit `MUJOCO_GL` (egl, osmesa, glfw) is respected;
- otherwise EGL when its library loads, else OSMesa, else a `RenderingUnavailableError` that says what to
  install.

Renderers are created with `make_renderer`, which turns a failing OpenGL context into the same clear error.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

from affordhub.errors import AffordhubError

INSTALL_HINT = (
    "install EGL (Debian/Ubuntu: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 libopengl0) "
    "or OSMesa (apt-get install libosmesa6), or set MUJOCO_GL to a working backend"
)


class RenderingUnavailableError(AffordhubError, RuntimeError):
    """No OpenGL backend for offscreen MuJoCo rendering works on this machine."""


def _library_loads(name: str) -> bool:
    path = ctypes.util.find_library(name)
    for candidate in filter(None, (path, f"lib{name}.so.1", f"lib{name}.so")):
        try:
            ctypes.CDLL(candidate)
            return True
        except OSError:
            continue
    return False


def select_gl_backend() -> str:
    """Set `MUJOCO_GL` (and return it) to egl or osmesa unless the user already chose one."""
    chosen = os.environ.get("MUJOCO_GL")
    if chosen:
        return chosen
    if "mujoco" in sys.modules:
        # Too late to choose: mujoco already decided at its import; renderer creation reports problems.
        return ""
    for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if _library_loads(library):
            os.environ["MUJOCO_GL"] = backend
            return backend
    raise RenderingUnavailableError(f"neither EGL nor OSMesa could be loaded for headless rendering: {INSTALL_HINT}")


GL_BACKEND = select_gl_backend()

import mujoco  # noqa: E402  (must follow the backend choice)


def make_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """Create an offscreen renderer, or raise `RenderingUnavailableError` naming the backend that failed."""
    try:
        # No text is drawn and the scene has ~100 geoms: a small font and scene make creation ~4x faster.
        return mujoco.Renderer(
            model, height=height, width=width, max_geom=1000, font_scale=mujoco.mjtFontScale.mjFONTSCALE_50
        )
    except ValueError:  # a size larger than the model's offscreen buffer: a caller bug, not a GL problem
        raise
    except Exception as error:  # mujoco raises several types (FatalError, RuntimeError, ValueError) here
        backend = os.environ.get("MUJOCO_GL", "unset")
        raise RenderingUnavailableError(
            f"cannot create a MuJoCo renderer with MUJOCO_GL={backend}: {error}; {INSTALL_HINT}"
        ) from error
