# @package _global_
# The first CPU recipe, experiment=fast until 2026-12-22 (rung a of the ladder in
# docs/recipe.md). The commands of the runs made with it, before that date, say
# experiment=fast: read experiment=fast_v1 for them (each run's config.yaml holds every
# value, and resume= reads that). Its update hardly moves the policy (KL 0.002 an
# iteration); experiment=fast replaced it. What it is: the paper's tasks, rewards, Beta
# policy and PPO (clip + GAE + entropy + KL) with a practitioner's learner, for 1e7
# steps on one core per run:
#   - running observation normalisation, kept with the policy (agent.obs_norm);
#   - rewards divided by the running std of the discounted return (agent.reward_scale);
#   - 32 environments per process, 256 steps each per iteration, 4 epochs of
#     minibatches of 2,048;
#   - a longer horizon (gamma 0.995) and a learning rate that falls only tenfold.
# 1,220 iterations x 8,192 steps = 9,994,240 steps. Test runs: 10 episodes capped at
# 60,000 steps (the paper's cap) every 122 iterations and after the last.
iterations: 1220
collector:
  num_envs: 32
  frames_per_batch: 8192
  physics_threads: 1
agent:
  epochs: 4
  minibatch_size: 2048
  gamma: 0.995
  lr: 3.0e-4
  lr_final: 3.0e-5
  obs_norm: true
  reward_scale: true
eval:
  interval: 122
  episodes: 10
  max_steps: 60000
checkpoint:
  interval: 61
