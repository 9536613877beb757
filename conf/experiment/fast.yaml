# @package _global_
# The recommended CPU recipe (issue 29's ladder, docs/recipe.md): the paper's tasks,
# rewards, Beta policy and PPO (clip + GAE + entropy + KL), with a practitioner's
# learner instead of the paper's hyperparameters, for 1e7 steps on one core per run (two
# runs side by side on a 2-core machine). A deviation from the paper's protocol, in the
# learner only:
#   - running observation normalisation, kept with the policy (agent.obs_norm);
#   - rewards divided by the running std of the discounted return (agent.reward_scale);
#   - 32 environments per process, 256 steps each per iteration (8,192), 10 epochs of
#     minibatches of 512: 160 gradient steps an iteration (ladder rung b);
#   - a learning rate steered toward a KL of 0.01 per minibatch, from 3e-4 (rung h);
#   - a horizon that follows the reward: gamma 0.999 here, 0.99 with reward=shaped
#     (conf/per_reward/fast_shaped.yaml; rungs f999 and f099).
# 1,220 iterations x 8,192 steps = 9,994,240 steps. Test runs: 10 episodes capped at
# 60,000 steps (the paper's cap) every 122 iterations and after the last.
# Until 2026-12-22 experiment=fast was what experiment=fast_v1 is now.
iterations: 1220
collector:
  num_envs: 32
  frames_per_batch: 8192
  physics_threads: 1
agent:
  epochs: 10
  minibatch_size: 512
  gamma: 0.999
  lr: 3.0e-4
  lr_schedule: adaptive
  desired_kl: 0.01
  obs_norm: true
  reward_scale: true
eval:
  interval: 122
  episodes: 10
  max_steps: 60000
checkpoint:
  interval: 61
