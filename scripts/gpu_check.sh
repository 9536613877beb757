#!/usr/bin/env bash
# One short run on a GPU machine that gives every figure of the GPU backend:
#   bash scripts/gpu_check.sh [OUT]        (OUT: where results go; default gpu_check/)
# Installs the gpu extra over the machine's own torch, prints the GPU, runs the GPU
# bench (raw MuJoCo Warp, env + transition, collector + policy, a paper iteration at
# 1,024 / 4,096 / 16,384 environments) and a 3-iteration experiment=gpu training, and
# writes their outputs under OUT.
set -euo pipefail
out="${1:-${OUT:-gpu_check}}"
mkdir -p "$out"
python -m pip install -q -e ".[gpu]" 2>&1 | tail -n 3
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
python -c "import torch, mujoco, mujoco_warp, warp; print('torch', torch.__version__, 'cuda', torch.version.cuda, '| mujoco', mujoco.__version__, '| mujoco_warp', mujoco_warp.__version__, '| warp', warp.__version__)" | tee -a "$out/gpu.txt"
python -m neural_homeostat.diagnostics.bench env=trp backend=warp device=cuda out="$out/bench_trp.json" 2>&1 | tee "$out/bench_trp.txt"
python train.py experiment=gpu iterations=3 eval.interval=3 eval.max_steps=2000 progress=false \
    hydra.run.dir="$out/train_trp" 2>&1 | tail -n 5 | tee "$out/train_trp.txt"
echo "results in $out"
