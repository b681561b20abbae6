"""Plan alignment of a checkpoint's first plans, beside the no-change plan and the expert's own look-ahead.

    python benchmarks/tabletop_plan_alignment.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
        --instructions test_unseen --episodes-per-instruction 2 --seed 1000 --out outputs/plan_alignment.json

For every episode (each instruction of `--instructions`, episodes ``seed, seed+1, ...``), one plan is made
from the episode's first frame, as lerobot-eval's first re-plan makes it (pre-processor, `select_action`
with the episode seed's generator), and judged by the colour detector
(`lerobot_robodreamer.envs.alignment.plan_alignment`, which reads the video ``[first frame, *plan]``:
the relation in its last frame, the lift against its first). Two reference plans are judged on the same
episodes:

- the no-change plan: the current frame repeated (what a world model that imagines nothing draws);
- the oracle plan: the scripted expert acting from the same state over the same horizon
  (`lerobot_robodreamer.envs.oracle.ExpertLookahead`), i.e. what a perfect world model would draw. A
  perfect plan too short to reach the goal fails the detector too, so the model is read against it.

The horizon is the checkpoint's ``plan_frames`` frames every ``frame_stride`` steps; ``--horizon-frames``
sets the number of frames for the model and the oracle alike (the world model samples any number).

`--out` gets ``{"aligned": k, "plans": n, "reference_aligned": k0, "oracle_aligned": k1, ...}`` with the
rates and their 95 % Wilson intervals, counts per instruction and per relation, every episode's verdicts
(the detector's checks included), the command and the checkpoint. `tabletop_results.py align` scores its
episodes with `score_episode` from here.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import shlex
import sys
import time
from pathlib import Path

from lerobot_robodreamer.envs.layout import LAYOUT_SEEDS

REPO = Path(__file__).resolve().parent.parent
DEFAULT_CHECKPOINT = REPO / "checkpoints" / "robodreamer_tabletop_cpu"


def results_module():
    """benchmarks/tabletop_results.py (its Wilson `rate`), loaded by path as tabletop_oracle_plans.py does."""
    spec = importlib.util.spec_from_file_location("tabletop_results", REPO / "benchmarks" / "tabletop_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def resize_frames(frames, size: int):
    """Frames (H, W, 3) uint8 -> (T, size, size, 3) uint8, bilinear (the detector's frames at one size)."""
    import numpy as np
    from PIL import Image

    return np.stack([np.asarray(Image.fromarray(f).resize((size, size), Image.BILINEAR)) for f in frames])


def parse_instructions(text: str) -> list[str]:
    """`--instructions` (tabletop instructions or split names such as test_unseen, comma-separated) -> the
    instructions, de-duplicated in order. A bad entry is a SystemExit naming it."""
    from lerobot_robodreamer.envs.split import resolve_task

    if text is None or not text.strip(" ,"):
        raise SystemExit(f"--instructions {text!r} lists no instruction; expected e.g. "
                         "'pick red block,move blue block near green block' or a split name such as test_unseen")
    try:
        return [ins.text for ins in resolve_task(",".join(p for p in (s.strip() for s in text.split(",")) if p))]
    except ValueError as err:
        raise SystemExit(f"--instructions {text!r}: {err}") from None


def parse_config_fields(items: list[str]) -> dict:
    """["key=value", ...] -> {key: value}, read as the recipes read config fields (`checkpoint_files.parse_fields`)."""
    spec = importlib.util.spec_from_file_location("checkpoint_files", REPO / "benchmarks" / "recipes" / "checkpoint_files.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.parse_fields(items)


def load_policy(checkpoint: Path, overrides: dict | None = None):
    """A RoboDreamer checkpoint folder -> (policy in eval mode, its pre-processor); a SystemExit naming a
    folder that is not one. `overrides` ({field: value}) change its config before the policy is built."""
    checkpoint = Path(checkpoint)
    missing = [name for name in ("config.json", "model.safetensors") if not (checkpoint / name).is_file()]
    if missing:
        raise SystemExit(f"--checkpoint {str(checkpoint)!r}: not a policy checkpoint folder (no {' or '.join(missing)} in it)")
    import lerobot_policy_robodreamer  # noqa: F401  (registers the policy)
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_policy_robodreamer import RoboDreamerPolicy

    config = None
    if overrides:
        import dataclasses

        from lerobot_policy_robodreamer import RoboDreamerConfig

        config = RoboDreamerConfig.from_pretrained(checkpoint)
        unknown = sorted(k for k in overrides if k not in {f.name for f in dataclasses.fields(config)})
        if unknown:
            raise SystemExit(f"--set {', '.join(unknown)}: not fields of {type(config).__name__} (e.g. guidance_scale, "
                             "component_weights, replan_every)")
        config = dataclasses.replace(config, **overrides)
    policy = RoboDreamerPolicy.from_pretrained(checkpoint, config=config).eval()
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    return policy, pre


def first_plan(policy, pre, batch: dict, seed: int):
    """The policy's first plan from `batch` (one raw observation: camera frame, state, task), sampled with a
    generator seeded by `seed` -> (T, H', W', 3) uint8 (`decode_predicted_latents`)."""
    import torch

    policy.config.save_predicted_video = True
    policy.reset()
    policy.last_predicted_latents = None
    policy.select_action(pre(batch), generator=torch.Generator().manual_seed(seed))
    return policy.decode_predicted_latents(policy.last_predicted_latents)


def score_episode(policy, pre, env, text: str, seed: int, goal_image: bool = False, oracle_maps: bool = False) -> dict:
    """One episode's first plan, judged by the colour detector, beside the no-change and the oracle plans.

    `env` (a `RoboDreamerTabletopEnv` of instruction `text` at the camera's size) is reset with `seed`; the plan
    is sampled with a generator seeded by `seed`. The horizon is ``policy.config.plan_frames`` frames every
    ``frame_stride`` steps, for the model and the oracle alike. `goal_image`: the batch also carries the
    episode's goal frame (`env.render_goal()`), for rows that compose a goal image or sketch (`plan_with`).
    `oracle_maps` (a grounding model only): each language condition's grounding map is replaced by its training
    target computed from the oracle's plan, so the plan shows what the U-Net draws from exact maps.

    Returns ``{"instruction", "seed", "relation", "aligned", "static_plan_aligned", "oracle_aligned",
    "checks": {"model" | "still" | "oracle": the detector's checks}, "displacement": {"model", "oracle", "cosine"}}``.
    The displacement is how far the named block's centroid moved from the first frame to the plan's last frame
    (image widths; None where the detector lost the block), and the cosine of the two motions' directions.
    """
    import numpy as np
    import torch

    from lerobot_robodreamer.envs.alignment import plan_alignment
    from lerobot_robodreamer.envs.oracle import ExpertLookahead
    from lerobot_robodreamer.envs.tasks import parse_task

    cfg = policy.config
    obs, _ = env.reset(seed=seed)
    first = np.asarray(obs["pixels"], dtype=np.uint8)  # (H, W, 3): the detector judges at the camera's size
    size = first.shape[0]
    oracle = ExpertLookahead(env)
    oracle.reset()
    expert_frames = oracle.plan(cfg.plan_frames, cfg.frame_stride)  # the episode is restored exactly afterwards

    frame = torch.from_numpy(first).permute(2, 0, 1).float() / 255
    batch = {cfg.camera_key: frame, "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text}
    if goal_image:
        batch[cfg.goal_image_key] = torch.from_numpy(env.render_goal()).permute(2, 0, 1).float() / 255
    maps = exact_grounding_maps(policy, first, expert_frames, text) if oracle_maps else contextlib.nullcontext()
    with maps:
        plan = first_plan(policy, pre, batch, seed)

    ins = parse_task(text)
    last_frames = {"model": resize_frames([plan[-1]], size)[0], "oracle": resize_frames([expert_frames[-1]], size)[0]}
    verdicts = {"model": plan_alignment(resize_frames([first, *plan], size), ins),
                "still": plan_alignment(np.stack([first, first]), ins),  # reference: nothing moves
                "oracle": plan_alignment(resize_frames([first, *expert_frames], size), ins)}
    return {"instruction": text, "seed": seed, "relation": ins.relation or ins.verb,
            "aligned": bool(verdicts["model"]["aligned"]), "static_plan_aligned": bool(verdicts["still"]["aligned"]),
            "oracle_aligned": bool(verdicts["oracle"]["aligned"]),
            "checks": {name: {k: bool(v) for k, v in verdict["checks"].items()} for name, verdict in verdicts.items()},
            "displacement": block_displacement(first, last_frames, ins.obj)}


@contextlib.contextmanager
def exact_grounding_maps(policy, first, expert_frames, text: str):
    """While open, the world model's grounding maps are its training targets from the oracle's plan: per language
    slot, the logit of `change_map` or of its `role_target` in the target channels; its own maps elsewhere."""
    import numpy as np
    import torch

    from lerobot_robodreamer.grounding import change_map, condition_role, role_target
    from lerobot_robodreamer.planner import prepare_frames

    world_model = policy.planner.world_model
    if not world_model.has_grounding:
        raise SystemExit("--oracle-maps needs a checkpoint with grounding maps (grounding_channels > 0)")
    size = policy.config.image_size
    to_pixels = lambda frames: prepare_frames(torch.from_numpy(np.stack(frames)).permute(0, 3, 1, 2).float() / 255, size)  # noqa: E731
    first_px = to_pixels([first])  # (1, 3, H, W) in [-1, 1]
    future = to_pixels(list(expert_frames)).permute(1, 0, 2, 3)[None]  # (1, 3, T, H, W)
    own = world_model.grounding_maps

    def maps(condition_lists, tokens, mask, frame, use_ema=False):
        out = own(condition_lists, tokens, mask, frame, use_ema=use_ema).clone()  # (B, S, G, h, w)
        grid = out.shape[-1]
        for b, row in enumerate(condition_lists):
            components = [c for c in row if isinstance(c, str)]  # the slots the sampler composes for `text`
            for k, condition in enumerate(row):
                if not isinstance(condition, str):
                    continue
                if world_model.grounding_target == "change":
                    target = change_map(future, first_px, grid)
                else:
                    role = condition_role(condition, text, components)
                    target = role_target(future, first_px, grid, [role])
                out[b, k, : target.shape[1]] = torch.logit(target[0].clamp(1e-4, 1 - 1e-4))
        return out

    world_model.grounding_maps = maps
    try:
        yield
    finally:
        del world_model.grounding_maps  # back to the method


def block_displacement(first, last_frames: dict, colour: str) -> dict:
    """How far (image widths) and which way a block moved from `first` to each of `last_frames` (same size)."""
    import numpy as np

    from lerobot_robodreamer.envs.alignment import detect

    start = detect(first).get(colour)
    moves = {}
    for name, frame in last_frames.items():
        end = detect(frame).get(colour)
        moves[name] = None if start is None or end is None else np.subtract(end.xy, start.xy)
    out = {name: None if v is None else round(float(np.linalg.norm(v)), 4) for name, v in moves.items()}
    a, b = moves.get("model"), moves.get("oracle")
    norms = None if a is None or b is None else float(np.linalg.norm(a) * np.linalg.norm(b))
    out["cosine"] = round(float(a @ b) / norms, 3) if norms else None
    return out


def displacement_summary(rows: list[dict]) -> dict:
    """Median block displacement of the model's and the oracle's plans, and how many model plans moved the block at
    least half as far as the oracle's, in about its direction (cosine > 0.7), over the episodes where both were seen."""
    import numpy as np

    both = [r["displacement"] for r in rows if r.get("displacement") and r["displacement"]["cosine"] is not None]
    if not both:
        return {"episodes": 0}
    return {"episodes": len(both),
            "median_model": round(float(np.median([d["model"] for d in both])), 4),
            "median_oracle": round(float(np.median([d["oracle"] for d in both])), 4),
            "moved_half_the_oracles_way": sum(d["model"] >= 0.5 * d["oracle"] and d["cosine"] > 0.7 for d in both)}


COUNTS = (("aligned", "aligned"), ("reference_aligned", "static_plan_aligned"), ("oracle_aligned", "oracle_aligned"))


def counts(rows: list[dict]) -> dict:
    """Episode rows -> {"plans": n, "aligned": k, "reference_aligned": k0, "oracle_aligned": k1}."""
    return {"plans": len(rows), **{name: sum(r[key] for r in rows) for name, key in COUNTS}}


def summarise(rows: list[dict]) -> dict:
    """The report's counts: overall (with Wilson intervals), per instruction and per relation."""
    tr = results_module()
    total = counts(rows)
    n = total["plans"]
    groups = {}
    for field in ("instruction", "relation"):
        by = {}
        for r in rows:
            by.setdefault(r[field], []).append(r)
        groups[f"per_{field}"] = {k: counts(v) for k, v in by.items()}
    return {**total,
            "rates": {"model": tr.rate(total["aligned"], n), "reference": tr.rate(total["reference_aligned"], n),
                      "oracle": tr.rate(total["oracle_aligned"], n)},
            # the target: the model's alignment as a fraction of the oracle's, on the same episodes
            "model_over_oracle": total["aligned"] / total["oracle_aligned"] if total["oracle_aligned"] else None,
            "block_displacement": displacement_summary(rows),
            **groups}


def add_episode_arguments(ap: argparse.ArgumentParser) -> None:
    """--checkpoint, --instructions, --episodes-per-instruction and --seed: which episodes of which checkpoint
    (shared by the diagnostics that play tabletop episodes, e.g. tabletop_action_agreement.py)."""
    ap.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT, help="a RoboDreamer checkpoint folder")
    ap.add_argument("--instructions", required=True,
                    help="comma-separated tabletop instructions or split names (train, test_seen, test_unseen)")
    ap.add_argument("--episodes-per-instruction", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1000, help="reset seed of each instruction's first episode (episode k: seed+k)")
    ap.add_argument("--layout-seed", choices=LAYOUT_SEEDS, default="episode",
                    help="the env's layout_seed: 'episode' (the recorded benchmark: colour-swapped instructions share a "
                         "seed's geometry) or 'instruction' (every instruction its own layouts)")


def tabletop_episodes(texts: list[str], episodes_per_instruction: int, seed: int, image_size: int,
                      layout_seed: str = "episode"):
    """Yield (env, instruction, seed) for every episode: episodes seed, seed+1, ... of each instruction, on one
    `RoboDreamerTabletopEnv` per instruction (closed after its episodes); the caller resets it."""
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv

    for text in texts:
        env = RoboDreamerTabletopEnv(task=text, image_size=image_size, layout_seed=layout_seed)
        try:
            for k in range(episodes_per_instruction):
                yield env, text, seed + k
        finally:
            env.close()


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_episode_arguments(ap)
    ap.add_argument("--horizon-frames", type=int, default=None,
                    help="plan frames for the model and the oracle alike (default: the checkpoint's plan_frames)")
    ap.add_argument("--guidance-scale", type=float, default=None, help="override the checkpoint's")
    ap.add_argument("--inference-steps", type=int, default=None, help="DDIM steps; override the checkpoint's")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a config field set before the policy is built (repeatable), e.g. component_weights=(1,2)")
    ap.add_argument("--oracle-maps", action="store_true",
                    help="grounding models: replace each language condition's map by its target from the oracle's plan")
    ap.add_argument("--out", type=Path, required=True, help="the report (JSON)")
    args = ap.parse_args(argv)
    if args.episodes_per_instruction < 1:
        raise SystemExit(f"--episodes-per-instruction {args.episodes_per_instruction}: must be at least 1")
    if args.horizon_frames is not None and args.horizon_frames < 1:
        raise SystemExit(f"--horizon-frames {args.horizon_frames}: must be at least 1")
    if args.inference_steps is not None and args.inference_steps < 1:
        raise SystemExit(f"--inference-steps {args.inference_steps}: must be at least 1")
    texts = parse_instructions(args.instructions)
    overrides = parse_config_fields(args.set)
    policy, pre = load_policy(args.checkpoint, overrides)

    import torch

    cfg = policy.config
    cfg.plan_with = ("language",)  # the composed language components; no goal image is given
    if args.horizon_frames is not None:
        cfg.plan_frames = args.horizon_frames  # read at every plan (the U-Net samples any number of frames)
    if args.guidance_scale is not None:
        cfg.guidance_scale = args.guidance_scale
    if args.inference_steps is not None:
        cfg.num_inference_steps = args.inference_steps
    torch.manual_seed(0)
    size = cfg.image_features[cfg.camera_key].shape[-1]
    start, rows = time.time(), []
    for env, text, seed in tabletop_episodes(texts, args.episodes_per_instruction, args.seed, size, args.layout_seed):
        rows.append(score_episode(policy, pre, env, text, seed, oracle_maps=args.oracle_maps))
        r = rows[-1]
        print(f"{text:<45} seed {r['seed']}: model {'+' if r['aligned'] else '-'}  "
              f"no-change {'+' if r['static_plan_aligned'] else '-'}  oracle {'+' if r['oracle_aligned'] else '-'}", flush=True)
    ckpt = args.checkpoint.resolve()
    report = {**summarise(rows),
              "command": shlex.join(["python", "benchmarks/tabletop_plan_alignment.py", *(sys.argv[1:] if argv is None else argv)]),
              "checkpoint": str(ckpt.relative_to(REPO)) if ckpt.is_relative_to(REPO) else str(ckpt),
              "instructions": texts, "episodes_per_instruction": args.episodes_per_instruction, "seed": args.seed, "layout_seed": args.layout_seed,
              "horizon_frames": cfg.plan_frames, "frame_stride": cfg.frame_stride, "horizon_steps": cfg.plan_frames * cfg.frame_stride,
              "overrides": overrides, "plan_with": list(cfg.plan_with), "oracle_maps": args.oracle_maps, "guidance_scale": cfg.guidance_scale, "num_inference_steps": cfg.num_inference_steps,
              "seconds": round(time.time() - start, 1), "episodes": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    n, rates = report["plans"], report["rates"]
    for label, key, plan in (("model", "aligned", "model"), ("no-change", "reference_aligned", "reference"),
                             ("oracle", "oracle_aligned", "oracle")):
        r = rates[plan]
        print(f"{label:>9}: {report[key]}/{n} aligned ({100 * r['rate']:.0f} %, 95 % CI {100 * r['ci95'][0]:.0f}-{100 * r['ci95'][1]:.0f} %)")
    oracle_rate = rates["oracle"]["rate"]
    print(f"horizon {cfg.plan_frames} frames x stride {cfg.frame_stride} = {cfg.plan_frames * cfg.frame_stride} steps: the oracle is "
          f"aligned in {100 * oracle_rate:.0f} % of the episodes ({'at least' if oracle_rate >= 0.7 else 'below'} the 70 % a horizon needs)")
    print(f"wrote {args.out} ({report['seconds']} s)")
    return report


if __name__ == "__main__":
    main()
