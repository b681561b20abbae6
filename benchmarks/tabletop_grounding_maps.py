"""Do a checkpoint's grounding maps point at the blocks their words name? (`grounding_channels` > 0 only)

    python benchmarks/tabletop_grounding_maps.py --checkpoint outputs/wm_ground/train/checkpoints/001000/pretrained_model \
        --instructions test_seen,test_unseen --seeds 1000-1003 --out outputs/grounding_maps.json

For every episode (each instruction, each seed), the EMA grounding network maps the first frame under three
language conditions, and the peak of each map's first channel (the learned `change_map` logit) is compared with the
colour detector's centroids (`envs.alignment.detect`); with ``grounding_target=roles`` a relation's map is its
second channel (where the object arrives):

- ``verb_at_named_block``: the verb phrase ("move red block") peaks within one grid cell of the named block;
- ``swapped_verb_at_its_block``: the same verb phrase with another colour of the scene ("move green block") peaks
  within one cell of that block. With the first, this says the map follows the word, not just any block;
- ``relation_near_reference``: the relation phrase ("near blue block") peaks within two cells of the reference
  block (the destination is next to it);
- ``relation_at_destination``: the relation phrase peaks within one cell of where the named block ends in the
  expert's goal frame (`env.render_goal`): what ``grounding_target=roles`` trains a relation's map to show.

``chance`` gives the rate a peak drawn uniformly over the grid would have for each test, on the same episodes.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tabletop_plan_alignment import load_policy, parse_instructions  # noqa: E402

TESTS = ("verb_at_named_block", "swapped_verb_at_its_block", "relation_near_reference", "relation_at_destination")


def parse_seeds(text: str) -> list[int]:
    """``"1000-1003"`` or ``"1000,1005"`` -> the seeds; a SystemExit naming a bad value."""
    try:
        if "-" in text:
            lo, hi = (int(v) for v in text.split("-"))
            seeds = list(range(lo, hi + 1))
        else:
            seeds = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        seeds = []
    if not seeds:
        raise SystemExit(f"--seeds {text!r}: expected a range such as 1000-1003 or a list such as 1000,1005")
    return seeds


def near_cells(peak_cell, target_xy, grid: int, radius: float) -> bool:
    """Whether the centre of grid cell (col, row) is within `radius` cells (Chebyshev) of a point in [0, 1]^2."""
    col, row = peak_cell
    return max(abs((col + 0.5) / grid - target_xy[0]), abs((row + 0.5) / grid - target_xy[1])) * grid <= radius


def chance(target_xy, grid: int, radius: float) -> float:
    return sum(near_cells((c, r), target_xy, grid, radius) for c in range(grid) for r in range(grid)) / grid**2


def score_checkpoint(checkpoint: Path, texts: list[str], seeds: list[int]) -> dict:
    import numpy as np
    import torch

    from lerobot_robodreamer.envs.alignment import detect
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.tasks import COLOR_WORDS, parse_task
    from lerobot_robodreamer.planner import prepare_frames

    policy, _ = load_policy(checkpoint)
    world_model = policy.planner.world_model
    if not world_model.has_grounding:
        raise SystemExit(f"--checkpoint {str(checkpoint)!r} has no grounding network (grounding_channels=0)")
    size = policy.config.image_size
    camera = policy.config.image_features[policy.config.camera_key].shape[-1]
    hits = {name: [] for name in TESTS}
    chances = {name: [] for name in TESTS}
    for text in texts:
        ins = parse_task(text)
        env = RoboDreamerTabletopEnv(task=text, image_size=camera)
        for seed in seeds:
            obs, _ = env.reset(seed=seed)
            first = np.asarray(obs["pixels"], dtype=np.uint8)
            found = detect(first)
            others = [c for c in COLOR_WORDS if c not in (ins.obj, ins.ref) and found.get(c) is not None]
            conditions = [ins.components[0], ins.components[1] if len(ins.components) > 1 else None,
                          f"{ins.verb} {others[0]} block" if others else None]
            rows = [[c for c in conditions if c is not None]]
            frame = prepare_frames(torch.from_numpy(first).permute(2, 0, 1)[None].float() / 255, size)
            with torch.no_grad():
                tokens, mask = world_model.encode_conditions(rows, use_ema=True)
                maps = world_model.grounding_maps(rows, tokens, mask, frame, use_ema=True)[0]  # (S, G, h, w)
            # with grounding_target=roles a relation's map is channel 1 (where the object arrives)
            relation_channel = 1 if getattr(world_model, "grounding_target", "change") == "roles" else 0
            channels = [relation_channel if c == conditions[1] else 0 for c in rows[0]]
            maps = torch.stack([maps[k, ch] for k, ch in enumerate(channels)])  # (S, h, w)
            grid = maps.shape[-1]
            peaks = iter([(int(k) % grid, int(k) // grid) for k in maps.flatten(1).argmax(1)])
            targets = [(TESTS[0], found.get(ins.obj), 1.0),
                       (TESTS[2], found.get(ins.ref) if ins.ref else None, 2.0),
                       (TESTS[1], found.get(others[0]) if others else None, 1.0)]
            for (name, target, radius), condition in zip(targets, conditions):
                if condition is None:
                    continue
                peak = next(peaks)
                if target is not None:
                    hits[name].append(near_cells(peak, target.xy, grid, radius))
                    chances[name].append(chance(target.xy, grid, radius))
                if name == TESTS[2]:
                    destination = detect(np.asarray(env.render_goal(), dtype=np.uint8)).get(ins.obj)
                    if destination is not None:
                        hits[TESTS[3]].append(near_cells(peak, destination.xy, grid, 1.0))
                        chances[TESTS[3]].append(chance(destination.xy, grid, 1.0))
    return {name: {"hits": int(sum(hits[name])), "episodes": len(hits[name]),
                   "rate": sum(hits[name]) / max(len(hits[name]), 1),
                   "chance": float(np.mean(chances[name])) if chances[name] else None} for name in TESTS}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, nargs="+", required=True)
    parser.add_argument("--instructions", default="test_seen,test_unseen")
    parser.add_argument("--seeds", default="1000-1003")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    texts, seeds = parse_instructions(args.instructions), parse_seeds(args.seeds)
    import torch

    torch.manual_seed(0)
    report = {"command": "python benchmarks/tabletop_grounding_maps.py " + shlex.join(argv if argv is not None else sys.argv[1:]),
              "instructions": texts, "seeds": seeds, "checkpoints": {}}
    for checkpoint in args.checkpoint:
        result = score_checkpoint(checkpoint, texts, seeds)
        report["checkpoints"][str(checkpoint)] = result
        print(checkpoint, "  ".join(f"{k}: {v['hits']}/{v['episodes']}" + (f" (chance {v['chance']:.2f})" if v["chance"] is not None else "")
                                    for k, v in result.items()))  # a test no instruction asks for has no chance
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2) + "\n")
    return report


if __name__ == "__main__":
    main()
