# rl-zoo3 hyperparameters (https://github.com/DLR-RM/rl-baselines3-zoo), e.g.
#   python -m rl_zoo3.train --algo ppo --env RadarEgo/highway-fast-v0 \
#     --gym-packages radar_ego_env --conf-file <this file> --seed 1
# The task is issue 19's: lane keeping with lane changes through lane-camera dropouts in
# gusty crosswind (--conditions lane-dropout), continuous actions as the pilot drives them,
# odometry mode (no true pose or motion recoverable from the observation), the default
# radars. Budget sized for a 2-core machine: 2 envs, a 64x64 network, 2e5 steps.
# Not yet trained: the numbers below are a starting point, not a measured result.
RadarEgo/highway-fast-v0:
  n_envs: 2
  n_timesteps: !!float 2e5
  policy: MlpPolicy
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  normalize: true
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_wrapper:
    - radar_ego_env.evaluation.conditions.DrivingConditions:
        conditions: [lane-dropout]
        dropout_fill: 0.0  # a network cannot take NaN
  env_kwargs:
    ego_motion:
      mode: odometry
      extra_features: [yaw_rate, vx_body, vy_body, slip_angle]
    config:
      duration: 30
      vehicles_count: 20
      policy_frequency: 5
      action:
        type: ContinuousAction
        acceleration_range: [-5.0, 5.0]
        steering_range: [-0.5235987755982988, 0.5235987755982988]
        longitudinal: true
        lateral: true
      observation:
        type: Kinematics
        features: [presence, x, y, vx, vy, heading, cos_h, sin_h, lat_off, ang_off]
        absolute: false
        normalize: false
        see_behind: true
        vehicles_count: 8
