# Training configuration. Every value is typed, documented and given its default once,
# in neural_homeostat/training/config.py and the task, reward and agent dataclasses it
# serves as the groups' options (Hydra's ConfigStore); `python train.py --cfg job`
# prints them all. This file picks the options; experiment/ overlays set a run's scale.
#   python train.py                              the paper's protocol (experiment=paper)
#   python train.py experiment=quick             the same pipeline in minutes (README, "The first run")
#   python train.py -m reward=shaped,biased,homeo,cartpole
#   python train.py env=thermal env.nutrient_decay=0.0003 reward.beta1=10
defaults:
  - train_schema
  - env: trp                 # trp, trp3 or thermal (neural_homeostat.registry)
  - reward: shaped           # shaped, homeo, biased, cartpole or food (SPEC 4)
  - agent: ppo
  - _self_
  - experiment: paper        # the scale of the run: paper, cpu, fast, fast_v1, gpu, quick or tiny
  # an experiment's values for one reward, where it has them (per_reward/fast_shaped.yaml)
  - optional per_reward: ${experiment}_${reward}

hydra:
  run:
    dir: ${nh_run_dir:${resume},runs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${env.name}_${reward.name},${now:%Y-%m-%d_%H-%M-%S}}
  sweep:
    dir: ${nh_sweep_dir:multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}}   # _1, _2: same second
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [progress, device]   # not part of a sweep directory's name
