"""Self-recognition from the dense image Jacobian (the paper's section IV-A), and the
motion-magnitude baseline it argues against.

Algorithm 1 (``SelfRecognizer.cluster``): k-means on the per-pixel J vectors (N_kmeans = 5);
each new centre inherits the evaluation of the nearest previous centre and multiplies it by
0.1 (Consistency - 1) + 1 with Consistency = 1 / sqrt(|dist| / |centre| + 0.1); evaluations
are normalised to sum to 1 ("normalised to 1"); centres above e_thresh = 0.2 are self.
Algorithm 2 (``SelfRecognizer.assign``): every pixel takes its nearest centre; self where
that centre is a self centre.

A cluster of consistently near-zero J (the still background) scores Consistency ~ 0 and
decays run after run; one whose J jumps between runs (external motion, which does not
correlate with dq) scores Consistency ~ 1 when dist ~ |centre|, so it keeps the evaluation it
inherits unless it jumps further: the paper's rule penalises jumps only mildly. And it cannot
tell the arm from a *ghost*: J that background inherited where the arm swept over it, or that
a passing person taught it, stays as steady as the arm's while the joints that would expose it
do not move (smooth motion, a servo holding still). Under any motion but babbling such ghosts
took the self label and the arm lost it (IoU 0.00 from frame 300 on in one servo episode).

So the default evaluation (``evaluation="evidence"``) judges a cluster by its pixels' record:
the estimator's ``evidence``, the motion their J predicted that the flow confirmed, less what
it failed to predict. A cluster is self when more than ``evidence_share`` of its (sampled)
pixels have positive evidence. A ghost's prediction is never confirmed; the arm's is whenever
it moves, and the record stays while it is still. With ``min_evidence`` a pixel is then self
only where its own record is at least that: the band of background beside a limb, whose J DIS's
flow smeared across the limb's edge taught, falls into the limb's cluster with a record the
smear only partly confirmed, and it is the arm's label's largest error once the arm stops; but
a thin tool's pixels, whose flow DIS blends with the background's, have partial records too, so
it is off by default (docs/estimator.md#the-band-beside-a-limb).
``evaluation="consistency"`` is the paper's rule. Algorithm 1 runs every ``kmeans_every``
frames, in the caller's thread by default (deterministic under a seed) or in a background
thread as the paper did (``background=True``: labels then use whichever clustering finished
last).
"""

from __future__ import annotations

import threading

import numpy as np

from dije_gym import _kernels
from dije_gym.validation import check_count, check_number

EVALUATIONS = ("evidence", "consistency")
# Evidence (px^2) at which a pixel's J counts in full in the clustering: a few frames of the
# arm's motion gather it.
EVIDENCE_FULL = 10.0


def evidence_weight(evidence: np.ndarray) -> np.ndarray:
    """The weight of each pixel's J in the clustering: evidence / EVIDENCE_FULL in [0, 1]."""
    return np.clip(np.asarray(evidence, np.float32) / np.float32(EVIDENCE_FULL), 0.0, 1.0)


def kmeans(
    data: np.ndarray, k: int, rng: np.random.Generator, iterations: int = 10, init: np.ndarray | None = None
) -> np.ndarray:
    """Lloyd's k-means of ``data`` (n, d) float32 -> centres (k, d); k-means++ seeding from
    ``rng`` unless ``init`` centres are given (warm start from the previous clustering)."""
    n = len(data)
    if init is not None:
        centres = init.astype(np.float32).copy()
    else:
        centres = np.empty((k, data.shape[1]), np.float32)
        centres[0] = data[rng.integers(n)]
        dist = _squared_distance(data, centres[0])
        for c in range(1, k):
            total = dist.sum()
            pick = rng.integers(n) if total <= 0 else rng.choice(n, p=dist / total)
            centres[c] = data[pick]
            dist = np.minimum(dist, _squared_distance(data, centres[c]))
    _kernels.lloyd(np.ascontiguousarray(data, np.float32), centres, iterations)
    return centres


