"""How much a choice among several sampled first plans could gain, and what `plan_select=grounding` gains (session 30).

    python benchmarks/results/plan_select/plan_samples.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
        --instructions test_seen --samples 12 --out benchmarks/results/plan_select/shipped_test_seen.json

For every episode (each instruction, 3 episodes, seeds from 1000), K first plans are sampled one at a time as
`tabletop_plan_alignment.py` samples its one (plan k from a generator seeded by the episode seed for k = 0 and by
seed * 1000 + k after it), each judged by the colour detector, and each scored by `grounding.map_agreement`
against the world model's own grounding canvas. The report gives, for k = 1, 2, 3, 4, 6, 8, 12 (up to K):
``any_aligned`` (episodes where one of the first k plans is aligned: what a perfect choice would reach) and
``selected_aligned`` (episodes whose best-scored plan of the first k is aligned), per set and per verb, beside the
mean over samples (what one random plan reaches) and the oracle's count. The policy's own `plan_samples` draws its
samples in one batch, so its first plans are other draws: `tabletop_plan_alignment.py` on a config with
``plan_samples`` / ``plan_select`` is the measurement of the policy itself.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO / "benchmarks"))
KS = (1, 2, 3, 4, 6, 8, 12)


def main(argv: list[str] | None = None) -> dict:
    import numpy as np
    import torch

    import tabletop_plan_alignment as alignment
    from lerobot_policy_robodreamer.processor_robodreamer import parse_cached
    from lerobot_robodreamer.envs.alignment import plan_alignment
    from lerobot_robodreamer.envs.oracle import ExpertLookahead
    from lerobot_robodreamer.envs.tasks import parse_task
    from lerobot_robodreamer.grounding import map_agreement
    from lerobot_robodreamer.planner import prepare_frames

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    alignment.add_episode_arguments(ap)
    ap.add_argument("--samples", type=int, default=12, help="first plans sampled per episode (K)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    if args.samples < 1:
        raise SystemExit(f"--samples {args.samples}: must be at least 1")
    policy, pre = alignment.load_policy(args.checkpoint)
    cfg = policy.config
    cfg.plan_with = ("language",)
    cfg.plan_samples = 1  # one plan per call: plan k is the one `tabletop_plan_alignment.py` makes with seed k
    world_model = policy.planner.world_model
    torch.manual_seed(0)
    size = cfg.image_features[cfg.camera_key].shape[-1]
    rows, start = [], time.time()
    texts = alignment.parse_instructions(args.instructions)
    for env, text, seed in alignment.tabletop_episodes(texts, args.episodes_per_instruction, args.seed, size):
        obs, _ = env.reset(seed=seed)
        first = np.asarray(obs["pixels"], dtype=np.uint8)
        oracle = ExpertLookahead(env)
        oracle.reset()
        expert = oracle.plan(cfg.plan_frames, cfg.frame_stride)
        frame = torch.from_numpy(first).permute(2, 0, 1).float() / 255
        batch = {cfg.camera_key: frame, "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text}
        ins = parse_task(text)
        aligned, plans = [], []
        for k in range(args.samples):
            plan = alignment.first_plan(policy, pre, batch, seed if k == 0 else seed * 1000 + k)
            plans.append(policy.last_predicted_latents[0])  # (C, T, h, w) in [-1, 1]
            aligned.append(bool(plan_alignment(alignment.resize_frames([first, *plan], size), ins)["aligned"]))
        pixel_frame = prepare_frames(frame[None], cfg.image_size)
        canvas = world_model.grounding_canvas(pixel_frame, [text], [list(parse_cached(text))])
        scores = map_agreement(torch.stack(plans)[:, None], pixel_frame, canvas)[:, 0]
        rows.append({"instruction": text, "seed": seed, "verb": ins.verb, "relation": ins.relation or ins.verb,
                     "aligned": aligned, "agreement": [round(float(s), 5) for s in scores],
                     "oracle_aligned": bool(plan_alignment(alignment.resize_frames([first, *expert], size), ins)["aligned"])})
        print(f"{text:<45} seed {seed}: {''.join('+' if a else '-' for a in aligned)}  chosen {int(scores.argmax())}", flush=True)

    def tally(group: list[dict]) -> dict:
        a = np.array([r["aligned"] for r in group])
        s = np.array([r["agreement"] for r in group])
        ks = [k for k in KS if k <= args.samples]
        return {"episodes": len(group), "oracle_aligned": sum(r["oracle_aligned"] for r in group),
                "mean_over_samples": round(float(a.mean() * len(group)), 2),
                "any_aligned": {k: int(a[:, :k].any(1).sum()) for k in ks},
                "selected_aligned": {k: int(a[np.arange(len(a)), s[:, :k].argmax(1)].sum()) for k in ks}}

    verbs = sorted({r["relation"] if r["verb"] in ("put", "place") else r["verb"] for r in rows})
    report = {**tally(rows),
              "per_verb": {v: tally([r for r in rows if (r["relation"] if r["verb"] in ("put", "place") else r["verb"]) == v])
                           for v in verbs},
              "command": shlex.join(["python", "benchmarks/results/plan_select/plan_samples.py",
                                     *(sys.argv[1:] if argv is None else argv)]),
              "checkpoint": str(args.checkpoint), "samples": args.samples, "seconds": round(time.time() - start, 1),
              "episodes": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"oracle {report['oracle_aligned']}/{len(rows)}; mean {report['mean_over_samples']}; "
          f"any {report['any_aligned']}; selected {report['selected_aligned']}")
    return report


if __name__ == "__main__":
    main()
