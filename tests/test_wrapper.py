"""DIJEWrapper: keys, spaces, determinism, estimator lifetime, the tracker inside it."""

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dije_gym
from dije_gym.baselines import MotorBabbling
from dije_gym.tracking import sample


@pytest.fixture
def make_wrapped():
    envs = []

    def make(wrapper_kwargs=None, **env_kwargs):
        env = dije_gym.DIJEWrapper(gym.make("DIJE/Reach-v0", **env_kwargs), **(wrapper_kwargs or {}))
        envs.append(env)
        return env

    yield make
    for env in envs:
        env.close()


def _babble(env, seed, steps, **kwargs):
    obs, info = env.reset(seed=seed)
    policy = MotorBabbling(env, seed=seed, **kwargs)
    out = [(obs, info)]
    for _ in range(steps):
        obs, _, _, _, info = env.step(policy.act(obs))
        out.append((obs, info))
    return out


def test_keys_dtypes_and_shapes(make_wrapped):
    env = make_wrapped({"stride": 8, "include_flow": True}, distractor="walk")
    for obs, _ in _babble(env, 0, 5):
        assert env.observation_space.contains(obs)
        assert obs["dense_jacobian"].shape == (30, 40, 2, 4) and obs["dense_jacobian"].dtype == np.float32
        assert obs["self_label"].shape == (240, 320) and obs["self_label"].dtype == np.uint8
        assert obs["p_self_est"].shape == (2,) and obs["J_self"].shape == (2, 4)
        assert obs["J_self_var"].shape == (4,) and obs["flow"].shape == (240, 320, 2)
    # the strided J is the estimator's J at every 8th pixel; J_self is J at the tracked point
    np.testing.assert_array_equal(obs["dense_jacobian"], env.estimator.J[::8, ::8])
    np.testing.assert_allclose(obs["J_self"], sample(env.estimator.J, env.tracker.point), rtol=1e-6)
    assert np.abs(obs["dense_jacobian"]).max() > 1.0  # it learnt something from 5 frames


def test_without_the_dense_keys_the_rest_is_the_same(make_wrapped):
    lean = _babble(make_wrapped({"include_dense": False}, distractor="walk"), 3, 8)
    full = _babble(make_wrapped(distractor="walk"), 3, 8)
    assert not {"dense_jacobian", "self_label"} & set(lean[-1][0])
    for (a, _), (b, _) in zip(lean, full, strict=True):
        assert set(b) - set(a) == {"dense_jacobian", "self_label"}
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])


class _Keeps(gym.Wrapper):
    """The inner env's last observation, to compare the wrapper's with."""

    def step(self, action):
        out = self.env.step(action)
        self.last = out[0]
        return out


@pytest.mark.parametrize("wrapper_kwargs", [{}, {"include_dense": False}])
def test_a_step_copies_no_array_of_the_tasks_observation(wrapper_kwargs):
    """The wrapped observation holds the task's arrays themselves (the image is copied once a
    step, by the task), and its own keys are fresh arrays that share no memory with the
    estimator's state (an agent that keeps one must not see it change)."""
    inner = _Keeps(gym.make("DIJE/Reach-v0"))
    env = dije_gym.DIJEWrapper(inner, **wrapper_kwargs)
    env.reset(seed=0)
    obs = env.step(env.action_space.sample())[0]
    for key, value in inner.last.items():
        assert obs[key] is value, key
    est = env.estimator
    for key in set(obs) - set(inner.last):
        for state in (est.J, est.p, est.evidence, env.tracker.point):
            assert not np.shares_memory(obs[key], state), key
    env.close()


