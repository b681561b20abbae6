#!/usr/bin/env bash
# The closed loop's sampler and re-plan settings read paired (session 29): the earlier sweeps (guidance_shipped/,
# replan_sweep/, lookahead/) were read through lerobot-eval, whose single random stream moves a set by +-5 episodes
# between runs of one checkpoint. Here each setting (B) runs against the shipped checkpoint as it is (A) with
# benchmarks/tabletop_paired_loop.py: the same episodes (every instruction, 3 episodes, seeds from SEED, default
# 1000) and the same per-episode plan noise, one set per core -> <name>_<set>.json (SEED=1000) or
# <name>_seed<SEED>_<set>.json. ~5 min a setting on two cores.
# CHECKPOINT (default the shipped composed one) with TAG, the files' prefix for another checkpoint (e.g. TAG=monolithic_
# -> monolithic_<name>_<set>.json); SETTINGS picks names from the list below (default: the first eleven, session 29).
# Session 33 read replan8, replan16, medoid4, weights2_1 and release on the checkpoint with the recovery IDM, seeds 1000
# and 3000: TAG=s33_ SEED=3000 SETTINGS="replan16 replan8 medoid4 weights2_1 release" bash benchmarks/results/loop_paired/run.sh
# (weights2_1 at SEED=4000 with CHECKPOINT= a copy of the shipped checkpoint set to component_weights=(), which it now
# ships as (2,1)). s33_idm_soup_seeds7_8_*: --checkpoint-b a copy of the shipped checkpoint whose inverse dynamics is
# the mean of the two recovery-stage seeds' (average_checkpoints.py OUT outputs/idm_recovery/train/checkpoints/last/
# pretrained_model outputs/idm_recovery_s8/train/checkpoints/last/pretrained_model, then swap_inverse_dynamics.py).
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/loop_paired
CHECKPOINT=${CHECKPOINT:-checkpoints/robodreamer_tabletop_cpu}
SEED=${SEED:-1000}
TAG=${TAG:-}
LAYOUT_SEED=${LAYOUT_SEED:-episode}  # "instruction": each instruction's own layouts (envs/layout.py), files get _layouts
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
declare -A FLAGS=(
  [guidance1]="--set guidance_scale=1.0"
  [guidance1_5]="--set guidance_scale=1.5"
  [guidance2]="--set guidance_scale=2.0"
  [guidance2_5]="--set guidance_scale=2.5"
  [guidance4]="--set guidance_scale=4.0"
  [replan16]="--set replan_every=16"
  [ddim20]="--set num_inference_steps=20"
  [lookahead5]="--set plan_lookahead=5"
  [lookahead0]="--set plan_lookahead=0"
  [lookahead3]="--set plan_lookahead=3"
  [raw_weights]="--set sample_with_ema=false"
  [select_grounding6]="--set plan_samples=6 --set plan_select=grounding"
  [select_grounding3]="--set plan_samples=3 --set plan_select=grounding"
  # session 33, on the checkpoint with the recovery IDM (TAG=s33_):
  [replan8]="--set replan_every=8"
  [medoid4]="--set plan_samples=4"
  [weights2_1]="--set component_weights=(2,1)"
  # the stall re-plan and the release after a carry, as stall_replan.py --release --dry-run reads them off
  # outputs/idm3/data (demos_cpu.sh) in the shipped checkpoint's normalised units
  [release_medoid4]="--set plan_samples=4 --set stall_replan_steps=8 --set stall_replan_distance=0.24592864140306542 --set stall_gripper_closed_above=-0.3355390404501327 --set stall_release_distance=0.8332446691512394 --set stall_release_gripper=-1.3903311943108725"
  # session 36, fewer DDIM steps (first plans align more at 5 than at 10 or 20; TAG=s36_ LAYOUT_SEED=instruction):
  [ddim5]="--set num_inference_steps=5"
  [release]="--set stall_replan_steps=8 --set stall_replan_distance=0.24592864140306542 --set stall_gripper_closed_above=-0.3355390404501327 --set stall_release_distance=0.8332446691512394 --set stall_release_gripper=-1.3903311943108725"
)
suffix=$([ "$SEED" = 1000 ] && echo "" || echo "_seed$SEED")$([ "$LAYOUT_SEED" = episode ] && echo "" || echo "_layouts")
for name in ${SETTINGS:-guidance1 guidance1_5 guidance2 guidance2_5 guidance4 replan16 ddim20 lookahead5 raw_weights select_grounding6 select_grounding3}; do
  [ -n "${FLAGS[$name]:-}" ] || { echo "unknown setting $name: choose from ${!FLAGS[*]}" >&2; exit 2; }
  core=0
  for set in test_seen test_unseen; do
    # shellcheck disable=SC2086  # FLAGS holds a list of flags
    taskset -c $core $BIN/python benchmarks/tabletop_paired_loop.py --checkpoint "$CHECKPOINT" --instructions $set \
      --episodes-per-instruction 3 --seed "$SEED" --layout-seed "$LAYOUT_SEED" ${FLAGS[$name]} --out "$R/${TAG}${name}${suffix}_$set.json" \
      > "outputs/loop_paired_${TAG}${name}${suffix}_$set.log" 2>&1 &
    core=$((1 - core))
  done
  wait
done
