"""Running benchmark sweeps: independent, seeded jobs on local worker processes or on Ray, with
a progress bar.

Each job's result is written once, atomically, to ``out_dir/jobs/<key>.json`` the moment it
finishes; a rerun with the same ``out_dir`` loads the finished jobs instead of running them
again, so a sweep that died (or was stopped) resumes where it stopped. The key is a hash of
the episode function's qualified name, the job's keyword arguments and the content of every
file an argument names (a retrained model, a rewritten tool, the module of a user's
``"module:factory"`` motion), and of the package's own code
(``code_fingerprint``), so a changed job, or a job of changed code, runs anew: a benchmark
never mixes results of two versions.
"""

from __future__ import annotations

import functools
import hashlib
import json
import multiprocessing
import os
import sys
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import Any

RAY_EXTRA = 'pip install "dije_gym[ray]"'
# What a Ray worker needs of the driver's environment: the OpenGL backend it chose or was
# given (a worker on another node does not inherit the driver's variables).
RAY_ENV_VARS = ("MUJOCO_GL", "PYOPENGL_PLATFORM")
_RAY: ContextVar[str | None] = ContextVar("ray", default=None)

Outcome = dict | BaseException  # a job's result, or what it raised


@contextmanager
def sweep_backend(ray: str | None) -> Iterator[None]:
    """Inside, ``run_jobs`` runs on Ray (``ray``: ``"auto"`` or a cluster address) unless
    ``ray`` is None (local processes): the ``--ray`` option of the sweeps, which reach
    ``run_jobs`` through the benchmark functions."""
    token = _RAY.set(ray)
    try:
        yield
    finally:
        _RAY.reset(token)


