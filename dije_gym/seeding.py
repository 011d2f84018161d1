"""Seeds for the generators of the parts around an env (k-means, a controller's exploration),
taken from the env's own ``np_random`` so that one env seed reproduces a whole episode, and the
generator's whole state (its bits and its SeedSequence) for copies of an env."""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np


def child_seed(np_random: np.random.Generator) -> int:
    """A new seed from ``np_random``'s SeedSequence, without drawing from its stream: the env's
    own random draws stay what they would be without the caller. Each call spawns the next
    child, so two callers get different seeds, in a fixed order after the same reset."""
    seed_seq = getattr(np_random.bit_generator, "seed_seq", None)
    if seed_seq is None:  # a generator not built from a SeedSequence: draw instead
        return int(np_random.integers(2**32))
    return int(seed_seq.spawn(1)[0].generate_state(1)[0])


def state_seed(np_random: np.random.Generator, purpose: str) -> int:
    """A seed read off ``np_random``'s current state (and ``purpose``, so that two users of one
    state get different seeds), without drawing from it or spawning: the same after the same
    ``env.reset(seed=...)`` however often the caller was built or reset since."""
    state = repr(sorted(np_random.bit_generator.state.items())) + purpose
    return int.from_bytes(hashlib.sha256(state.encode()).digest()[:8], "little")


def policy_rng(env, seed: int | None, purpose: str = "policy") -> np.random.Generator:
    """A controller's generator: from ``seed`` when given, else from the env's generator as it
    is now (``state_seed``): a policy reset after the same ``env.reset(seed=...)`` explores the
    same way, whether it is a new policy or the last episode's."""
    return np.random.default_rng(state_seed(env.unwrapped.np_random, purpose) if seed is None else seed)


def generator_state(np_random: np.random.Generator) -> dict[str, Any]:
    """``np_random``'s stream position and its SeedSequence (with how many children it has
    spawned: ``child_seed`` goes on from there), for ``restore_generator``."""
    seq = getattr(np_random.bit_generator, "seed_seq", None)
    if not isinstance(seq, np.random.SeedSequence):
        return {"bits": np_random.bit_generator.state, "seed_seq": None}
    fields = {
        "entropy": seq.entropy,
        "spawn_key": seq.spawn_key,
        "pool_size": seq.pool_size,
        "n_children_spawned": seq.n_children_spawned,
    }
    return {"bits": np_random.bit_generator.state, "seed_seq": fields}


def restore_generator(np_random: np.random.Generator, state: dict[str, Any]) -> np.random.Generator:
    """A generator of ``np_random``'s kind in ``generator_state``'s state (``np_random`` itself,
    its bits set, where the state has no SeedSequence)."""
    bit_generator = np_random.bit_generator
    if state["seed_seq"] is not None:
        bit_generator = type(bit_generator)(np.random.SeedSequence(**state["seed_seq"]))
    bit_generator.state = state["bits"]
    return np.random.Generator(bit_generator)
