# @package _global_
# The paper's protocol (SPEC 5, 6): 500 iterations x 300,000 steps from 10 environments
# (1.5e8 steps), minibatch 50,000, 30 epochs; 10 test episodes every 10 iterations,
# each capped at 60,000 steps.
iterations: 500
collector:
  num_envs: 10
  frames_per_batch: 300000
agent:
  epochs: 30
  minibatch_size: 50000
eval:
  interval: 10
  episodes: 10
  max_steps: 60000
