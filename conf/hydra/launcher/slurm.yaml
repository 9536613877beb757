# Send a sweep to a Slurm cluster with submitit: `python train.py -m hydra/launcher=slurm
# reward=shaped,biased,homeo,cartpole seed=0,1,2,3,4`. One job per run; edit (or
# override, e.g. hydra.launcher.partition=gpu) to match your cluster.
defaults:
  - submitit_slurm

partition: null              # e.g. gpu; null: the cluster's default partition
cpus_per_task: 12            # 10 environments + the learner
gpus_per_node: 1             # 0 to train on the CPU (device=auto picks it up)
tasks_per_node: 1
nodes: 1
mem_gb: 32
timeout_min: 4320            # 3 days, the paper's 1.5e8 steps with room to spare
array_parallelism: 20        # at most this many runs at once
# A job Slurm preempts, or that nears timeout_min, is requeued by submitit and runs
# again in the same run directory, continuing from its last checkpoint (a requeued
# job, SLURM_RESTART_COUNT >= 1, continues its own run: neural_homeostat.training.
# run_dir.requeued). Time-outs requeue at most this many times (preemptions always).
max_num_timeout: 3
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