def test_the_label_is_made_only_where_asked_for_and_is_the_observed_one(make_wrapped):
    """Without the dense keys Algorithm 2 runs only on frames whose label something asks for
    (``self_label``; the tracker for some new keys), and the label it then gives is the one
    the env with the dense keys observes, motion gate and all."""
    lean = make_wrapped({"include_dense": False}, distractor="walk")
    calls = []
    assign = lean.recognizer.assign
    lean.recognizer.assign = lambda *args: calls.append(1) or assign(*args)
    full = make_wrapped(distractor="walk")
    obs = [env.reset(seed=4)[0] for env in (lean, full)]
    policies = [MotorBabbling(env, seed=4) for env in (lean, full)]
    steps = 40
    for k in range(steps):
        obs = [env.step(p.act(o))[0] for env, p, o in zip((lean, full), policies, obs, strict=True)]
        if k % 10 == 9:  # asked for: the observed label of that frame
            np.testing.assert_array_equal(lean.self_label, obs[1]["self_label"])
    assert obs[1]["self_label"].any()
    assert len(calls) < steps // 2, len(calls)  # the frames asked for, and a few new keys


def test_gymnasium_check_env_passes_on_the_wrapped_env(make_wrapped):
    env = make_wrapped({"stride": 4}, distractor="walk")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version.*")  # on purpose
        check_env(env, skip_render_check=True)


def test_same_seed_same_bits(make_wrapped):
    a = _babble(make_wrapped(distractor="walk"), 4, 20)
    b = _babble(make_wrapped(distractor="walk"), 4, 20)
    for (oa, _), (ob, _) in zip(a, b, strict=True):
        for key in ("dense_jacobian", "self_label", "p_self_est", "J_self", "J_self_var", "image"):
            np.testing.assert_array_equal(oa[key], ob[key])


def test_the_wrapped_env_draws_the_same_targets_as_the_bare_env(make_wrapped, make_reach):
    wrapped = _babble(make_wrapped(retarget_every=5), 1, 12)
    bare = make_reach(retarget_every=5)
    obs, _ = bare.reset(seed=1)
    policy = MotorBabbling(bare, seed=1)
    targets = [obs["target"]]
    for _ in range(12):
        obs, *_ = bare.step(policy.act(obs))
        targets.append(obs["target"])
    for (o, _), t in zip(wrapped, targets, strict=True):
        np.testing.assert_array_equal(o["target"], t)


def test_reset_clears_the_estimator_unless_asked_to_keep_it(make_wrapped):
    env = make_wrapped()
    _babble(env, 0, 10)
    learnt = env.estimator.J.copy()
    assert np.abs(learnt).max() > 1.0
    obs, _ = env.reset(seed=1, options={"keep_estimate": True})
    np.testing.assert_array_equal(env.estimator.J, learnt)
    np.testing.assert_array_equal(obs["p_self_est"], obs["self_point"])
    obs, _ = env.reset(seed=1)
    assert not env.estimator.J.any() and not obs["J_self"].any()
    keeper = make_wrapped({"keep_estimate": True})
    _babble(keeper, 0, 5)
    kept = keeper.estimator.J.copy()
    keeper.reset(seed=2)
    np.testing.assert_array_equal(keeper.estimator.J, kept)


@pytest.mark.parametrize("distractor", ["none", "walk"])
def test_tracked_point_follows_the_true_self_point_with_exact_flow(make_wrapped, distractor):
    env = make_wrapped({"flow": "gt"}, distractor=distractor)
    frames = _babble(env, 2, 100, spread=0.15, speed=0.3)
    errors = [np.linalg.norm(obs["p_self_est"] - info["p_self"]) for obs, info in frames]
    moved = np.linalg.norm(frames[-1][1]["p_self"] - frames[0][1]["p_self"])
    path = sum(
        np.linalg.norm(b[1]["p_self"] - a[1]["p_self"]) for a, b in zip(frames[:-1], frames[1:], strict=True)
    )
    assert path > 100  # the point travelled: this is tracking, not standing still
    assert np.median(errors) < 2.0 and max(errors) < 5.0, (np.median(errors), max(errors), moved)


def test_redefinition_restarts_the_tracker_at_the_new_point(make_wrapped):
    env = make_wrapped({"flow": "gt"}, redefine_self_at=6)
    frames = _babble(env, 0, 8, spread=0.15, speed=0.3)
    obs, info = frames[6]
    assert info["self_site"] == "l_elbow"
    np.testing.assert_array_equal(obs["p_self_est"], obs["self_point"])
    assert np.linalg.norm(frames[8][0]["p_self_est"] - frames[8][1]["p_self"]) < 1.0


