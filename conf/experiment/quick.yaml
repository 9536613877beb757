# @package _global_
# The paper's pipeline cut down to minutes on two cores: 16 iterations x 16,000 steps
# from 10 environments (2.6e5 steps, 0.2 % of the paper's), test runs of 10 episodes
# capped at 10,000 steps after iterations 8 and 16. Cost (docs/performance.md, "Measured figures"):
# 7.6 min on MuJoCo 4.1 with the 2-vCPU machine shared (5.1 min on MuJoCo 3.17).
iterations: 16
collector:
  num_envs: 10
  frames_per_batch: 16000
agent:
  epochs: 8
  minibatch_size: 4000
eval:
  interval: 8
  episodes: 10
  max_steps: 10000
checkpoint:
  interval: 4
