"""Seeds for the generators of the parts around an env (k-means, a controller's exploration),
taken from the env's own ``np_random`` so that one env seed reproduces a whole episode."""

from __future__ import annotations

import numpy as np


def child_seed(np_random: np.random.Generator) -> int:
    """A new seed from ``np_random``'s SeedSequence, without drawing from its stream: the env's
    own random draws stay what they would be without the caller. Each call spawns the next
    child, so two callers get different seeds, in a fixed order after the same reset."""
    seed_seq = getattr(np_random.bit_generator, "seed_seq", None)
    if seed_seq is None:  # a generator not built from a SeedSequence: draw instead
        return int(np_random.integers(2**32))
    return int(seed_seq.spawn(1)[0].generate_state(1)[0])


def policy_rng(env, seed: int | None) -> np.random.Generator:
    """A controller's generator: from ``seed`` when given, else from the env's seed."""
    return np.random.default_rng(child_seed(env.unwrapped.np_random) if seed is None else seed)
