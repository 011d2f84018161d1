"""Pick an OpenGL backend for MuJoCo's offscreen renderer before mujoco is imported.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, so this runs from
``dije_gym/__init__.py``. A user's own ``MUJOCO_GL`` always wins.
"""

from __future__ import annotations

import os
import sys

BACKENDS = ("egl", "osmesa", "glfw")

HEADLESS_HELP = (
    "No OpenGL backend could create an offscreen context for MuJoCo. On a machine without a "
    "display install Mesa's EGL (Debian/Ubuntu: `apt-get install libegl1 libgl1 libgles2`) and "
    "run with MUJOCO_GL=egl, or install OSMesa (`apt-get install libosmesa6`) and run with "
    "MUJOCO_GL=osmesa. With a display, MUJOCO_GL=glfw. Valid MUJOCO_GL values: "
    + ", ".join(BACKENDS)
)


def _has_display() -> bool:
    return sys.platform in ("darwin", "win32") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )


def choose_backend() -> str:
    """Set ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) if unset; return the backend in force."""
    backend = os.environ.get("MUJOCO_GL")
    if not backend:
        backend = "glfw" if _has_display() else _first_loadable(("egl", "osmesa"))
        os.environ["MUJOCO_GL"] = backend
        _reload_if_mujoco_chose_already()
    if backend in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return backend


def _reload_if_mujoco_chose_already() -> None:
    """``import mujoco`` before ``import dije_gym`` fixed the backend to glfw; choose again."""
    module = sys.modules.get("mujoco.rendering.classic.gl_context")
    if module is not None:
        import importlib

        importlib.reload(module)


def make_renderer(model, height: int, width: int):
    """A ``mujoco.Renderer``, or a RuntimeError that names the fix when no GL backend works."""
    import mujoco

    try:
        return mujoco.Renderer(model, height, width)
    except Exception as err:  # noqa: BLE001 - GL failures come as several exception types
        backend = os.environ.get("MUJOCO_GL", "")
        raise RuntimeError(f"MUJOCO_GL={backend!r} failed ({err}). {HEADLESS_HELP}") from err


def _first_loadable(candidates: tuple[str, ...]) -> str:
    import ctypes.util

    libraries = {"egl": "EGL", "osmesa": "OSMesa"}
    for name in candidates:
        if ctypes.util.find_library(libraries[name]):
            return name
    # Neither library is visible to ctypes; let MuJoCo try EGL and fail with HEADLESS_HELP.
    return candidates[0]
