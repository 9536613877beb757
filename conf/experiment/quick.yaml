# @package _global_
# The paper's pipeline cut down to about 10 minutes on a 2-core laptop (batched env,
# ~800-1,000 steps/s): 16 iterations x 16,000 steps from 10 environments (2.6e5 steps,
# 0.2 % of the paper's), test runs of 10 episodes capped at 10,000 steps after
# iterations 8 and 16 (about 2 minutes each while the policy lives like a random one).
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
