env:
  name: trp
  lattice_extent: 6.0
  lattice_spacing: 2.0
  wall_distance: 7.0
  eat_radius: 1.0
  respawn_min_distance: 2.0
  sensor_range: 16.0
  sensor_bins: 20
  nutrient_decay: 0.00015
  nutrient_gain: 0.1
  nutrient_init: 0.16666666666666666
  viability_bound: 1.0
  reset_qpos_noise: 0.1
  reset_qvel_noise: 0.1
  time_limit: .inf
  seed: null
  physics:
    timestep: 0.01
    substeps: 5
    integrator: RK4
    cone: pyramidal
    noslip_iterations: 0
    arena_margin: 0.01
  n_blue: 6
  n_red: 4
  backend: batched
reward:
  name: homeo
  beta1: 0.1
  bias: 0.0
  beta2: 0.005
  beta3: 0.001
  death_is_terminal: false
agent:
  hidden:
  - 256
  - 64
  activation: tanh
  head_gain: 0.01
  gamma: 0.999
  lmbda: 0.95
  clip_epsilon: 0.3
  critic_coeff: 0.5
  clip_value: 10.0
  entropy_coeff: 0.001
  kl_coeff: 0.001
  loss_critic_type: l2
  optimizer: adam
  weight_decay: 0.0
  lr: 0.0003
  lr_final: 1.0e-05
  lr_schedule: adaptive
  desired_kl: 0.01
  adaptive_lr_factor: 1.5
  adaptive_lr_min: 1.0e-05
  adaptive_lr_max: 0.001
  target_kl: null
  adam_eps: 1.0e-05
  max_grad_norm: 0.5
  epochs: 10
  minibatch_size: 512
  grad_chunk: 10000
  obs_norm: true
  obs_norm_clip: 10.0
  reward_scale: true
  layer_norm: false
collector:
  num_envs: 32
  frames_per_batch: 8192
  workers: 0
  reset_each_iteration: false
  max_episode_steps: null
  physics_threads: 1
  backend: fast
  rk4_from: null
  rk4_share: 0.0
eval:
  interval: 122
  episodes: 20
  max_steps: 60000
  integrator: rk4
logger:
  tensorboard: false
  wandb: false
  wandb_project: neural_homeostat
  wandb_offline: false
checkpoint:
  interval: 61
threads:
  collect: 1
  learn: 1
iterations: 366
seed: 0
device: auto
progress: false
resume: null
