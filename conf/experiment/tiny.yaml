# @package _global_
# A smoke test of the whole pipeline in seconds (used by the tests).
iterations: 2
collector:
  num_envs: 2
  frames_per_batch: 256
agent:
  epochs: 1
  minibatch_size: 128
eval:
  interval: 1
  episodes: 2
  max_steps: 50
checkpoint:
  interval: 1
progress: false
