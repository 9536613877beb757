# Training configuration. Every field is typed and documented once, in
# neural_homeostat/training/config.py; the values live here and in the groups.
#   python train.py                              the paper's protocol (experiment=paper)
#   python train.py experiment=quick             the same pipeline in ~10 minutes
#   python train.py -m reward=shaped,biased,homeo,cartpole
defaults:
  - train_schema
  - env: trp
  - reward: shaped
  - agent: ppo
  - _self_
  - experiment: paper        # the scale of the run: paper, quick or tiny

seed: 0
device: auto                 # auto, cpu or cuda (networks only; envs step on the CPU)
progress: true
resume: null                 # a run directory to continue

reward:                      # r_cost, shared by every reward (SPEC 4)
  beta2: 0.005
  beta3: 0.001

collector:
  workers: 0                 # 0/1: in-process Collector; n >= 2: MultiSyncCollector
  reset_each_iteration: false  # true: no episode outlives an iteration (the paper: false)
  max_episode_steps: null    # no time limit in training
  physics_threads: 0         # threads stepping physics per env batch; 0: auto (cores)
  backend: fast              # fast (in-process, batched env) or torchrl (its collectors)

logger:
  tensorboard: false
  wandb: false
  wandb_project: neural_homeostat
  wandb_offline: false

checkpoint:
  interval: 10

threads:                     # torch threads; 0: torch's default (try it on a dedicated machine)
  collect: 1
  learn: 1

hydra:
  run:
    dir: ${nh_run_dir:${resume},runs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${env.name}_${reward.name},${now:%Y-%m-%d_%H-%M-%S}}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [progress, device]   # not part of a sweep directory's name
