# rl-zoo3 hyperparameters (https://github.com/DLR-RM/rl-baselines3-zoo) of the trained-agent
# matrix (docs/agents.md), e.g.
#   python -m rl_zoo3.train --algo ppo --env RadarEgo/highway-fast-v0 \
#     --gym-packages radar_ego_env --conf-file <this file> --seed 1
# `radar-ego train` runs the same task and hyperparameters (docs/agents.md gives the command).
# The task is issue 19's: lane keeping through lane-camera dropouts in gusty crosswind
# (DrivingConditions lane-dropout), continuous steering in the pilot's range (the speed held:
# lane keeping, as racetrack-v0), odometry mode (the ego row's pose dead-reckoned from the
# radar: no true pose or motion recoverable from the observation), the default radars.
# highway-env's racetrack-v0 reward (lane centring, action, collision, on road:
# LaneCentringReward) with offroad_terminal, 3 other vehicles and 20 s episodes to fit a
# 2-core machine: 2 envs (DummyVecEnv), a 64x64 network,
# observations and rewards normalised (VecNormalize), exploration noise std 0.37 at the start
# (log_std_init -1: std 1 in the [-1, 1] action space steers off the road within a second).
RadarEgo/highway-fast-v0:
  n_envs: 2
  n_timesteps: !!float 3e4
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
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-1.0)"
  env_wrapper:
    - radar_ego_env.evaluation.conditions.DrivingConditions:
        conditions: [lane-dropout]
        dropout_fill: 0.0  # a network cannot take NaN
    - radar_ego_env.evaluation.training.rewards.LaneCentringReward
  env_kwargs:
    ego_motion:
      mode: odometry
      extra_features: [yaw_rate, vx_body, vy_body, slip_angle]
    config:
      duration: 20
      vehicles_count: 3
      offroad_terminal: true
      policy_frequency: 5
      action:
        type: ContinuousAction
        acceleration_range: [-5.0, 5.0]
        steering_range: [-0.5235987755982988, 0.5235987755982988]
        longitudinal: false
        lateral: true
      observation:
        type: Kinematics
        features: [presence, x, y, vx, vy, heading, cos_h, sin_h, lat_off, ang_off]
        absolute: false
        normalize: false
        see_behind: true
        vehicles_count: 8
