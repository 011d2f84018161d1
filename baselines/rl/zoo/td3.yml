# RL Zoo hyperparameters for TD3 on the DIJE tasks: the `dije` observation set, and
# baselines/rl/train.py's HYPERPARAMS["td3"] (tests/test_rl_zoo.py keeps them equal); usage
# as in sac.yml.
DIJE/Reach-v0: &dije
  n_timesteps: 20000
  policy: MlpPolicy
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.98
  noise_type: normal
  noise_std: 0.1
  env_wrapper:
    - dije_gym.baselines.rl.wrap_rl_env:
        obs_set: dije
  env_kwargs:
    max_episode_steps: 200
    distractor: walk
    distance_reward_weight: 10.0
DIJE/Rake-v0: *dije
DIJE/Vacuum-v0: *dije
