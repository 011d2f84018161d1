"""The generated tool family: seeded, every kind loadable and in view, masses as drawn."""

import gymnasium as gym
import numpy as np
import pytest

import dije_gym  # noqa: F401  (registers the envs)
from dije_gym.baselines.bench.tool_frame import AXIS_COLOURS, draw_frame
from dije_gym.envs.tools import KINDS, generate_tool, tool_family


def test_same_seed_same_tool_and_family_covers_every_kind():
    assert generate_tool(7).xml == generate_tool(7).xml
    assert generate_tool(7).xml != generate_tool(8).xml
    family = tool_family(12)
    assert [t.kind for t in family[:6]] == list(KINDS)
    assert len({t.name for t in family}) == 12
    with pytest.raises(ValueError, match="unknown tool kind 'fork'; valid: stick, L, T, Y, bent, offset"):
        generate_tool(0, kind="fork")
    for call, match in [
        (lambda: tool_family(0), "n must be a positive int number of tools"),
        (lambda: tool_family(2.5), "n must be a positive int"),
        (lambda: tool_family(3, seed=-1), "seed must be a non-negative int seed"),
        (lambda: generate_tool(1.5), "seed must be a non-negative int seed"),
        (lambda: generate_tool(0, hinge="no"), "hinge must be True or False"),
    ]:
        with pytest.raises(ValueError, match=match):
            call()


@pytest.mark.parametrize("kind", KINDS)
def test_each_kind_is_held_with_its_tip_in_view_and_its_drawn_mass(tmp_path, kind):
    spec = generate_tool(3, kind=kind, hinge=kind == "Y")
    env = gym.make("DIJE/Reach-v0", tool=str(spec.write(tmp_path)))
    _, info = env.reset(seed=0)
    u = env.unwrapped
    assert info["self_site"] == "tool_tip" and info["self_in_view"]
    tool_bodies = [b for b in range(u.model.nbody) if u.model.body(b).name.startswith("tool_")]
    assert u.model.body_mass[tool_bodies].sum() == pytest.approx(spec.mass, rel=1e-3)
    assert ("tool_hinge" in [u.model.joint(j).name for j in range(u.model.njnt)]) == (kind == "Y")
    # The tip is the far end: further from the grip than any other point of the rod.
    grip, tip = u.data.site("tool_grip").xpos, u.data.site("tool_tip").xpos
    assert np.linalg.norm(tip - grip) > 0.5 * spec.length
    env.close()


def test_draw_frame_draws_each_axis_in_its_colour():
    image = np.zeros((60, 60, 3), np.uint8)
    ends = [np.array([50.0, 10.0]), np.array([10.0, 50.0]), np.array([50.0, 50.0])]
    frame = draw_frame(image, np.array([10.0, 10.0]), ends)
    for (u, v), colour in zip([(30, 10), (10, 30), (30, 30)], AXIS_COLOURS, strict=True):
        np.testing.assert_array_equal(frame[v, u], colour)


def test_the_fused_j_self_at_a_thin_tip_is_closer_to_the_exact_j_than_the_dense_one(tmp_path):
    """DIS blends a thin stick's tip with the background, so the dense J learnt from its flow is
    off there; the tracker's own J, learnt from the track the appearance anchor holds, is not.
    Over the DIJE servo's exploration and first reach, J_self fused with it must be much nearer
    the simulation's exact J at the tip than the dense J at the same point."""
    from dije_gym import DIJEWrapper
    from dije_gym.baselines.controllers import make_controller

    tool = generate_tool(3, kind="stick").write(tmp_path)
    env = DIJEWrapper(
        gym.make("DIJE/Reach-v0", distractor="walk", tool=str(tool)), tracker_kwargs={"fuse_jacobian": True}
    )
    policy = make_controller("dije", env, 0)
    obs, _ = env.reset(seed=0)
    fused, dense = [], []
    for k in range(1, 91):
        obs, *_ = env.step(policy.act(obs))
        if k >= 40 and k % 5 == 0:
            truth = env.unwrapped.motion_jacobian()
            at_point = env.tracker.field_at(env.estimator.J, env.tracker.point)
            fused.append(np.linalg.norm(obs["J_self"] - truth) / np.linalg.norm(truth))
            dense.append(np.linalg.norm(at_point - truth) / np.linalg.norm(truth))
    env.close()
    # measured: a median relative error of 0.06 against 0.34
    assert np.median(fused) < 0.15 and np.median(fused) < 0.4 * np.median(dense), (fused, dense)