def test_self_label_is_algorithm_2_without_the_gate_and_a_subset_with_it(make_wrapped):
    labels = {}
    for gate in (False, True):
        env = make_wrapped({"flow": "gt", "motion_gate": gate}, distractor="walk")
        run = _babble(env, 3, 40)
        obs = run[-1][0]
        raw = env.recognizer.assign(env.estimator.J, env.estimator.evidence)
        if not gate:
            np.testing.assert_array_equal(obs["self_label"], raw)
        labels[gate] = obs["self_label"]
    assert labels[False].any()
    assert np.all(labels[True] <= labels[False]) and labels[True].sum() < labels[False].sum()


def test_wrapped_env_pickles(make_wrapped):
    env = make_wrapped({"flow": "dis_fast", "stride": 4}, distractor="chair")
    clone = pickle.loads(pickle.dumps(env))
    try:
        a, _ = env.reset(seed=3)
        b, _ = clone.reset(seed=3)
        assert clone.stride == 4 and clone.flow_name == "dis_fast"
        actions = np.random.default_rng(0).uniform(-1, 1, (20, 4)).astype(np.float32)
        for action in actions:  # the pickled pipeline (flow, estimator, labels, tracker) steps alike
            for key in a:
                np.testing.assert_array_equal(a[key], b[key], err_msg=key)
            a, b = env.step(action)[0], clone.step(action)[0]
    finally:
        clone.close()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"flow": "lucas"}, "unknown flow backend 'lucas'; valid: 'gt', farneback"),
        ({"transport": "teleport"}, "unknown transport"),
        ({"stride": 0}, "stride must be"),
        ({"estimator_kwargs": {"q": -1.0}}, "q must be"),
        ({"estimator_kwargs": {"qq": 1.0}}, "bad estimator_kwargs"),
        ({"tracker_kwargs": {"gate": 0}}, "gate must be"),
        ({"recognizer_kwargs": {"n_clusters": 1}}, "n_clusters"),
        ({"gate_kwargs": {"ratio": 0.0}}, "ratio must be"),
        ({"gate_kwargs": {"thresh": 1.0}}, "bad gate_kwargs"),
        ({"flow_kwargs": {"still": True}}, "bad flow_kwargs"),
        ({"flow_kwargs": {"scale": 2}}, "bad flow_kwargs"),
        ({"scale": 3}, "scale must divide the 320x240 image"),
        ({"scale": 2, "stride": 3}, "multiple of scale"),
        ({"estimator_kwargs": {"q": -1.0}, "scale": 2}, "q must be"),
        ({"include_dense": "no"}, "include_dense must be True or False"),
        ({"motion_gate": "off"}, "motion_gate must be True or False"),
    ],
)
def test_bad_configuration_raises(make_reach, kwargs, match):
    with pytest.raises(ValueError, match=match):
        dije_gym.DIJEWrapper(make_reach(), **kwargs)


def test_an_image_too_small_for_the_grid_says_so(make_reach):
    with pytest.raises(
        ValueError, match="16x12 image is too small for the DIJE pipeline: it needs at least 16 px"
    ):
        dije_gym.DIJEWrapper(make_reach(width=16, height=12))


def test_bad_reset_options_name_the_wrappers_and_change_nothing(make_reach):
    env = dije_gym.DIJEWrapper(make_reach(), flow="dis_changed", scale=2)
    env.reset(seed=0)
    env.step(np.ones(4, np.float32))
    frame, J = env.unwrapped.frame, env.estimator.J.copy()
    with pytest.raises(
        ValueError, match=r"unknown reset options \['foo'\]; valid options: \['keep_estimate', 'target'\]"
    ):
        env.reset(options={"foo": 1})
    with pytest.raises(ValueError, match=r"options\['keep_estimate'\] must be True or False"):
        env.reset(options={"keep_estimate": "no"})
    assert env.unwrapped.frame == frame
    np.testing.assert_array_equal(env.estimator.J, J)


