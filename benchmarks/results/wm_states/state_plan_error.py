"""How far is a state-planning world model's planned path from the expert's? First plans of test_unseen (session 24).

Usage: python benchmarks/results/wm_states/state_plan_error.py OUT.json SEEDS CHECKPOINT [CHECKPOINT ...]
For each instruction of test_unseen and each seed in 1000 .. 1000+SEEDS-1, each checkpoint (one trained with
``--policy.plan_states=true``) makes its first plan from the episode's first frame, and its planned states (TCP xyz,
finger opening; `RoboDreamerPolicy._tracked_states`, unnormalised with the checkpoint's state statistics) are compared
with the expert's states at the same plan frames (`ExpertLookahead.plan(with_states=True)`). Per verb the report gives
the median TCP error (cm) over plan frames 1-8, and frame by frame, the same for a plan that keeps the current state
("still": the reference a planned path must beat), and the median opening error.
Environment: SAMPLE_WITH_EMA=0 samples with the raw weights instead of the EMA ones (the checkpoint's
``sample_with_ema``); the EMA lags a stage's first few hundred steps.
"""
import os
import json
import sys
from collections import defaultdict

import numpy as np
import torch

sys.path.insert(0, "benchmarks")
from tabletop_plan_alignment import first_plan, load_policy  # noqa: E402

from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv  # noqa: E402
from lerobot_robodreamer.envs.oracle import ExpertLookahead  # noqa: E402
from lerobot_robodreamer.envs.split import split_instructions  # noqa: E402


def state_statistics(pre) -> tuple[np.ndarray, np.ndarray]:
    """The pre-processor's MEAN_STD statistics of observation.state -> (mean, std), to unnormalise planned states."""
    for step in pre.steps:
        stats = getattr(step, "stats", None)
        if stats and "observation.state" in stats:
            s = stats["observation.state"]
            return np.asarray(s["mean"], dtype=np.float32), np.asarray(s["std"], dtype=np.float32)
    raise SystemExit("the checkpoint's pre-processor has no observation.state statistics")


def main() -> None:
    out, seeds, checkpoints = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    policies = {ck: load_policy(ck) for ck in checkpoints}
    for policy, _ in policies.values():
        policy.config.sample_with_ema = os.environ.get("SAMPLE_WITH_EMA", "1") == "1"
    for ck, (policy, _) in policies.items():
        if not policy.config.plan_states:
            raise SystemExit(f"{ck}: not a state-planning checkpoint (plan_states=false)")
    cfg = next(iter(policies.values()))[0].config
    rows = {name: defaultdict(lambda: {"tcp_cm": [], "opening": [], "per_frame": defaultdict(list)})
            for name in ["still", *checkpoints]}
    episodes = [(ins.text, ins.verb, 1000 + s) for ins in split_instructions("test_unseen") for s in range(seeds)]
    for text, verb, seed in episodes:
        env = RoboDreamerTabletopEnv(task=text, image_size=cfg.image_features[cfg.camera_key].shape[-1])
        try:
            obs, _ = env.reset(seed=seed)
            oracle = ExpertLookahead(env)
            oracle.reset()
            _, expert = oracle.plan(cfg.plan_frames, cfg.frame_stride, with_states=True)  # (T, 4)
            batch = {cfg.camera_key: torch.from_numpy(np.asarray(obs["pixels"])).permute(2, 0, 1).float() / 255,
                     "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text}
            plans = {"still": np.repeat(obs["agent_pos"][None], cfg.plan_frames, 0)}
            for ck, (policy, pre) in policies.items():
                first_plan(policy, pre, batch, seed)
                mean, std = state_statistics(pre)
                plans[ck] = policy._tracked_states[0].numpy() * std + mean
        finally:
            env.close()
        for name, planned in plans.items():
            row = rows[name][verb]
            tcp = 100 * np.linalg.norm(planned[:, :3] - expert[:, :3], axis=1)  # (T,) cm
            row["tcp_cm"] += tcp.tolist()
            row["opening"] += np.abs(planned[:, 3] - expert[:, 3]).tolist()
            for t, e in enumerate(tcp):
                row["per_frame"][t].append(float(e))
    report = {"command": "python " + " ".join(sys.argv), "sample_with_ema": os.environ.get("SAMPLE_WITH_EMA", "1") == "1", "episodes": len(episodes), "seeds": seeds, "rows": {}}
    for name, by_verb in rows.items():
        report["rows"][name] = {verb: {"tcp_cm_median": round(float(np.median(r["tcp_cm"])), 2),
                                       "opening_median": round(float(np.median(r["opening"])), 3),
                                       "tcp_cm_per_frame": [round(float(np.median(r["per_frame"][t])), 2)
                                                            for t in sorted(r["per_frame"])]}
                                for verb, r in sorted(by_verb.items())}
    print(json.dumps(report, indent=1))
    with open(out, "w") as f:
        json.dump(report, f, indent=2)


if __name__ == "__main__":
    main()
