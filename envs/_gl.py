"""Pick an OpenGL backend for MuJoCo's offscreen renderer before mujoco is imported.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, so this runs from
``dije_gym/envs/__init__.py``, before any env module imports mujoco. A user's own
``MUJOCO_GL`` always wins. Without one and without a display: EGL when its library is
installed (Mesa renders on the CPU through it), else OSMesa when that is. PyOpenGL binds its
platform on first import, so a backend cannot be swapped for another inside a running
process: where EGL is installed but cannot make a context, set MUJOCO_GL=osmesa.
"""

from __future__ import annotations

import importlib
import os
import sys

HEADLESS_BACKENDS = ("egl", "osmesa")
VALID_BACKENDS = ("egl", "osmesa", "glfw", "glx", "cgl", "wgl")

HEADLESS_HELP = (
    "No OpenGL backend could create an offscreen context for MuJoCo. On a machine without a "
    "display install Mesa's EGL (Debian/Ubuntu: `apt-get install libegl1 libgl1`) and run "
    "with MUJOCO_GL=egl, or install OSMesa (`apt-get install libosmesa6`) and run with "
    "MUJOCO_GL=osmesa; with a display, MUJOCO_GL=glfw. Valid MUJOCO_GL values: " + ", ".join(VALID_BACKENDS)
)


def _has_display() -> bool:
    return sys.platform in ("darwin", "win32") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )


def choose_backend() -> str:
    """Set ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) if unset; return the backend in force."""
    backend = os.environ.get("MUJOCO_GL", "").strip().lower()
    if backend and backend not in VALID_BACKENDS:
        raise ValueError(f"MUJOCO_GL={backend!r} is not a backend MuJoCo knows. {HEADLESS_HELP}")
    if not backend:
        backend = "glfw" if _has_display() else _first_installed(HEADLESS_BACKENDS)
        _set_backend(backend)
    elif backend in HEADLESS_BACKENDS:
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return backend


def _first_installed(candidates: tuple[str, ...]) -> str:
    import ctypes.util

    libraries = {"egl": "EGL", "osmesa": "OSMesa"}
    for name in candidates:
        if ctypes.util.find_library(libraries[name]):
            return name
    return candidates[0]  # neither is installed: fail in make_renderer with HEADLESS_HELP


def _set_backend(backend: str) -> None:
    os.environ["MUJOCO_GL"] = backend
    if backend in HEADLESS_BACKENDS:
        os.environ["PYOPENGL_PLATFORM"] = backend
    # ``import mujoco`` before ``import dije_gym`` fixed the GL context class: choose again.
    module = sys.modules.get("mujoco.rendering.classic.gl_context")
    if module is not None:
        importlib.reload(module)


# The process that opened an OpenGL context. A child forked from it cannot open one of its
# own: Mesa blocks for ever in the child's new context, through EGL (vector envs hung so) and
# through OSMesa alike (the same llvmpipe rasteriser; tests/test_vector_envs.py).
_CONTEXT_PID: int | None = None

FORK_HELP = (
    "this process was forked from one that had already rendered with OpenGL, and a forked child "
    "cannot open a GL context of its own (Mesa's EGL and OSMesa hang). Start the workers with "
    "spawn or forkserver: "
    'gym.vector.AsyncVectorEnv(fns, context="spawn"), SubprocVecEnv(fns, start_method="spawn"), '
    'or multiprocessing.set_start_method("spawn"); or build and render envs only in the workers'
)


def make_renderer(model, height: int, width: int):
    """A ``mujoco.Renderer``, or a RuntimeError that names the fix when no GL backend works
    or when this process was forked after its parent had rendered."""
    global _CONTEXT_PID
    import mujoco

    if _CONTEXT_PID not in (None, os.getpid()) and os.environ.get("MUJOCO_GL") in HEADLESS_BACKENDS:
        raise RuntimeError(FORK_HELP)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as err:  # noqa: BLE001 - GL failures come as several exception types
        backend = os.environ.get("MUJOCO_GL", "")
        raise RuntimeError(f"MUJOCO_GL={backend!r} failed ({err}). {HEADLESS_HELP}") from err
    _CONTEXT_PID = os.getpid()
    return renderer
