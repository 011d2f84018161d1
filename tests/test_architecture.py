"""The rooms and their one-way dependencies: core <- envs <- controllers / RL <- bench <- CLI."""

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Source folder -> installed package, as pyproject's package-dir maps them.
PACKAGES = {
    "dije_gym": "dije_gym",
    "envs": "dije_gym.envs",
    "baselines/controllers": "dije_gym.baselines.controllers",
    "baselines/rl": "dije_gym.baselines.rl",
    "baselines/bench": "dije_gym.baselines.bench",
}
# What each room must not import (its own room and those below it are allowed).
FORBIDDEN = {
    "dije_gym": ("mujoco", "dije_gym.envs", "dije_gym.baselines"),
    "envs": ("dije_gym.baselines",),
    "baselines/controllers": ("dije_gym.baselines.rl", "dije_gym.baselines.bench", "dije_gym.baselines.cli"),
    "baselines/rl": ("dije_gym.baselines.bench", "dije_gym.baselines.cli"),
    "baselines/bench": ("dije_gym.baselines.cli",),
}
# The one file of the core's folder above everything: ``python -m dije_gym`` runs the CLI.
ENTRY_POINTS = {ROOT / "dije_gym" / "__main__.py"}


def imported_modules(path: Path) -> set[str]:
    """Every module a file imports, at the top or inside functions."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


@pytest.mark.parametrize("room", sorted(FORBIDDEN))
def test_rooms_import_only_downwards(room):
    offences = []
    for path in sorted((ROOT / room).glob("*.py")):
        if path in ENTRY_POINTS:
            continue
        for name in imported_modules(path):
            bad = [f for f in FORBIDDEN[room] if name == f or name.startswith(f + ".")]
            offences += [f"{path.relative_to(ROOT)} imports {name}" for _ in bad]
    assert not offences, offences


def test_the_layer_check_sees_an_upward_import(tmp_path):
    upward = tmp_path / "m.py"
    upward.write_text("def f():\n    from dije_gym.baselines.cli import main\n")
    assert "dije_gym.baselines.cli" in imported_modules(upward)


def test_core_imports_without_mujoco_or_opengl(tmp_path):
    """The estimator runs on a robot's PC: the core imports with a broken MUJOCO_GL, and
    importing it loads neither mujoco nor OpenGL."""
    code = (
        "import sys, dije_gym;"
        "from dije_gym import DIJEWrapper, DenseJacobianEstimator, SelfRecognizer, MotionGate, make_flow;"
        "import dije_gym.tracking, dije_gym.estimator_reference, dije_gym.viz;"
        "import gymnasium as gym; assert 'DIJE/Reach-v0' in gym.registry;"
        "loaded = sorted(m for m in sys.modules"
        " if m.split('.')[0] in ('mujoco', 'OpenGL') or m.startswith('dije_gym.envs'));"
        "print(loaded)"
    )
    env = {**os.environ, "MUJOCO_GL": "no-such-backend"}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_each_registry_names_what_it_builds():
    from dije_gym.baselines.controllers import CONTROLLERS, make_controller
    from dije_gym.tasks import ENTRY_POINTS, TASKS, task_id

    assert set(TASKS.values()) == set(ENTRY_POINTS)
    assert task_id("rake") == "DIJE/Rake-v0" and task_id("DIJE/Rake-v0") == "DIJE/Rake-v0"
    with pytest.raises(ValueError, match="unknown task 'nosuch'; valid: reach, rake, vacuum"):
        task_id("nosuch")
    assert set(CONTROLLERS) == {"dije", "oracle", "broyden", "sparse_kf", "random"}
    with pytest.raises(ValueError, match="unknown controller 'pid'; valid: dije, oracle"):
        make_controller("pid", None)
