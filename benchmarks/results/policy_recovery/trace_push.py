"""A per-step trace of closed-loop pushes on oracle plans: where the pushed block is (distance and angle to its
reference, height), how far the reference moved, the TCP and the action, every 4th step, and how high the block was
lifted (a push fails for good above PUSH_MAX_LIFT, 2 cm). A diagnostic of session 32 (docs/results.md).

    python benchmarks/results/policy_recovery/trace_push.py CHECKPOINT LOOKAHEAD '[["push ...", SEED], ...]'

trace_push.txt beside it is its output on four failing seen pushes of the checkpoint shipped before session 32
(`git archive f180433 checkpoints/robodreamer_tabletop_cpu | tar -x -C outputs/before_s32`), lookahead 7.
"""

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[3]


def main(checkpoint: Path, lookahead: int, episodes: list) -> None:
    spec = importlib.util.spec_from_file_location("oracle_plans", REPO / "benchmarks" / "tabletop_oracle_plans.py")
    oracle_plans = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(oracle_plans)
    import lerobot_policy_robodreamer  # noqa: F401  (registers the policy)
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_policy_robodreamer import RoboDreamerPolicy
    from lerobot_robodreamer.envs import tasks
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.oracle import ExpertLookahead

    policy = RoboDreamerPolicy.from_pretrained(checkpoint).eval()
    policy.config.plan_lookahead = lookahead
    cfg = policy.config
    pre, post = make_pre_post_processors(cfg, pretrained_path=str(checkpoint))
    for text, seed in episodes:
        env = RoboDreamerTabletopEnv(task=text, image_size=cfg.image_features[cfg.camera_key].shape[-1],
                                     reward_type="progress")
        obs, _ = env.reset(seed=seed)
        oracle = ExpertLookahead(env)
        oracle.reset()
        policy.reset()
        generator, ins, log = torch.Generator().manual_seed(seed), tasks.parse_task(text), []
        with oracle_plans.oracle_planning(policy) as hand_plan:
            for step in range(1, env._max_episode_steps + 1):
                if policy.plans_next_step():
                    hand_plan(oracle_plans.oracle_video(oracle.plan(cfg.plan_frames, cfg.frame_stride), cfg.image_size))
                frame = torch.from_numpy(obs["pixels"]).permute(2, 0, 1).float() / 255
                batch = pre({cfg.camera_key: frame, "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text})
                action = np.asarray(post(policy.select_action(batch, generator=generator)).numpy(), np.float32).reshape(-1)
                oracle.track()
                obs, reward, terminated, truncated, info = env.step(action)
                s = env.scene_state()
                d = tasks._xy(s.positions[ins.obj]) - tasks._xy(s.positions[ins.ref])
                dist = float(np.linalg.norm(d))
                angle = None if ins.relation not in tasks.DIRECTIONS else round(math.degrees(math.acos(
                    float(np.clip(np.dot(d, tasks.DIRECTIONS[ins.relation]) / max(dist, 1e-9), -1, 1)))))
                shift = np.linalg.norm(tasks._xy(s.positions[ins.ref]) - tasks._xy(s.initial_positions[ins.ref]))
                log.append({"step": step, "progress": round(float(reward), 3), "dist": round(dist, 3), "angle": angle,
                            "z": round(float(s.positions[ins.obj][2]), 3), "reference_shift": round(float(shift), 3),
                            "tcp": [round(float(v), 3) for v in env.tcp], "action": [round(float(v), 2) for v in action]})
                if info["is_success"] or terminated or truncated:
                    break
            print(text, seed, "success" if info["is_success"] else "FAIL",
                  "max lift", round(float(s.max_bottom.get(ins.obj, 0.0)), 3))
            for row in log[::4] + [log[-1]]:
                print("  ", row)
            env.close()


if __name__ == "__main__":
    main(Path(sys.argv[1]), int(sys.argv[2]), json.loads(sys.argv[3]))
