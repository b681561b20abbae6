#!/usr/bin/env bash
# What the GPU run (run_h100.sh) sent back, put where it is read and committed:
#   FILES_AT/results.tar.gz -> benchmarks/results/gpu/ (the full_eval reports, timing.jsonl, the training and
#   evaluation logs); FILES_AT/{composed,monolithic,image_bc}.tar -> outputs/gpu/{composed,monolithic,image_bc}, the
#   last checkpoints with fp32 weights again (--policy.path works). Where the run did not evaluate (EVAL=0, or the
#   reports are missing), the same full evaluation runs here, on the CPU, one method per core.
# Usage: bash benchmarks/recipes/gpu/unpack.sh FILES_AT
set -euo pipefail
cd "$(dirname "$0")/../../.."
FROM=${1:?usage: unpack.sh FILES_AT (the folder the device tool put the files of run_h100.sh in)}
[ -f "$FROM/results.tar.gz" ] || { echo "$FROM holds no results.tar.gz: not the files of run_h100.sh" >&2; exit 1; }
BIN=${BIN:-.venv/bin}
mkdir -p benchmarks/results/gpu outputs/gpu/back
tar -xzf "$FROM/results.tar.gz" -C benchmarks/results/gpu
for m in composed monolithic image_bc; do
  rm -rf "outputs/gpu/back/$m" "outputs/gpu/$m"
  tar -xf "$FROM/$m.tar" -C outputs/gpu/back
  $BIN/python benchmarks/recipes/gpu/half_checkpoint.py full "outputs/gpu/back/$m" "outputs/gpu/$m"
done
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
LOOP=$SHIPPED_LOOP
core=0
for m in composed monolithic image_bc; do
  if ls benchmarks/results/gpu/results/full_eval_gpu_${m}_*.json > /dev/null 2>&1; then continue; fi
  FLAGS=""; [ $m = image_bc ] || FLAGS=$LOOP
  # shellcheck disable=SC2086  # FLAGS is a list of flags
  RESULTS=benchmarks/results/gpu/results taskset -c $((core % 2)) bash benchmarks/recipes/full_eval_cpu.sh \
    "outputs/gpu/$m" "gpu_${m}_cpu_eval" 3 $FLAGS &
  core=$((core + 1))
done
wait
ls benchmarks/results/gpu/results