def _squared_distance(data: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """|data[i] - centre|^2 per row (einsum: a sum over the short last axis is 6x slower)."""
    diff = data - centre
    return np.einsum("ij,ij->i", diff, diff)


def nearest(data: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Index of the nearest centre for each row of ``data`` (scipy.cluster.vq.vq's job)."""
    out = np.empty(len(data), np.int64)
    _kernels.nearest_centre(
        np.ascontiguousarray(data, np.float32), np.ascontiguousarray(centres, np.float32), out
    )
    return out


def _check_jacobian(J, finite: bool = False) -> None:
    """J must be a dense Jacobian (H, W, 2, Nj), and with ``finite`` finite."""
    if np.ndim(J) != 4 or np.shape(J)[2] != 2:
        raise ValueError(f"J must be a dense Jacobian of shape (H, W, 2, Nj), got shape {np.shape(J)}")
    if finite and not np.all(np.isfinite(J)):
        raise ValueError("J must be finite (it holds NaN or inf)")


def update_evaluations(centres: np.ndarray, previous: np.ndarray, evaluations: np.ndarray) -> np.ndarray:
    """Algorithm 1's evaluation step: each centre inherits the evaluation of the closest
    previous centre, times 0.1 (Consistency - 1) + 1 with Consistency = 1 / sqrt(dist /
    |centre| + 0.1); the results are normalised to sum to 1. A zero centre has Consistency
    0: its evaluation decays by 0.9 each run relative to its neighbours'."""
    dists = np.linalg.norm(centres[:, None, :] - previous[None, :, :], axis=2)
    closest = np.argmin(dists, axis=1)
    dist = dists[np.arange(len(centres)), closest]
    norm = np.linalg.norm(centres, axis=1)
    with np.errstate(divide="ignore"):
        consistency = np.where(norm > 0, 1.0 / np.sqrt(dist / np.maximum(norm, 1e-30) + 0.1), 0.0)
    new = evaluations[closest] * (0.1 * (consistency - 1.0) + 1.0)
    total = new.sum()
    return new / total if total > 0 else np.full(len(centres), 1.0 / len(centres))


class SelfRecognizer:
    """Dense binary self-labels from the dense image Jacobian (Algorithms 1 and 2).

    Args:
        n_clusters: N_kmeans (the paper: 5).
        e_thresh: evaluation above which a cluster is self (the paper: 0.2).
        kmeans_every: frames between runs of Algorithm 1.
        sample: pixels sampled for k-means each run (all pixels when larger than the image).
        seed: seed of the k-means generator (the wrapper passes one drawn from the env's).
        background: run Algorithm 1 in a background thread, as the paper did.
        evaluation: how a cluster is judged self: ``"evidence"`` (default) where more than
            ``evidence_share`` of its pixels have positive ``DenseJacobianEstimator.evidence``
            (their J predicted motion that the flow confirmed); ``"consistency"`` the paper's
            Consistency / Eval rule with ``e_thresh``.
        evidence_share: share of a cluster's pixels with positive evidence that makes it self.
        min_evidence: with ``evaluation="evidence"``, the least record (px^2 of confirmed motion
            energy, on the working grid's pixels like the estimator's ``evidence_max``) of a
            self pixel; 0 (default) labels every pixel of a self cluster. 20 (two thirds of the
            default ``evidence_max``) trims the band beside the arm and costs thin tools' labels.
        confirmed_in_full: with ``evaluation="evidence"``, Algorithm 2 weighs every pixel
            with a positive record in full (the clustering still weighs J by the record): a
            pixel the motion confirmed only a little, such as a strip a slowing arm covered
            last, then joins the cluster its J is nearest to, instead of falling towards the
            background's (docs/estimator.md#the-last-strips-a-slowing-arm-covers). Off by
            default.
    """

    def __init__(
        self,
        n_clusters: int = 5,
        e_thresh: float = 0.2,
        kmeans_every: int = 15,
        sample: int = 20000,
        seed: int | None = None,
        background: bool = False,
        evaluation: str = "evidence",
        evidence_share: float = 0.5,
        min_evidence: float = 0.0,
        confirmed_in_full: bool = False,
    ) -> None:
        if check_count("n_clusters", n_clusters, "clusters") < 2:
            raise ValueError(f"n_clusters must be >= 2, got {n_clusters!r}")
        if not 0 < check_number("e_thresh", e_thresh, "evaluation") < 1:
            raise ValueError(f"e_thresh must be below 1, got {e_thresh!r}")
        check_count("kmeans_every", kmeans_every, "frames")
        if check_count("sample", sample, "pixels") < n_clusters:
            raise ValueError(f"sample must be >= n_clusters ({n_clusters}), got {sample!r}")
        self.n_clusters, self.e_thresh = int(n_clusters), float(e_thresh)
        self.kmeans_every, self.sample = int(kmeans_every), int(sample)
        self.background = bool(background)
        if evaluation not in EVALUATIONS:
            raise ValueError(f"unknown evaluation {evaluation!r}; valid: {', '.join(EVALUATIONS)}")
        self.evaluation = evaluation
        if not 0 <= check_number("evidence_share", evidence_share, "share", allow_low=True) < 1:
            raise ValueError(f"evidence_share must be in [0, 1), got {evidence_share!r}")
        self.evidence_share = float(evidence_share)
        self.min_evidence = check_number("min_evidence", min_evidence, "px^2", allow_low=True)
        self.confirmed_in_full = bool(confirmed_in_full)
        self._seed = seed
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self.reset()

    def __getstate__(self) -> dict:
        """Everything but the lock and the background thread (a copy starts with its own)."""
        self.join()
        return {k: v for k, v in vars(self).items() if k not in ("_lock", "_thread")}

    def __setstate__(self, state: dict) -> None:
        vars(self).update(state)
        self._lock = threading.Lock()
        self._thread = None

    def reset(self, seed: int | None = None) -> None:
        """Forget the clusters; ``seed`` replaces the k-means seed given at construction."""
        self.join()
        if seed is not None:
            self._seed = seed
        self.rng = np.random.default_rng(self._seed)
        self.centres: np.ndarray | None = None
        self.evaluations = np.full(self.n_clusters, 1.0 / self.n_clusters)
        self.self_clusters = np.zeros(self.n_clusters, bool)
        self.frames = 0

    # -- Algorithm 1 -----------------------------------------------------------------------
    def cluster(self, J: np.ndarray, evidence: np.ndarray | None = None) -> None:
        """Algorithm 1 on a dense Jacobian (H, W, 2, Nj): new centres and self clusters;
        ``evidence`` (H, W) is needed by ``evaluation="evidence"``."""
        _check_jacobian(J, finite=True)  # before the generator draws: a bad J changes nothing
        data = J.reshape(-1, J.shape[-2] * J.shape[-1]).astype(np.float32, copy=False)
        if self.evaluation == "evidence":
            if evidence is None or evidence.shape != J.shape[:2]:
                raise ValueError(
                    f"evaluation='evidence' needs the estimator's evidence of shape {J.shape[:2]}"
                )
            confirmed = evidence.reshape(-1) > 0
        picked = None
        if len(data) > self.sample:
            picked = self.rng.choice(len(data), self.sample, replace=False)
            data = data[picked]
        if self.evaluation == "evidence":
            # Each pixel's J counts as far as its evidence confirms it: ghosts, whose large J
            # would otherwise take most clusters and leave the arm in one with the background,
            # fall to 0 with the background; the clusters split what the flow confirmed.
            record = evidence.reshape(-1) if picked is None else evidence.reshape(-1)[picked]
            data = data * evidence_weight(record)[:, None]
        centres = kmeans(data, self.n_clusters, self.rng)
        with self._lock:
            previous, evaluations = self.centres, self.evaluations
        if self.evaluation == "evidence":
            members = nearest(data, centres)
            confirmed = confirmed if picked is None else confirmed[picked]
            counts = np.bincount(members, minlength=self.n_clusters)
            hits = np.bincount(members, weights=confirmed, minlength=self.n_clusters)
            new_evals = np.where(counts > 0, hits / np.maximum(counts, 1), 0.0)
            self_clusters = new_evals > self.evidence_share
        else:
            if previous is None:
                new_evals = np.full(self.n_clusters, 1.0 / self.n_clusters)
            else:
                new_evals = update_evaluations(centres, previous, evaluations)
            self_clusters = new_evals > self.e_thresh
        with self._lock:
            self.centres = centres
            self.evaluations = new_evals
            self.self_clusters = self_clusters

    def snapshot(self) -> tuple[np.ndarray | None, np.ndarray, np.ndarray]:
        """(centres, evaluations, self_clusters) of one clustering, even while a background
        run replaces them."""
        with self._lock:
            return self.centres, self.evaluations, self.self_clusters

    # -- Algorithm 2 -----------------------------------------------------------------------
    def clusters(self, J: np.ndarray, evidence: np.ndarray | None = None) -> np.ndarray | None:
        """(H, W) index of every pixel's nearest centre (None before the first clustering);
        ``evidence`` is needed where the clustering used it."""
        _check_jacobian(J)
        centres, _, _ = self.snapshot()
        if centres is None:
            return None
        height, width = J.shape[:2]
        data = np.ascontiguousarray(J.reshape(height * width, -1), np.float32)
        if self.evaluation != "evidence":
            return nearest(data, centres).reshape(height, width)
        if evidence is None or evidence.shape != (height, width):
            raise ValueError(
                f"evaluation='evidence' needs the estimator's evidence of shape {(height, width)}"
            )
        out = np.empty(len(data), np.int64)
        record = np.ascontiguousarray(evidence.reshape(-1), np.float32)
        if self.confirmed_in_full:
            record = np.where(record > 0, np.float32(EVIDENCE_FULL), np.float32(0.0))
        _kernels.nearest_centre_weighted(data, record, np.float32(1.0 / EVIDENCE_FULL), centres, out)
        return out.reshape(height, width)

    def assign(self, J: np.ndarray, evidence: np.ndarray | None = None) -> np.ndarray:
        """Algorithm 2: (H, W) uint8 self label (1 = self) from the latest clustering."""
        _, _, self_clusters = self.snapshot()
        index = self.clusters(J, evidence)
        if index is None:
            return np.zeros(J.shape[:2], np.uint8)
        label = self_clusters[index]
        if self.evaluation == "evidence" and self.min_evidence > 0:
            label &= evidence >= np.float32(self.min_evidence)
        return label.view(np.uint8)

    def update(self, J: np.ndarray, evidence: np.ndarray | None = None) -> np.ndarray:
        """Run Algorithm 1 when due (every ``kmeans_every`` frames), then Algorithm 2."""
        self.advance(J, evidence)
        return self.assign(J, evidence)

    def advance(self, J: np.ndarray, evidence: np.ndarray | None = None) -> None:
        """One frame of ``update`` without Algorithm 2: the clustering when due. ``assign``
        with the same J and evidence then gives ``update``'s label (``DIJEWrapper`` labels
        only frames whose label is asked for)."""
        if self.frames % self.kmeans_every == 0:
            if self.background:
                if self._thread is None or not self._thread.is_alive():
                    _check_jacobian(J, finite=True)  # here, where the caller sees the error
                    args = (J.copy(), None if evidence is None else evidence.copy())
                    self._thread = threading.Thread(target=self.cluster, args=args, daemon=True)
                    self._thread.start()
            else:
                self.cluster(J, evidence)
        self.frames += 1

    def join(self) -> None:
        """Wait for a background clustering to finish."""
        thread = getattr(self, "_thread", None)
        if thread is not None:
            thread.join()
            self._thread = None


class MotionGate:
    """Keeps a self label only where the pixel moves the way its J predicts.

    Algorithm 2 sees only J. A person's pixels whose flow happened to correlate with dq for a
    while carry a J like the arm's and take the arm's cluster: the leak-out that remains with
    the predicted transport. The estimator's innovation u - J_{k|k-1} dq tells them apart:
    on the robot it is a small part of the motion, on anything else about as large as it,
    whether the pixel moves without the arm (the flow u is unexplained) or its J predicts a
    motion J dq that does not happen (a still person with an arm-like J while the arm moves).
    Per pixel, exponential averages (weight ``alpha``, about 1 / alpha frames) of
    |innovation|^2, |u|^2 and |J dq|^2 (= |u - innovation|^2); the motion energy is the larger
    of the last two. Where it is above ``min_motion`` px^2 and the innovation average is above
    ``ratio`` times it, the pixel is not self. Pixels that neither move nor are expected to keep
    the clustering's label. Defaults measured on Reach (docs/estimator_history.md).

    With ``moving_now`` (default) a pixel is judged only while this frame's own energy is above
    ``min_motion`` as well: when the arm stops, the averages take ~1 / alpha ln(energy /
    min_motion) frames (~30) to decay, and they keep rejecting what the last frames of motion
    rejected, so the label lost ~10 % of the arm for a second after each stop
    (docs/estimator.md#when-the-arm-stops). ``moving_now=False`` is the gate before version 0.4.

    Args:
        ratio: largest share of the motion energy the prediction may miss on a self pixel.
        alpha: weight of the newest frame in the averages, in (0, 1].
        min_motion: motion energy, px^2 per frame^2, below which the gate does not judge.
        moving_now: judge only pixels that move (or are predicted to) this frame as well.
    """

    def __init__(
        self, ratio: float = 0.25, alpha: float = 0.2, min_motion: float = 0.05, moving_now: bool = True
    ) -> None:
        self.ratio = check_number("ratio", ratio, "share of the motion energy")
        if not 0 < check_number("alpha", alpha, "weight") <= 1:
            raise ValueError(f"alpha must be in (0, 1], got {alpha!r}")
        self.alpha = float(alpha)
        self.min_motion = check_number("min_motion", min_motion, "px^2", allow_low=True)
        self.moving_now = bool(moving_now)
        self.reset()

    def reset(self) -> None:
        """Forget the averages."""
        self.motion: np.ndarray | None = None
        self.predicted: np.ndarray | None = None
        self.unexplained: np.ndarray | None = None

    def update(self, label: np.ndarray, flow: np.ndarray, innovation: np.ndarray) -> np.ndarray:
        """Fold in one frame's flow and innovation (H, W, 2) px; return ``label`` (H, W)
        with the pixels whose motion J does not explain set to 0."""
        label = np.ascontiguousarray(label)
        return self._fold(label, flow, innovation, label.shape)

    def advance(self, flow: np.ndarray, innovation: np.ndarray) -> np.ndarray:
        """``update`` without a label: fold in the frame and return its verdict, (H, W) uint8,
        1 where a label is kept (``label & advance(...)`` is ``update(label, ...)``)."""
        return self._fold(None, flow, innovation, np.shape(flow)[:2])

    def _fold(self, label: np.ndarray | None, flow, innovation, shape: tuple[int, ...]) -> np.ndarray:
        flow = np.ascontiguousarray(flow, np.float32)
        innovation = np.ascontiguousarray(innovation, np.float32)
        if flow.shape != innovation.shape or flow.shape[:2] != shape or flow.shape[2:] != (2,):
            raise ValueError(
                f"flow {flow.shape} and innovation {innovation.shape} must be (H, W, 2) for a label {shape}"
            )
        first = self.motion is None or self.motion.shape != shape
        if first:
            self.motion, self.predicted, self.unexplained = (np.empty(shape, np.float32) for _ in range(3))
        out = np.empty(shape, np.uint8) if label is None else np.empty_like(label)
        _kernels.motion_gate(
            flow.reshape(-1),
            innovation.reshape(-1),
            None if label is None else label.reshape(-1),
            self.motion.reshape(-1),
            self.predicted.reshape(-1),
            self.unexplained.reshape(-1),
            np.float32(self.alpha),
            np.float32(self.ratio),
            np.float32(self.min_motion),
            first,
            self.moving_now,
            out.reshape(-1),
        )
        return out


def motion_magnitude_label(flow: np.ndarray, threshold: float = 0.5) -> np.ndarray:
    """The baseline family the paper argues against: self where |flow| > ``threshold`` px.

    It cannot tell the robot's motion from anybody else's. A non-finite component counts as 0:
    a pixel with no finite component is not self."""
    magnitude = np.linalg.norm(np.nan_to_num(flow, nan=0.0, posinf=0.0, neginf=0.0), axis=-1)
    return (magnitude > threshold).astype(np.uint8)