def test_the_raw_flow_is_kept_on_request(make_wrapped):
    """flow_kwargs reach the flow backend: without the still test, more of the static
    background carries DIS's spread of the arm's motion."""
    moving = {}
    for still in (True, False):
        env = make_wrapped({"include_flow": True, "flow_kwargs": {"still_test": still}})
        obs, _ = env.reset(seed=0)
        action = np.zeros(env.action_space.shape, np.float32)
        action[0], action[3] = 1.0, -1.0
        for _ in range(8):
            obs, *_ = env.step(action)
        gt = env.unwrapped.ground_truth()
        static = (gt.labels != dije_gym.LABEL_ROBOT) & (np.linalg.norm(gt.flow, axis=-1) < 0.1)
        moving[still] = int((np.linalg.norm(obs["flow"][static], axis=-1) > 0.5).sum())
    assert moving[True] < 0.5 * moving[False], moving


class _Recording:
    """A flow backend that keeps the prediction each call was given."""

    def __init__(self, backend):
        self.backend, self.uses_prediction, self.given = backend, backend.uses_prediction, []

    def __call__(self, previous, current, predicted=None):
        self.given.append(predicted)
        return self.backend(previous, current, predicted)

    @property
    def unrefuted(self):
        return self.backend.unrefuted


@pytest.mark.parametrize(("guided", "refute_box"), [(False, 0), (True, 0), (False, 3)])
def test_a_flow_that_uses_the_prediction_gets_the_estimators(make_wrapped, guided, refute_box):
    """The guided flow and the refute test judge the flow against the estimator's predicted
    flow J dq: the wrapper passes it (on its grid) exactly to the backends that use it."""
    env = make_wrapped({"scale": 2, "flow_kwargs": {"guided": guided, "refute_box": refute_box}})
    assert env._flow.uses_prediction == (guided or bool(refute_box))
    env._flow = recording = _Recording(env._flow)
    _babble(env, seed=0, steps=3)
    if recording.uses_prediction:
        assert all(p is not None and p.shape == (120, 160, 2) for p in recording.given)
    else:
        assert recording.given == [None] * 3


@pytest.mark.parametrize("source_test", [True, False])
def test_the_estimator_gets_the_source_tests_mask(make_wrapped, source_test):
    """At the camera's pixels the flow backend's source test is on by default, and each step the
    estimator gets that call's mask (docs/estimator.md#the-wake-behind-a-limb); off, none."""
    env = make_wrapped({"flow_kwargs": {"source_test": source_test}}, width=160, height=120)
    given = []
    step = env.estimator.step
    env.estimator.step = lambda flow, dq, unsourced=None: (
        given.append(unsourced),
        step(flow, dq, unsourced),
    )[1]
    _babble(env, seed=0, steps=3)
    if source_test:
        assert len(given) == 3 and all(m is not None and m.shape == (120, 160) for m in given)
        assert given[-1] is env._flow.unsourced
    else:
        assert given == [None] * 3


def test_the_tracker_gets_the_flow_before_the_refute_test(make_wrapped):
    """The refute test judges the pixels' J (the estimator's input); the tracker judges the
    flow at its point against its own J, so it gets the flow before the refute test."""
    env = make_wrapped({"scale": 2, "flow_kwargs": {"refute_box": 3}})
    given = []
    update = env.tracker.update
    env.tracker.update = lambda flow, *args: (given.append(flow.copy()), update(flow, *args))[1]
    obs, _ = env.reset(seed=0)
    policy, refuted = MotorBabbling(env, seed=0), 0
    for _ in range(40):
        obs, *_ = env.step(policy.act(obs))
        tracked, used = given.pop(), env._flow_now
        assert np.all((tracked == used) | (used == 0))
        refuted += int(np.any((used == 0) & (tracked != 0)))
    assert refuted > 5, refuted


def test_wrapping_an_env_without_the_needed_keys_raises():
    env = gym.make("Pendulum-v1")
    with pytest.raises(ValueError, match="Dict observation space with keys"):
        dije_gym.DIJEWrapper(env)
