"""Vector envs: every start method works, and a fork after a render fails with the fix
instead of hanging. Each case runs in a subprocess with a timeout, so a hang fails the test."""

import ctypes.util
import os
import subprocess
import sys

import pytest

from dije_gym.envs._gl import HEADLESS_BACKENDS

PRELUDE = """
import sys, numpy as np, gymnasium as gym, dije_gym
def make():
    return gym.make("DIJE/Reach-v0", width=64, height=48)
def make_wrapped():
    return dije_gym.DIJEWrapper(make())
"""
CASES = {
    "make_vec": 'v = gym.make_vec("DIJE/Reach-v0", 2, vectorization_mode="async", width=64, height=48)',
    "make_vec_wrapped": (
        'v = gym.make_vec("DIJE/Reach-v0", 2, vectorization_mode="async", wrappers=[dije_gym.DIJEWrapper],'
        " width=64, height=48)"
    ),
    **{
        f"async_{ctx}": f'make(); v = gym.vector.AsyncVectorEnv([make_wrapped] * 2, context="{ctx}")'
        for ctx in ("fork", "forkserver", "spawn")
    },
}
STEP = """
obs, _ = v.reset(seed=0)
obs, *_ = v.step(np.zeros((2, 4), np.float32))
assert obs["image"].shape == (2, 48, 64, 3) and np.ptp(obs["image"]) > 0
v.close()
print("ok")
"""
SB3 = """
from stable_baselines3.common.vec_env import SubprocVecEnv
make()  # the parent has built an env first
v = SubprocVecEnv([make] * 2, start_method="{method}")
v.seed(0)
obs = v.reset()
obs, *_ = v.step(np.zeros((2, 4), np.float32))
assert obs["image"].shape == (2, 48, 64, 3)
v.close()
print("ok")
"""


def run(code: str, tmp_path, env: dict | None = None) -> subprocess.CompletedProcess:
    script = tmp_path / "case.py"
    script.write_text(
        PRELUDE + 'if __name__ == "__main__":\n' + "".join(f"    {line}\n" for line in code.splitlines())
    )
    return subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=180, cwd=tmp_path, env=env
    )


@pytest.mark.parametrize("case", sorted(CASES))
def test_gymnasium_vector_envs(case, tmp_path):
    out = run(CASES[case] + STEP, tmp_path)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]


@pytest.mark.parametrize("method", ["fork", "forkserver", "spawn"])
def test_sb3_subproc_vec_env(method, tmp_path):
    pytest.importorskip("stable_baselines3")
    out = run(SB3.format(method=method), tmp_path)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]


@pytest.mark.parametrize("backend", HEADLESS_BACKENDS)
def test_a_fork_after_a_render_names_spawn(backend, tmp_path):
    """Both headless backends hang in a child forked after a render (measured: Mesa's EGL
    and OSMesa): the guard raises instead. Runs for each backend whose library is installed
    (OSMesa: `apt-get install libosmesa6`)."""
    library = {"egl": "EGL", "osmesa": "OSMesa"}[backend]
    if ctypes.util.find_library(library) is None:
        pytest.skip(f"{library} is not installed")
    env = {key: value for key, value in os.environ.items() if key != "PYOPENGL_PLATFORM"}
    code = (
        "import multiprocessing as mp\n"
        "make().reset(seed=0)  # the parent renders\n"
        'child = mp.get_context("fork").Process(target=lambda: make().reset(seed=0))\n'
        "child.start(); child.join(60)\n"
        'print("exit", child.exitcode)'
    )
    out = run(code, tmp_path, env={**env, "MUJOCO_GL": backend})
    assert out.stdout.strip() == "exit 1", out.stderr[-2000:]
    assert 'context="spawn"' in out.stderr and "forked" in out.stderr
