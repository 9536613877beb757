# @package _global_
# The paper's rewards, agent and environment at the scale of a 2-core machine: 150
# iterations x 30,000 steps from the paper's 10 environments (4.5e6 steps, 3 % of the
# paper's 1.5e8), minibatch 5,000, 10 epochs (the paper: 50,000 and 30), so the update
# stays a small share of an iteration; the learning rate still falls linearly from
# 3e-4 to 1e-5 over the run. Test runs: 10 episodes capped at 20,000 steps every 25
# iterations and after the last. Cost: results/manifest.csv holds the wall time of
# every committed run at this scale (a 2-vCPU VM, two runs side by side, at times with
# other work on it): 2,468-5,168 s a TRP run, 4,646-5,267 s a thermal run.
iterations: 150
collector:
  num_envs: 10
  frames_per_batch: 30000
agent:
  epochs: 10
  minibatch_size: 5000
eval:
  interval: 25
  episodes: 10
  max_steps: 20000
checkpoint:
  interval: 5
