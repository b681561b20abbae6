#!/usr/bin/env bash
# The demonstrations every CPU-recipe stage trains on (idm_cpu.sh, world_model_cpu.sh): 2,000 scripted-expert
# episodes of the training split, half of them recovery demonstrations (the expert finishing from a state left by
# up to 8 random actions), 64 px frames stored as images; about 10 min on one core. Skipped when DATA holds them.
# Usage: bash benchmarks/recipes/demos_cpu.sh DATA
set -euo pipefail
cd "$(dirname "$0")/../.."
DATA=${1:?usage: demos_cpu.sh DATA}
if [ ! -f "$DATA/meta/info.json" ]; then
  .venv/bin/robodreamer-make-demos --split train --episodes 2000 --seed 0 --no-video --image-size 64 \
    --perturb-steps 8 --perturb-fraction 0.5 --output "$DATA"
fi
