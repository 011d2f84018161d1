# RL Zoo hyperparameters for PPO on the DIJE tasks: the `dije` observation set, and
# baselines/rl/train.py's HYPERPARAMS["ppo"] (tests/test_rl_zoo.py keeps them equal); usage
# as in sac.yml.
DIJE/Reach-v0: &dije
  n_timesteps: 30000
  policy: MlpPolicy
  n_steps: 512
  batch_size: 64
  gae_lambda: 0.95
  gamma: 0.98
  learning_rate: !!float 3e-4
  env_wrapper:
    - dije_gym.baselines.rl.wrap_rl_env:
        obs_set: dije
  env_kwargs:
    max_episode_steps: 200
    distractor: walk
    distance_reward_weight: 10.0
DIJE/Rake-v0: *dije
DIJE/Vacuum-v0: *dije
