"""Benchmark sweeps (``bench.jobs.run_jobs``): each job's result is written once as it finishes,
a rerun resumes the finished jobs instead of running them again, and the same sweep runs on a
local Ray instance. The sweeps run in a subprocess with a timeout, so a hung pool fails the
test."""

import json
import os
import subprocess
import sys
import textwrap
import uuid
from pathlib import Path

import pytest

from dije_gym.baselines.bench.jobs import job_key, run_jobs
from dije_gym.baselines.cli import main

TESTS = Path(__file__).resolve().parent


def square_job(x: int, calls: str) -> dict:
    """A cheap job that leaves a mark in the folder ``calls`` each time it runs (the tests count
    the runs) and raises for a negative ``x``; it reports the OpenGL backend it was given."""
    Path(calls, f"{x}_{uuid.uuid4().hex}").touch()
    if x < 0:
        raise ValueError(f"negative x {x}")
    return {"x": x, "square": x * x, "pair": (x, -x), "gl": os.environ.get("MUJOCO_GL")}


def runs_of(calls: Path) -> list[int]:
    return sorted(int(mark.name.split("_")[0]) for mark in calls.iterdir())


def sweep(
    code: str, tmp_path: Path, timeout: float = 120, env: dict[str, str | None] | None = None
) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter that imports this module's job (workers import it by
    its module name, so the tests folder goes on their path too); ``env``: variables to set,
    None to unset."""
    prelude = (
        "import json, os, sys\n"
        "from test_sweeps import square_job\n"
        "from dije_gym.baselines.bench.jobs import run_jobs\n"
    )
    script = tmp_path / "sweep.py"
    script.write_text(
        prelude + 'if __name__ == "__main__":\n' + textwrap.indent(textwrap.dedent(code), "    ")
    )
    variables = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    variables.update(env or {})
    variables = {name: value for name, value in variables.items() if value is not None}
    out = subprocess.run(
        [sys.executable, str(script)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=tmp_path,
        env=variables,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return out


def test_the_key_is_stable_and_covers_the_files_a_job_names(tmp_path):
    tool = tmp_path / "tool.xml"
    tool.write_text("<a/>")
    key = job_key(square_job, {"x": 1, "calls": str(tool)})
    assert key == job_key(square_job, {"calls": str(tool), "x": 1}) and len(key) == 16
    assert key != job_key(square_job, {"x": 2, "calls": str(tool)})
    assert key != job_key(runs_of, {"x": 1, "calls": str(tool)})
    tool.write_text("<b/>")  # a retrained model, a rewritten tool: the job is another
    assert key != job_key(square_job, {"x": 1, "calls": str(tool)})


def test_the_key_covers_a_user_motion_module_in_the_folder_it_runs_from(tmp_path, monkeypatch):
    """``bench estimator --motions mymotion:factory`` from the module's folder: found without
    PYTHONPATH, and an edit to the module is another job."""
    from dije_gym.baselines.controllers.motions import resolve_motion

    monkeypatch.setattr(sys, "path", list(sys.path))  # resolving adds the folder: undone after
    monkeypatch.chdir(tmp_path)
    module = tmp_path / "user_motion_s33.py"
    module.write_text("def factory(env, seed=None):\n    return 1\n")
    assert resolve_motion("user_motion_s33:factory")(None) == 1
    key = job_key(square_job, {"x": 1, "motion": "user_motion_s33:factory"})
    module.write_text("def factory(env, seed=None):\n    return 2\n")
    assert job_key(square_job, {"x": 1, "motion": "user_motion_s33:factory"}) != key


def test_the_key_covers_the_package_code(monkeypatch):
    import dije_gym.baselines.bench.jobs as jobs

    key = job_key(square_job, {"x": 1})
    assert len(jobs.code_fingerprint()) == 64
    monkeypatch.setattr(jobs, "code_fingerprint", lambda: "0" * 64)  # another version of the code
    assert job_key(square_job, {"x": 1}) != key


def test_a_sweep_resumes_its_finished_jobs(tmp_path):
    calls, out = tmp_path / "calls", tmp_path / "out"
    calls.mkdir()
    jobs = [{"x": x, "calls": str(calls)} for x in (2, 3)]
    code = f"""
        jobs = {jobs!r}
        first = run_jobs(square_job, jobs, 2, {str(out)!r}, "first")
        records = sorted(os.listdir({str(out / "jobs")!r}))
        assert len(records) == 2, records
        os.remove(os.path.join({str(out / "jobs")!r}, records[0]))  # as if it died before that job
        again = run_jobs(square_job, jobs, 2, {str(out)!r}, "again")
        grown = run_jobs(square_job, jobs + [{{"x": 4, "calls": {str(calls)!r}}}], 2, {str(out)!r}, "grown")
        print(json.dumps([first, again, grown]))
    """
    result = sweep(code, tmp_path)
    first, again, grown = json.loads(result.stdout.splitlines()[-1])
    expected = [{"x": x, "square": x * x, "pair": [x, -x], "gl": os.environ.get("MUJOCO_GL")} for x in (2, 3)]
    assert first == again == expected and grown == [*expected, grown[2]] and grown[2]["square"] == 16
    assert json.loads((out / "results.json").read_text()) == grown
    assert len(runs_of(calls)) == 4  # 2 + the deleted one + the new one, nothing twice more
    assert "again: resumed 1 of 2 jobs" in result.stderr and "grown: resumed 2 of 3 jobs" in result.stderr
    assert not [p for p in (out / "jobs").iterdir() if p.suffix != ".json"]  # no temporary left


def test_a_failing_job_keeps_the_others_and_the_rerun_resumes_them(tmp_path):
    calls, out = tmp_path / "calls", tmp_path / "out"
    calls.mkdir()
    jobs = [{"x": x, "calls": str(calls)} for x in (5, -1)]
    with pytest.raises(ValueError, match="negative x -1"):
        run_jobs(square_job, jobs, 1, out, "failing")  # in-process: the pool is spawned
    assert runs_of(calls) == [-1, 5] and len(list((out / "jobs").iterdir())) == 1
    assert not (out / "results.json").exists()
    with pytest.raises(ValueError):
        run_jobs(square_job, jobs, 1, out, "failing")
    assert runs_of(calls) == [-1, -1, 5]  # the finished job was not run again


def test_a_two_job_sweep_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray")
    calls, out = tmp_path / "calls", tmp_path / "out"
    calls.mkdir()
    jobs = [{"x": x, "calls": str(calls)} for x in (2, 3)]
    code = f"""
        import ray
        jobs = {jobs!r}
        # No cluster runs: auto starts a local instance for the sweep, and stops it after
        started = run_jobs(square_job, jobs, 2, {str(out / "started")!r}, "started", ray="auto")
        assert not ray.is_initialized()
        ray.init(num_cpus=2, include_dashboard=False)
        # Set after the instance started, so its workers see it only through the runtime_env
        os.environ["MUJOCO_GL"] = "osmesa-from-the-driver"
        try:
            local = run_jobs(square_job, jobs, 2, {str(out / "local")!r}, "local")
            on_ray = run_jobs(square_job, jobs, 2, {str(out / "ray")!r}, "ray", ray="auto")
            resumed = run_jobs(square_job, jobs, 2, {str(out / "ray")!r}, "resumed", ray="auto")
        finally:
            ray.shutdown()
        print(json.dumps([started, local, on_ray, resumed]))
    """
    result = sweep(code, tmp_path, env={"RAY_ADDRESS": None})
    started, local, on_ray, resumed = json.loads(result.stdout.splitlines()[-1])
    assert on_ray == local == resumed and [r["square"] for r in on_ray] == [4, 9]
    assert {r["gl"] for r in on_ray} == {"osmesa-from-the-driver"}
    assert [r["square"] for r in started] == [4, 9]
    assert runs_of(calls) == [2, 2, 2, 3, 3, 3]  # on the started Ray, locally, on Ray, not resumed
    assert "2 to run on Ray (2 CPUs)" in result.stderr and "resumed: resumed 2 of 2 jobs" in result.stderr


def test_a_missing_ray_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # what `import` does when it is absent
    with pytest.raises(ImportError, match=r'pip install "dije_gym\[ray\]"'):
        run_jobs(square_job, [{"x": 1, "calls": str(tmp_path)}], 1, tmp_path / "out", "t", ray="auto")
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "servo", "--ray", "auto", "--out", "servo"]) == 2
    err = capsys.readouterr().err
    assert err == 'dije-gym: error: --ray needs the Ray extra: pip install "dije_gym[ray]"\n'
    assert not (tmp_path / "servo").exists()


@pytest.mark.parametrize("address", ["", "head", "head:port", "ray://:10001"])
def test_a_bad_ray_address_is_refused(address, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "estimator", "--ray", address]) == 2
    assert "must be auto or a Ray cluster's HOST:PORT" in capsys.readouterr().err


def test_good_ray_addresses_parse():
    from dije_gym.baselines.cli import _ray_address

    for address in ("auto", "10.0.0.1:6379", "head.local:6379", "ray://head:10001"):
        assert _ray_address(address) == address


def test_the_servo_bench_runs_on_ray_from_the_command_line_and_resumes(tmp_path):
    """``dije-gym bench servo --ray auto`` end to end: the jobs run on a local Ray instance, a
    second run resumes them all, and the results are those of the local pool."""
    pytest.importorskip("ray")
    bench = [
        sys.executable,
        "-m",
        "dije_gym",
        "bench",
        "servo",
        "--tasks",
        "reach",
        "--controllers",
        "oracle",
    ]
    bench += ["--distractors", "none", "--seeds", "2", "--frames", "20", "--no-video"]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}  # no cluster: a local instance

    def run(*extra: str) -> subprocess.CompletedProcess:
        out = subprocess.run(
            [*bench, *extra], capture_output=True, text=True, timeout=240, cwd=tmp_path, env=env
        )
        assert out.returncode == 0, out.stderr[-3000:]
        return out

    first = run("--ray", "auto", "--out", "on_ray")
    again = run("--ray", "auto", "--out", "on_ray")
    run("--out", "local")
    assert "2 to run on Ray" in first.stderr and "resumed 2 of 2 jobs" in again.stderr
    results = [json.loads((tmp_path / name / "results.json").read_text()) for name in ("on_ray", "local")]
    assert len(results[0]) == 2 and results[0] == results[1]
