#!/usr/bin/env bash
# One short run on a GPU machine that gives every figure of the GPU backend, in about
# 8 minutes of machine time (install and kernel compilation included):
#   bash scripts/gpu_check.sh OUT            (OUT: the one folder everything goes to)
#   bash scripts/gpu_check.sh --dry-run OUT  (the same parts on device=cpu, tiny sizes)
# Parts, each under its own timeout (seconds; 480 s in all):
#   install        45  pip install -e ".[gpu]" over the machine's torch (skipped if
#                      present)
#   bench         120  the GPU bench of TRP at 1,024 / 4,096 / 16,384 environments:
#                      raw MuJoCo Warp, env + transition, collector + policy (warp
#                      compiles its kernels here, once; skip_iteration: the iteration
#                      time is train's)
#   bench_thermal  60  the same for the thermal task (its hill: envs/warp_hfield.py)
#                      at 1,024 / 4,096 environments (the heightfield's kernels
#                      compile here)
#   train         100  python train.py experiment=gpu iterations=3 (one test run at
#                      the end, capped at 2,000 steps): collect and update seconds per
#                      iteration
#   train_thermal 100  the same with env=thermal
#   compare        55  200 random-policy episodes of TRP on warp and on the CPU
#                      batched env, at ten times the nutrient decay (episodes of about
#                      600 steps, not the default's 6,000), capped at 2,000 steps
#                      (diagnostics/backend_compare)
# It commits nothing. On failure it prints one line naming the part and exits 1.
set -euo pipefail

dry=0
if [[ "${1:-}" == "--dry-run" ]]; then dry=1; shift; fi
out="${1:?usage: bash scripts/gpu_check.sh [--dry-run] OUT}"
mkdir -p "$out"
cd "$(dirname "$0")/.."
py=${PYTHON:-python}
part=""
trap 'status=$?; if [[ $status -ne 0 ]]; then echo "gpu_check: part \"$part\" failed (exit $status; its log: $out/$part.txt)" >&2; fi' EXIT

run_part() {  # run_part NAME SECONDS CMD...: CMD under a timeout, output in OUT/NAME.txt
    part=$1; local limit=$2; shift 2
    local start=$SECONDS
    echo "== $part (limit ${limit} s)"
    timeout --kill-after=10 "$limit" "$@" > "$out/$part.txt" 2>&1 || {
        local rc=$?
        tail -n 20 "$out/$part.txt" >&2
        [[ $rc -eq 124 || $rc -eq 137 ]] && echo "gpu_check: $part ran past ${limit} s" >&2
        return $rc
    }
    echo "   $part: $((SECONDS - start)) s"
    echo "$part $((SECONDS - start))" >> "$out/times.txt"
}

if [[ $dry -eq 1 ]]; then
    device=cpu
    bench_args=(gpu_envs=[4,8] gpu_steps=3)
    thermal_bench_args=(gpu_envs=[4] gpu_steps=3)
    train_args=(device=cpu iterations=1 collector.num_envs=4 collector.frames_per_batch=40
                agent.minibatch_size=20 agent.epochs=1 eval.interval=1 eval.episodes=1
                eval.max_steps=20)
    compare_args=(episodes=4 max_steps=30 strict=false)  # too few to test
else
    device=cuda
    bench_args=()
    thermal_bench_args=(gpu_envs=[1024,4096])
    train_args=(iterations=3 eval.interval=3 eval.max_steps=2000)
    compare_args=(episodes=200 max_steps=2000)
fi
: > "$out/times.txt"

part=install
if [[ $dry -eq 0 ]]; then
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$out/gpu.txt"
    if ! "$py" -c "import mujoco_warp, warp" 2>/dev/null; then
        run_part install 45 "$py" -m pip install -q -e ".[gpu]"
    fi
fi
"$py" -c "import torch, mujoco, mujoco_warp, warp; print('torch', torch.__version__, 'cuda', torch.version.cuda, '| mujoco', mujoco.__version__, '| mujoco_warp', mujoco_warp.__version__, '| warp', warp.__version__)" >> "$out/gpu.txt" 2>/dev/null
cat "$out/gpu.txt"

run_part bench 120 "$py" -m neural_homeostat.diagnostics.bench env=trp backend=warp \
    device=$device skip_iteration=true out="$out/bench_trp.json" "${bench_args[@]}"
cat "$out/bench.txt"

run_part bench_thermal 60 "$py" -m neural_homeostat.diagnostics.bench env=thermal \
    backend=warp device=$device skip_iteration=true out="$out/bench_thermal.json" \
    "${thermal_bench_args[@]}"
cat "$out/bench_thermal.txt"

iterations() {  # iterations RUN_DIR: collect and update seconds per iteration
    "$py" - "$1" <<'EOF'
import csv, pathlib, sys
rows = [r for p in pathlib.Path(sys.argv[1]).rglob("metrics.csv")
        for r in csv.DictReader(open(p))]
if not rows:
    sys.exit("no metrics.csv under " + sys.argv[1])
for r in rows:
    c, u = float(r["train/time_collect_s"]), float(r["train/time_update_s"])
    print(f"iteration {r.get('iteration', '?')}: collect {c:.1f} s + update {u:.1f} s"
          f" = {c + u:.1f} s")
EOF
}

run_part train 100 "$py" train.py experiment=gpu progress=false \
    hydra.run.dir="$out/train_trp" "${train_args[@]}"
iterations "$out/train_trp" > "$out/train_iterations.txt"
cat "$out/train_iterations.txt"

run_part train_thermal 100 "$py" train.py experiment=gpu env=thermal progress=false \
    hydra.run.dir="$out/train_thermal" "${train_args[@]}"
iterations "$out/train_thermal" > "$out/train_thermal_iterations.txt"
cat "$out/train_thermal_iterations.txt"

run_part compare 55 "$py" -m neural_homeostat.diagnostics.backend_compare \
    device=$device out="$out/compare_trp.json" "${compare_args[@]}"
cat "$out/compare.txt"

part=""
echo "gpu_check: done in ${SECONDS} s; results in $out"
