# rl-zoo3 hyperparameters (https://github.com/DLR-RM/rl-baselines3-zoo) of the trained-agent
# matrix (docs/agents.md), e.g.
#   python -m rl_zoo3.train --algo ppo --env RadarEgo/highway-fast-v0 \
#     --gym-packages radar_ego_env --conf-file <this file> --seed 1
# `radar-ego train` runs the same task and hyperparameters (docs/agents.md gives the command).
# The task is issue 19's: lane keeping through lane-camera dropouts in gusty crosswind
# (DrivingConditions lane-dropout), odometry mode (the ego row's pose dead-reckoned from the
# radar: no true pose or motion recoverable from the observation), the default radars.
# Lane keeping alone: steering only, the speed held (as racetrack-v0), no other vehicles
# (avoiding traffic at a held speed is not the radar's business), steering within
# +-0.05 rad (6.2 m/s^2 at 25 m/s in the kinematic bicycle: about a tyre's grip on wet
# asphalt, twice ISO 11270's 3 m/s^2 lane-keeping limit).
# Reward: racetrack-v0's (lane centring, action, collision, on road) with ISO 11270's
# lateral-jerk limit as a cost (ComfortLaneCentringReward), offroad_terminal in training.
# PPO: 2 envs (DummyVecEnv), a 64x64 network, observations and rewards normalised
# (VecNormalize), exploration noise std 0.135 of the range at the start (log_std_init -2:
# 0.0068 rad, white noise of about ISO 11270's 5 m/s^3 lateral jerk), 96 000 steps.
RadarEgo/highway-fast-v0:
  n_envs: 2
  n_timesteps: !!float 9.6e4
  policy: MlpPolicy
  n_steps: 256
  batch_size: 64
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  normalize: true
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-2.0)"
  env_wrapper:
    - radar_ego_env.evaluation.conditions.DrivingConditions:
        conditions: [lane-dropout]
        dropout_fill: 0.0  # a network cannot take NaN
    - radar_ego_env.evaluation.training.rewards.ComfortLaneCentringReward
  env_kwargs:
    ego_motion:
      mode: odometry
      extra_features: [yaw_rate, vx_body, vy_body, slip_angle]
    config:
      duration: 20
      vehicles_count: 0
      offroad_terminal: true
      policy_frequency: 5
      action:
        type: ContinuousAction
        acceleration_range: [-5.0, 5.0]
        steering_range: [-0.05, 0.05]
        longitudinal: false
        lateral: true
      observation:
        type: Kinematics
        features: [presence, x, y, vx, vy, heading, cos_h, sin_h, lat_off, ang_off]
        absolute: false
        normalize: false
        see_behind: true
        vehicles_count: 8
