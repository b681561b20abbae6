# A screen of the closed loop on the unseen pushes (session 21). Usage: bash push_screen.sh CORE (0 or 1, one per core)
set -u
cd "$(dirname "$0")/../../.."
export MUJOCO_GL=egl HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
C=checkpoints/robodreamer_tabletop_cpu
run() { core=$1; name=$2; ckpt=$3; shift 3
  rm -rf outputs/push_screen/$name; mkdir -p outputs/push_screen
  taskset -c $core .venv/bin/lerobot-eval --policy.path=$ckpt --policy.device=cpu --env.type=robodreamer_tabletop --env.task="push red block near green block,push red block behind yellow block,push green block behind blue block,push blue block near green block,push blue block to the right of green block,push blue block to the right of yellow block,push blue block in front of red block,push blue block in front of yellow block,push yellow block to the left of green block,push yellow block to the right of blue block,push yellow block in front of green block,push yellow block behind green block"     --eval.n_episodes=3 --eval.batch_size=1 --eval.use_async_envs=false --seed=1000 --env.reward_type=progress     --output_dir=outputs/push_screen/$name "$@" > outputs/push_screen/$name.log 2>&1
  grep -o "'pc_success': [0-9.]*" outputs/push_screen/$name.log | tail -1 | sed "s/^/$name /"; }
if [ "$1" = 0 ]; then run 0 L7 $C; run 0 L0 $C --policy.plan_lookahead=0; run 0 L3 $C --policy.plan_lookahead=3; fi
if [ "$1" = 1 ]; then run 1 r16_L7 $C --policy.replan_every=16; run 1 gapin_L3 outputs/idm_gapin_plus1000/train/checkpoints/last/pretrained_model --policy.track_plan=true --policy.replan_every=32 --policy.plan_lookahead=3; run 1 L1 $C --policy.plan_lookahead=1; fi
