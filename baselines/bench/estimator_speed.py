"""``dije-gym bench estimator-speed``: one estimator step (transport + update), the compiled
kernel beside the numpy reference in the same run, over image sizes and joint counts; and
the label assignment (Algorithm 2). One thread (numba kernels are single-threaded; OpenCV
pinned to one thread; the process to one core by the CLI)."""

from __future__ import annotations

import time

import cv2
import numpy as np
from tqdm import tqdm

from dije_gym.estimator import TRANSPORTS, DenseJacobianEstimator
from dije_gym.estimator_reference import reference_step_for
from dije_gym.self_recognition import SelfRecognizer

SIZES = ((160, 120), (320, 240), (640, 480))
JOINTS = (3, 4, 7, 14)


def _inputs(rng, height, width, nj):
    """A Jacobian of smooth limbs, p of a learning estimator, flow J dq plus noise."""
    coarse = rng.normal(0, 1, (height // 16 + 1, width // 16 + 1, 2 * nj)).astype(np.float32)
    smooth = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    J = 200 * smooth.reshape(height, width, 2, nj)
    p = rng.uniform(10, 1e4, (height, width, nj)).astype(np.float32)
    dq = rng.normal(0, 0.01, nj).astype(np.float32)
    flow = (J @ dq + rng.normal(0, 0.3, (height, width, 2))).astype(np.float32)
    return J, p, flow, dq


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * float(np.median(times))


def _setup(
    rng, width: int, height: int, nj: int, transport: str, label: str | None = None, **options
) -> dict:
    """One configuration to time; ``options`` are estimator arguments (``label`` names them)."""
    J, p, flow, dq = _inputs(rng, height, width, nj)
    est = DenseJacobianEstimator(height, width, nj, transport=transport, **options)
    if est.P is not None:  # the full covariance: p's variances on its diagonal
        p = p[..., :, None] * np.eye(nj, dtype=np.float32)

    def restore():
        est.J[...] = J
        if est.P is None:
            est.p[...] = p
        else:
            est.P[...] = p

    def fast():
        restore()
        est.step(flow, dq)

    def reference():
        reference_step_for(est, J, p, flow, dq)

    fast()  # compile
    return {
        "row": {
            "transport": transport + (f", {label}" if label else ""),
            "size": f"{width}x{height}",
            "nj": nj,
        },
        "restore": restore,
        "fast": fast,
        "reference": reference,
        "pixel_joints": width * height * nj,
    }


def _time_setups(
    setups: list[dict], repeats: int, reference_repeats: int, runs: int, desc: str
) -> list[dict]:
    """Each setup's step: (restore + step) minus restore, each the median of ``repeats`` in a
    hot loop, and the numpy reference's (the median of ``reference_repeats``); each the best of
    ``runs`` passes over all setups, so that a burst of load on a shared machine during one pass
    does not decide a row, nor favour one side of the ratio."""
    best = [np.inf] * len(setups)
    best_reference = [np.inf] * len(setups)
    for _ in tqdm(range(runs), desc=desc, unit="pass"):
        for k, s in enumerate(setups):
            best[k] = min(best[k], _median_ms(s["fast"], repeats) - _median_ms(s["restore"], repeats))
            best_reference[k] = min(best_reference[k], _median_ms(s["reference"], reference_repeats))
    rows = []
    for fast_ms, ref_ms, s in zip(best, best_reference, setups, strict=True):
        rows.append(
            s["row"]
            | {
                "fast_ms": fast_ms,
                "reference_ms": ref_ms,
                "speedup": ref_ms / fast_ms,
                "ns_per_pixel_joint": 1e6 * fast_ms / s["pixel_joints"],
            }
        )
    return rows


def bench_estimator_speed(
    transport: str = "hybrid", repeats: int = 30, reference_repeats: int = 3, runs: int = 3
) -> list[dict]:
    """Rows over ``SIZES`` x ``JOINTS``: compiled step ms (state restore excluded), reference ms."""
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    setups = [_setup(rng, w, h, nj, transport) for w, h in SIZES for nj in JOINTS]
    return _time_setups(setups, repeats, reference_repeats, runs, f"estimator step ({transport})")


# Non-default estimator options worth their cost: (transport, label, options).
VARIANTS = (
    ("fixed_point", "3 iterations", {"fixed_point_iterations": 3}),
    ("hybrid", "p left in place", {"transport_p": False}),
    ("hybrid", "full covariance", {"covariance": "full"}),
)


def bench_transports(repeats: int = 30, reference_repeats: int = 3, runs: int = 3) -> list[dict]:
    """One row per transport mode at 320x240, Nj = 4 (the reference configuration of docs/performance.md),
    then the ``VARIANTS``."""
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    modes = [(t, None, {}) for t in TRANSPORTS] + list(VARIANTS)
    setups = [_setup(rng, 320, 240, 4, t, label, **options) for t, label, options in modes]
    return _time_setups(setups, repeats, reference_repeats, runs, "transports at 320x240")


def bench_assignment(repeats: int = 30) -> dict:
    """Algorithm 2 at 320x240, Nj = 4, five centres."""
    rng = np.random.default_rng(0)
    J, *_ = _inputs(rng, 240, 320, 4)
    evidence = rng.uniform(-10, 10, J.shape[:2]).astype(np.float32)
    rec = SelfRecognizer(seed=0)
    rec.cluster(J, evidence)
    rec.assign(J, evidence)
    return {
        "assign_ms": _median_ms(lambda: rec.assign(J, evidence), repeats),
        "cluster_ms": _median_ms(lambda: rec.cluster(J, evidence), 5),
    }


def format_transports(rows: list[dict]) -> str:
    lines = [
        "| transport (320x240, Nj = 4) | DIJE step ms | numpy reference ms | speed-up |",
        "|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['transport']} | {r['fast_ms']:.2f} | {r['reference_ms']:.0f} | {r['speedup']:.0f}x |"
        )
    return "\n".join(lines)


def format_rows(rows: list[dict], assignment: dict) -> str:
    lines = [
        "| image | Nj | DIJE step ms | numpy reference ms | speed-up | ns / (pixel joint) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['size']} | {r['nj']} | {r['fast_ms']:.2f} | {r['reference_ms']:.0f} | "
            f"{r['speedup']:.0f}x | {r['ns_per_pixel_joint']:.1f} |"
        )
    lines.append("")
    lines.append(
        f"Algorithm 2 (label assignment, 320x240, Nj = 4, 5 centres): {assignment['assign_ms']:.2f} ms; "
        f"Algorithm 1 (k-means on 20,000 sampled pixels): {assignment['cluster_ms']:.1f} ms"
    )
    return "\n".join(lines)
