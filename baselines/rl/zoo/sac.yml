# RL Zoo hyperparameters for SAC on the DIJE tasks: the `dije` observation set, and
# baselines/rl/train.py's HYPERPARAMS["sac"] (tests/test_rl_zoo.py keeps them equal).
#   python -m rl_zoo3.train --algo sac --env DIJE/Reach-v0 --gym-packages dije_gym \
#     --conf-file "$(python -c 'import dije_gym.baselines.rl as r; print(r.ZOO_CONF["sac"])')"
# Another set: --hyperparams "env_wrapper:[{'dije_gym.baselines.rl.wrap_rl_env': {'obs_set': 'privileged'}}]"
# (and policy:"'MultiInputPolicy'" for dije_maps).
DIJE/Reach-v0: &dije
  n_timesteps: 20000
  policy: MlpPolicy
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.98
  env_wrapper:
    - dije_gym.baselines.rl.wrap_rl_env:
        obs_set: dije
  # make_rl_env's episode, person and reward weight (rl.TASK_KWARGS)
  env_kwargs:
    max_episode_steps: 200
    distractor: walk
    distance_reward_weight: 10.0
DIJE/Rake-v0: *dije
DIJE/Vacuum-v0: *dije
