"""Packaging: the one namespace, assets from the installed package, registration (the CLI's
tests are in test_cli.py)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_assets_resolve_from_the_package_not_the_cwd(tmp_path):
    code = (
        "import dije_gym.envs.physics as p, dije_gym.assets as a, os;"
        "path = p.asset_path('scene.xml');"
        "assert os.path.isabs(path) and os.path.isfile(path), path;"
        "print(path)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    path = Path(out.stdout.strip())
    assert path.name == "scene.xml"
    assert not str(path).startswith(str(tmp_path))


def test_missing_asset_raises():
    from dije_gym.envs.physics import asset_path

    with pytest.raises(FileNotFoundError, match="no_such.xml"):
        asset_path("no_such.xml")


def test_installed_wheel_runs_without_the_source_tree(tmp_path):
    """Build a wheel, install it into a fresh target dir and make the env from there."""
    wheel_dir = tmp_path / "wheel"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(wheel_dir),
            str(REPO),
        ],
        check=True,
    )
    wheel = next(wheel_dir.glob("dije_gym-*.whl"))
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
        check=True,
    )
    code = (
        "import gymnasium as gym, dije_gym, dije_gym.envs.physics as p;"
        f"assert p.__file__.startswith({str(target)!r}), p.__file__;"
        "env = gym.make('DIJE/Reach-v0', width=64, height=48); obs, _ = env.reset(seed=0);"
        "assert obs['image'].shape == (48, 64, 3); print(p.asset_path('scene.xml'))"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().startswith(str(target))


def test_make_without_prior_import(tmp_path):
    code = (
        "import gymnasium as gym;"
        "env = gym.make('dije_gym:DIJE/Reach-v0', width=80, height=60);"
        "obs, info = env.reset(seed=1); print(obs['image'].shape)"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "(60, 80, 3)"


def test_importing_mujoco_first_still_renders_headless(tmp_path):
    code = (
        "import mujoco, gymnasium as gym, dije_gym;"
        "env = gym.make('DIJE/Reach-v0', width=64, height=48); obs, _ = env.reset(seed=0);"
        "print(int(obs['image'].std() > 0))"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "1"


def test_bad_gl_backend_names_the_fix(tmp_path):
    code = "import gymnasium as gym, dije_gym; gym.make('DIJE/Reach-v0')"
    env = {**os.environ, "MUJOCO_GL": "osmesa-typo"}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.returncode != 0
    assert "not a backend MuJoCo knows" in out.stderr and "apt-get install" in out.stderr


def test_dije_core_is_reachable_from_the_package():
    import dije_gym

    est = dije_gym.DenseJacobianEstimator(height=4, width=6, n_joints=2)
    assert est.J.shape == (4, 6, 2, 2)
    assert dije_gym.SelfRecognizer and dije_gym.make_flow("dis").name == "dis"
    with pytest.raises(AttributeError):
        dije_gym.NoSuchThing  # noqa: B018
