# SAC hyperparameters for the RVAS environments, in rl-baselines3-zoo's format (keyed by env id).
# SAC takes a gradient step per train_freq environment steps of every env: on 2 cores it is
# update-bound, so it runs few envs in this process (rvas-train --algo sac --num-processes 1).
default: &default
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[256, 256])"

RVAS-v0:
  <<: *default

RVAS-Traction-v0:
  <<: *default

RVAS-SkidSteer-v0:
  <<: *default