# The installed package's folders (the source layout maps each to its own folder).
CODE_PACKAGES = ("dije_gym", "dije_gym.envs", "dije_gym.assets", "dije_gym.baselines")


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 of every source and asset file of the installed ``dije_gym`` (the ``.py``,
    ``.xml`` and ``.png`` files under ``CODE_PACKAGES``' folders, in path order)."""
    import importlib.util

    digest = hashlib.sha256()
    for name in CODE_PACKAGES:
        for folder in importlib.util.find_spec(name).submodule_search_locations:
            root = Path(folder)
            for path in sorted(root.rglob("*")):
                if path.suffix in (".py", ".xml", ".png") and "__pycache__" not in path.parts:
                    digest.update(str(path.relative_to(root)).encode())
                    digest.update(path.read_bytes())
    return digest.hexdigest()


def job_key(episode: Callable[..., dict], job: dict) -> str:
    """A stable 16-hex-digit key of ``episode(**job)``: JSON of the function's qualified name,
    the sorted arguments, the SHA-256 of each argument that names a file, and the package's
    ``code_fingerprint``."""
    files = {
        name: hashlib.sha256(Path(path).read_bytes()).hexdigest()
        for name, value in sorted(job.items())
        if (path := _named_file(value)) is not None
    }
    key = {"episode": _name(episode), "job": job, "files": files, "code": code_fingerprint()}
    text = json.dumps(key, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _named_file(value: Any) -> str | None:
    """The file a job argument names: a path, or the module file of a user's
    ``"package.module:factory"`` (a motion policy), whose edits must not reuse old results."""
    if not isinstance(value, str | Path) or not str(value):
        return None
    if os.path.isfile(value):
        return str(value)
    module, colon, attr = str(value).partition(":")
    if not colon or not attr or not module.replace(".", "").replace("_", "").isalnum():
        return None
    import importlib.util

    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return None
    origin = getattr(spec, "origin", None)
    return origin if origin and os.path.isfile(origin) else None


def run_jobs(
    episode: Callable[..., dict],
    jobs: list[dict],
    workers: int,
    out_dir: str | Path,
    desc: str,
    ray: str | None = None,
    resume: bool = True,
) -> list[dict]:
    """``episode(**job)`` for every job, in order (``episode`` must be a module-level function
    of an importable module, so that it pickles; its results JSON). Finished jobs in
    ``out_dir/jobs`` are loaded, not rerun, unless ``resume`` is False; the results are also
    written to ``out_dir/results.json``. ``ray``: ``"auto"`` or a Ray address (default: the
    ``sweep_backend`` around the call, else ``workers`` local processes; Ray ignores
    ``workers`` and runs as many jobs at once as its cluster has CPUs). Where jobs fail, every
    other job still runs and is saved, then the first failure is raised."""
    from tqdm import tqdm

    ray = ray or _RAY.get()
    out = Path(out_dir)
    done_dir = out / "jobs"
    done_dir.mkdir(parents=True, exist_ok=True)
    keys = [job_key(episode, job) for job in jobs]
    results = {
        k: r for k in dict.fromkeys(keys) if resume and (r := _load(done_dir / f"{k}.json")) is not None
    }
    todo = {k: job for k, job in zip(keys, jobs, strict=True) if k not in results}
    unique = len(results) + len(todo)
    if results:
        print(f"{desc}: resumed {len(results)} of {unique} jobs finished in {done_dir}", file=sys.stderr)
    failures: list[BaseException] = []
    if todo:
        run = _run_on_ray(episode, todo, ray, desc) if ray else _run_local(episode, todo, workers)
        with tqdm(total=unique, initial=len(results), desc=desc, unit="episode") as bar:
            for key, outcome in run:
                if isinstance(outcome, BaseException):
                    failures.append(outcome)
                else:
                    results[key] = _save(done_dir / f"{key}.json", episode, todo[key], outcome)
                bar.update()
    if failures:
        print(
            f"{desc}: {len(failures)} of {unique} jobs failed; the {len(results)} finished are in "
            f"{done_dir}, a rerun with the same output folder resumes them",
            file=sys.stderr,
        )
        raise failures[0]
    ordered = [results[k] for k in keys]
    _write_atomically(out / "results.json", json.dumps(ordered))
    return ordered


def _name(episode: Callable[..., Any]) -> str:
    return f"{episode.__module__}.{episode.__qualname__}"


def _write_atomically(path: Path, text: str) -> None:
    # A sweep killed mid-write leaves a stray temporary file, never a truncated result.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _save(path: Path, episode: Callable[..., dict], job: dict, result: dict) -> dict:
    """Write the job's record; returns the result as a resumed run will load it (JSON: tuples
    become lists), so that a fresh and a resumed sweep return the same."""
    job = json.loads(json.dumps(job, default=str))  # a Path argument is recorded as its text
    text = json.dumps({"episode": _name(episode), "job": job, "result": result})
    _write_atomically(path, text)
    return json.loads(text)["result"]


def _load(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())["result"]
    except FileNotFoundError:
        return None
    except (ValueError, KeyError):  # not ours or damaged (a disk that lost a write): rerun it
        print(f"ignoring the unreadable job record {path}: the job runs again", file=sys.stderr)
        return None


def _outcome(future: Future) -> Outcome:
    try:
        return future.result()
    except Exception as err:
        return err


def _run_local(
    episode: Callable[..., dict], todo: dict[str, dict], workers: int
) -> Iterator[tuple[str, Outcome]]:
    # Spawned, not forked: a child forked from a parent whose torch (OpenMP) thread pool or
    # GL context is live can deadlock, as bench rl's training workers did in the test suite.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=context) as pool:
        futures = {pool.submit(episode, **job): key for key, job in todo.items()}
        try:
            for future in as_completed(futures):
                yield futures[future], _outcome(future)
        except BaseException:  # stopped (Ctrl-C): wait for the running jobs only
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _ray_outcome(ray: Any, ref: Any) -> Outcome:
    try:
        return ray.get(ref)
    except Exception as err:  # Ray raises it as an instance of the job's own exception type too
        return err


def _run_on_ray(
    episode: Callable[..., dict], todo: dict[str, dict], address: str, desc: str
) -> Iterator[tuple[str, Outcome]]:
    """Connect (or start Ray) and submit every job now, before the progress bar opens; the
    iterator yields them as they finish and shuts down a Ray it started."""
    try:
        import ray
    except ImportError:
        raise ImportError(f"running jobs on Ray needs the Ray extra: {RAY_EXTRA}", name="ray") from None
    started = not ray.is_initialized()
    if started:
        # Ray's own address=None is what "auto" promises: RAY_ADDRESS, else the cluster last
        # started on this machine, else a new local instance (its "auto" fails on a laptop).
        ray.init(address=None if address == "auto" else address)
    try:
        env_vars = {name: os.environ[name] for name in RAY_ENV_VARS if name in os.environ}
        remote = ray.remote(episode).options(num_cpus=1, runtime_env={"env_vars": env_vars})
        refs = {remote.remote(**job): key for key, job in todo.items()}
        cpus = ray.cluster_resources().get("CPU", 0)
        print(f"{desc}: {len(todo)} to run on Ray ({cpus:g} CPUs)", file=sys.stderr)
    except BaseException:
        if started:
            ray.shutdown()
        raise
    return _ray_results(ray, refs, started)


def _ray_results(ray: Any, refs: dict[Any, str], started: bool) -> Iterator[tuple[str, Outcome]]:
    pending = list(refs)
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                yield refs[ref], _ray_outcome(ray, ref)
    except BaseException:  # stopped (Ctrl-C): the cluster should not go on with the rest
        for ref in pending:
            ray.cancel(ref)
        raise
    finally:
        if started:
            ray.shutdown()
