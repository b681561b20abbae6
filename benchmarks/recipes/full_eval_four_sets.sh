#!/usr/bin/env bash
# The README's four lerobot-eval sets of one checkpoint (issue 19): full_eval_cpu.sh at seeds from 1000, 2000 and 3000,
# and from 1000 with each instruction's own layouts, into the folder layout full_eval_pooled.py reads:
# R/full_eval_NAME.json, R/seed2000/full_eval_NAME_seed2000.json, R/seed3000/..._seed3000.json and
# R/layout_seed/full_eval_NAME_layouts.json. One set after another, on the caller's core.
# Usage: bash benchmarks/recipes/full_eval_four_sets.sh CHECKPOINT NAME R [FLAGS...]   (FLAGS: more lerobot-eval flags)
# Environment: full_eval_cpu.sh's (EVAL_DIR, BIN, DEVICE, MAX_TASKS); its RESULTS and SEED are set here.
set -euo pipefail
cd "$(dirname "$0")/../.."
CK=${1:?usage: full_eval_four_sets.sh CHECKPOINT NAME R [FLAGS...]}
NAME=${2:?usage: full_eval_four_sets.sh CHECKPOINT NAME R [FLAGS...]}
R=${3:?usage: full_eval_four_sets.sh CHECKPOINT NAME R [FLAGS...]}
EVAL=benchmarks/recipes/full_eval_cpu.sh
SEED=1000 RESULTS=$R bash $EVAL "$CK" "$NAME" 3 "${@:4}"
SEED=2000 RESULTS=$R/seed2000 bash $EVAL "$CK" "${NAME}_seed2000" 3 "${@:4}"
SEED=3000 RESULTS=$R/seed3000 bash $EVAL "$CK" "${NAME}_seed3000" 3 "${@:4}"
SEED=1000 RESULTS=$R/layout_seed bash $EVAL "$CK" "${NAME}_layouts" 3 "${@:4}" --env.layout_seed=instruction
