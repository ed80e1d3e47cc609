# PPO hyperparameters for the RVAS environments, in rl-baselines3-zoo's format (keyed by env id).
# rvas-train reads this file (its vector envs: n_envs sub-environments split over --num-processes
# worker processes); `python -m rl_zoo3.train --algo ppo --env <id> --gym-packages rvas_gym
# --conf-file rvas_gym/agents/hyperparams/ppo.yml` trains from it too.
#
# Sizing for a 2-core machine: 32 envs (two worker processes of 16 vehicles: a vector env costs less
# per vehicle at 16 than at 8, and the policy's per-step work is shared by more steps) x 64 steps =
# 2,048 steps a rollout; 5 epochs of 512-sample minibatches (20 gradient steps) per rollout keep the
# update near 5% of the wall time (rvas-benchmark --suite train: 534 steps/s against 443 with 16 envs).
# Actions are normalised motor commands in [-1, 1]: log_std_init -1 starts the policy's noise at
# 0.37 rather than 1 (full-scale random torque commands spin the wheels on every step).
default: &default
  n_envs: 32
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_steps: 64
  batch_size: 512
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[128, 128], vf=[128, 128]))"

RVAS-v0:
  <<: *default

RVAS-Traction-v0:
  <<: *default

RVAS-SkidSteer-v0:
  <<: *default
