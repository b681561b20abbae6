"""One closed-loop episode as a strip of frames (every 3rd step), to see what the inverse dynamics does (session 22).

Usage: python benchmarks/results/idm_inputs/rollout_strip.py CHECKPOINT OUT.png INSTRUCTION SEED {oracle,model} LOOKAHEAD
It follows each plan for 32 steps (track_plan), reading the plan frame LOOKAHEAD beyond the next; "oracle" hands it the
expert's look-ahead instead of the world model's plan. It showed the shipped IDM carrying blocks it was told to push.
"""
import sys, numpy as np, torch
sys.path.insert(0, "benchmarks")
from tabletop_plan_alignment import load_policy
from tabletop_oracle_plans import oracle_planning, oracle_video
from lerobot.policies.factory import make_pre_post_processors
from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
from lerobot_robodreamer.envs.oracle import ExpertLookahead
from PIL import Image
ck = sys.argv[1]; text = sys.argv[3]; seed = int(sys.argv[4]); plans = sys.argv[5]
policy, pre = load_policy(ck)
_, post = make_pre_post_processors(policy.config, pretrained_path=ck)
cfg = policy.config; cfg.track_plan=True; cfg.replan_every=32; cfg.plan_lookahead=int(sys.argv[6])
env = RoboDreamerTabletopEnv(task=text, image_size=64, reward_type="progress")
obs, _ = env.reset(seed=seed)
oracle = ExpertLookahead(env); oracle.reset(); policy.reset()
frames = [obs["pixels"]]; g = torch.Generator().manual_seed(seed)
hand_plan = oracle_planning(policy).__enter__()  # one run per process: nothing to restore after it
for step in range(80):
    if plans == "oracle" and policy.plans_next_step():
        hand_plan(oracle_video(oracle.plan(cfg.plan_frames, cfg.frame_stride), cfg.image_size))
    frame = torch.from_numpy(obs["pixels"]).permute(2, 0, 1).float() / 255
    batch = pre({cfg.camera_key: frame, "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text})
    a = np.asarray(post(policy.select_action(batch, generator=g)).cpu().numpy(), dtype=np.float32).reshape(-1)
    oracle.track()
    obs, r, term, trunc, info = env.step(a)
    frames.append(obs["pixels"])
    if info["is_success"] or term or trunc: break
print("success", info["is_success"], "steps", step + 1, "progress", r)
sel = frames[::3][:27]
rows = [np.concatenate(sel[i:i+9], axis=1) for i in range(0, len(sel), 9)]
w = rows[0].shape[1]; rows = [np.pad(r, ((0,0),(0,w-r.shape[1]),(0,0))) for r in rows]
Image.fromarray(np.concatenate(rows, 0)).resize((w*2, 64*len(rows)*2), Image.NEAREST).save(sys.argv[2])
