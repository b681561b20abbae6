"""Does the world model read the instruction? Its denoising error with the true and with counterfactual ones.

    robodreamer-make-demos --split test_unseen --episodes 64 --seed 5000 --image-size 64 --no-video \
        --output outputs/grounding/test_unseen
    python benchmarks/tabletop_grounding_probe.py --data outputs/grounding/test_unseen \
        --checkpoint <checkpoint> [<checkpoint> ...] --out benchmarks/results/grounding_cpu/test_unseen.json

Sampling a plan and scoring it (`tabletop_oracle_plans.py --plan-error`) mixes what the world model knows
with the sampler's noise; 32 plans resolve a gain of about 0.005. This probe asks the trained objective
directly: on clips of held-out demonstrations (the current frame and the plan's future frames), it
computes each checkpoint's per-sample denoising error (v-MSE of the composed prediction, EMA weights,
the conditions averaged as in training) with the true instruction, and again with the *same* noise and
diffusion step under a counterfactual condition:

- ``object``: the moved block's colour changed (``move red block near blue block`` -> ``move green ...``);
  for a composed model this changes the verb-phrase component;
- ``reference``: the reference block's colour changed (instructions with a reference only); for a
  composed model this changes only the relation component;
- ``instruction``: another clip's instruction (a random pairing);
- ``none``: the learned null condition (the unconditional model).

The gap, counterfactual error minus true error, is paired per clip, so it resolves small effects. A model
that ignores the instruction has gaps of zero; one that uses it does worse under a wrong instruction.
Gaps are reported with a 95 % interval, relative to the true error, and split by noise level (diffusion
step in the lower, middle and upper third of the schedule). Measures; asserts nothing.

``--goal-image`` (models trained with the goal-image component) asks the same of the goal image, the
episode's last frame, which shows where the block ends up: the true error is that of the goal image
alone, and the counterfactuals are ``goal_current`` (the current frame given as the goal: the scene
kept, the destination removed), ``goal_other`` (another episode's goal), ``language`` (the instruction's
components instead of the goal), ``language_and_goal`` (both composed, as the sampler does) and ``none``.
It separates "the U-Net cannot draw where a block goes" from "the text pathway does not say where".
``--goal-sketch`` asks it of the goal sketch: the same images, each made into the model's sketch input
exactly as in training (Canny at the demonstrations' resolution, then resized; the policy's own
`_goal_inputs`), so ``goal_current`` is the current frame's sketch.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import random
import sys
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "benchmarks"))

from tabletop_idm_probe import load_demos  # noqa: E402

COUNTERFACTUALS = ("object", "reference", "instruction", "none")
GOAL_COUNTERFACTUALS = ("goal_current", "goal_other", "language", "language_and_goal", "none")


def sample_clips(demos: dict, stride: int, plan_frames: int, n: int, seed: int) -> dict:
    """`n` clips whose whole window (t, t+stride, ..., t+stride*plan_frames) lies in one episode.

    Returns first (n, C, H, W), future (n, C, T, H, W), texts (n instructions), start (n,) frame rows,
    episode (n,), goal (n, C, H, W): the last frame of the clip's episode (the goal image of training),
    and goal_row (n,): that frame's row.
    """
    episode = demos["episode"]
    span = stride * plan_frames
    starts = torch.arange(max(0, len(episode) - span))
    starts = starts[episode[starts + span] == episode[starts]]
    if len(starts) == 0:
        raise ValueError(f"No episode is longer than a plan's window of {span} steps (stride {stride} x {plan_frames} frames).")
    g = torch.Generator().manual_seed(seed)
    pick = starts[torch.randperm(len(starts), generator=g)[:n]]
    frames = demos["frames"]
    future = torch.stack([frames[pick + stride * k] for k in range(1, plan_frames + 1)], dim=2)
    texts = [demos["tasks"][int(demos["task_index"][i])] for i in pick]
    rows = torch.arange(len(episode))
    last_row = torch.zeros(int(episode.max()) + 1, dtype=torch.long).scatter_reduce(0, episode, rows, "amax")
    goal_row = last_row[episode[pick]]
    return {"first": frames[pick], "future": future, "texts": texts, "start": pick, "episode": episode[pick],
            "goal": frames[goal_row], "goal_row": goal_row}


def counterfactual(text: str, kind: str, rng: random.Random, others: list[str] | None = None) -> str | None:
    """The instruction `text` changed by `kind` (see the module docstring); ``None`` where it does not apply
    (``reference`` of an instruction without one) and for ``none`` (the null condition)."""
    from lerobot_robodreamer.envs.tasks import COLOR_WORDS, parse_task

    if kind == "none":
        return None
    if kind == "instruction":
        choices = [o for o in (others or []) if o != text]
        if not choices:
            raise ValueError(f"counterfactual 'instruction' of {text!r} needs other instructions to choose from.")
        return rng.choice(choices)
    ins = parse_task(text)
    used = {ins.obj, ins.ref}
    free = [c for c in COLOR_WORDS if c not in used]
    if kind == "object":
        return dataclasses.replace(ins, obj=rng.choice(free)).text
    if kind == "reference":
        return None if ins.ref is None else dataclasses.replace(ins, ref=rng.choice(free)).text
    raise ValueError(f"Unknown counterfactual {kind!r}: expected one of {COUNTERFACTUALS}.")


def paired_noise(world_model, clips: dict, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The noise ``(n, C, T, H, W)`` and diffusion steps ``(n,)`` every condition of a probe is scored with;
    one function, so that the instruction and goal probes of one seed pair clip by clip."""
    g = torch.Generator().manual_seed(seed)
    noise = torch.randn(world_model.diffused_shape(clips["future"].shape), generator=g)
    return noise, torch.randint(0, world_model.scheduler.config.num_train_timesteps, (len(clips["texts"]),), generator=g)


def goal_token_stats(world_model, clips: dict, n: int = 16, modality: str = "goal_image") -> dict:
    """RMS of the condition tokens the U-Net is given (EMA weights), and their spread across the first `n`
    clips: the goal modality's tokens against the null token's and the language components' (the first
    component of each clip; its colour varies). A goal whose tokens barely vary is a second null token."""
    from lerobot_robodreamer.conditioning import GoalRef
    from lerobot_robodreamer.language import parse_instruction

    texts = clips["texts"][:n]
    goal, _ = world_model.encode_conditions([[GoalRef(modality, j)] for j in range(len(texts))], use_ema=True,
                                            goals={modality: goal_inputs(clips, modality)[0][:n]})
    text, mask = world_model.encode_conditions([[world_model.conditions_for(x, parse_instruction(x))[0]] for x in texts],
                                               use_ema=True)
    null, _ = world_model.encode_conditions([[None]], use_ema=True)
    rms = lambda x: x.pow(2).mean().sqrt().item()  # noqa: E731
    goal, text = goal[:, 0], text[:, 0] * mask[:, 0, :, None]  # padded text tokens count as zeros
    return {"clips": len(texts), "goal_rms": rms(goal), "goal_spread": rms(goal - goal.mean(0)),
            "text_rms": rms(text[mask[:, 0]]), "text_spread": rms(text - text.mean(0)), "null_rms": rms(null[0, 0, 0])}


def paired_gap(diff: torch.Tensor, reference: float) -> dict:
    n = len(diff)
    ci = 1.96 * diff.std().item() / n**0.5 if n > 1 else float("nan")
    rel = (lambda x: x / reference) if reference else (lambda x: float("nan"))
    return {"n": n, "gap": diff.mean().item(), "ci95": ci, "relative": rel(diff.mean().item()), "ci95_relative": rel(ci)}


def probe_world_model(world_model, clips: dict, seed: int, batch_size: int = 32, guidance_scale: float = 1.0,
                      whole_sentence: bool = False) -> dict:
    """True-instruction error and the paired gap of every counterfactual, overall and per noise third.

    guidance_scale: 1 scores the composed prediction (the product of experts trained by eq. 4); the
    recipe's sampling scale (3) scores what the DDIM sampler is given, where the null condition's gap is 0.
    whole_sentence: condition a composed model on the whole instruction (one condition, which its hybrid
    objective also trains) instead of its components: separates what composition does from what the
    text pathway has learned.
    """
    from lerobot_robodreamer.language import parse_instruction

    n = len(clips["texts"])
    noise, t = paired_noise(world_model, clips, seed)
    steps = world_model.scheduler.config.num_train_timesteps
    rng = random.Random(seed)

    def conditions(text: str | None) -> list:
        if text is None:
            return [None]
        return [text] if whole_sentence else world_model.conditions_for(text, parse_instruction(text))

    def errors(texts: list[str | None]) -> torch.Tensor:
        out = []
        for s in range(0, n, batch_size):
            sl = slice(s, s + batch_size)
            out.append(world_model.denoising_error(clips["future"][sl], clips["first"][sl],
                                                   [conditions(x) for x in texts[sl]], noise[sl], t[sl],
                                                   guidance_scale=guidance_scale))
        return torch.cat(out)

    true = errors(clips["texts"])
    reference = true.mean().item()
    result = {"guidance_scale": guidance_scale, "whole_sentence": whole_sentence, "true_error": reference, "gaps": {}}
    thirds = {"low": t < steps // 3, "mid": (t >= steps // 3) & (t < 2 * steps // 3), "high": t >= 2 * steps // 3}
    for kind in COUNTERFACTUALS:
        changed = [counterfactual(x, kind, rng, clips["texts"]) for x in clips["texts"]]
        if kind == "none":  # None is the null condition itself
            applies, diff = torch.ones(n, dtype=torch.bool), errors(changed) - true
        else:  # None: the counterfactual does not apply to that clip (no reference block)
            applies = torch.tensor([c is not None for c in changed])
            diff = errors([c if c is not None else x for c, x in zip(changed, clips["texts"])]) - true
        gap = paired_gap(diff[applies], reference)
        gap["by_noise"] = {name: paired_gap(diff[applies & sel], reference) for name, sel in thirds.items() if (applies & sel).sum() > 1}
        result["gaps"][kind] = gap
    return result


def other_episode_rows(episode: torch.Tensor, seed: int) -> torch.Tensor:
    """For each clip, a random clip of a different episode ``(n,)``: whose goal is the ``goal_other`` one."""
    g = torch.Generator().manual_seed(seed)
    out = []
    for e in episode.tolist():
        choices = (episode != e).nonzero().flatten()
        if len(choices) == 0:
            raise ValueError("counterfactual 'goal_other' needs clips of at least two episodes.")
        out.append(int(choices[torch.randint(len(choices), (1,), generator=g)]))
    return torch.tensor(out)


def goal_inputs(clips: dict, modality: str) -> tuple[torch.Tensor, torch.Tensor]:
    """The model inputs of `modality` for each clip's goal and for its current frame ``(n, C, S, S)``: the
    frames themselves for ``goal_image``; for ``goal_sketch`` what `add_goal_sketches` made of them."""
    if modality == "goal_image":
        return clips["goal"], clips["first"]
    if "goal_sketch" not in clips:
        raise ValueError(f"probing {modality!r} needs the clips' sketches (add_goal_sketches); the clips have {sorted(clips)}.")
    return clips["goal_sketch"], clips["current_sketch"]


def add_goal_sketches(clips: dict, native_frames: torch.Tensor, to_inputs) -> dict:
    """`clips` plus ``goal_sketch`` and ``current_sketch``: `to_inputs` (images ``(n, 3, H, W)`` in [0, 1] at
    the demonstrations' resolution -> ``{modality: input}``, the policy's `_goal_inputs`) applied to the
    goal and current frames of `native_frames` ``(N, 3, H, W)`` in [-1, 1], so Canny sees what training saw."""
    goal_rows, first_rows = clips["goal_row"], clips["start"]
    sketch = lambda rows: to_inputs((native_frames[rows] + 1) / 2)["goal_sketch"]  # noqa: E731
    return {**clips, "goal_sketch": sketch(goal_rows), "current_sketch": sketch(first_rows)}


def probe_goal(world_model, clips: dict, seed: int, batch_size: int = 32, guidance_scale: float = 1.0,
               modality: str = "goal_image") -> dict:
    """The goal component's error and the paired gaps of `GOAL_COUNTERFACTUALS` (module docstring), for
    ``goal_image`` or ``goal_sketch`` (`goal_inputs`).

    Same noise and diffusion steps as `probe_world_model` with the same seed, so its language errors are
    comparable clip by clip. Needs a world model trained with that goal component.
    """
    from lerobot_robodreamer.conditioning import GoalRef
    from lerobot_robodreamer.language import parse_instruction

    if modality not in getattr(world_model, "goal_modalities", ()):
        raise ValueError(f"--{modality.replace('_', '-')} needs a world model trained with the {modality} component "
                         f"(--policy.goal_modalities=[{modality}]); this one has {getattr(world_model, 'goal_modalities', ())}.")
    n = len(clips["texts"])
    noise, t = paired_noise(world_model, clips, seed)
    goal, current = goal_inputs(clips, modality)
    other = goal[other_episode_rows(clips["episode"], seed)]

    def errors(goal_images: torch.Tensor | None, language: bool = False, goal: bool = True) -> torch.Tensor:
        out = []
        for s in range(0, n, batch_size):
            sl = slice(s, s + batch_size)
            conds = []
            for j, text in enumerate(clips["texts"][sl]):
                row = world_model.conditions_for(text, parse_instruction(text)) if language else []
                conds.append(row + [GoalRef(modality, j)] if goal else row or [None])
            goals = {modality: goal_images[sl]} if goal else None
            out.append(world_model.denoising_error(clips["future"][sl], clips["first"][sl], conds, noise[sl], t[sl],
                                                   goals=goals, guidance_scale=guidance_scale))
        return torch.cat(out)

    true = errors(goal)
    reference = true.mean().item()
    changed = {"goal_current": errors(current), "goal_other": errors(other),
               "language": errors(None, language=True, goal=False),
               "language_and_goal": errors(goal, language=True), "none": errors(None, goal=False)}
    # How far each counterfactual moves the model's input: a gap near zero with a large input change is a
    # model that ignores the goal, not a goal input (e.g. a resized sketch) that lost the destination.
    input_change = {"goal_current": (goal - current).abs().mean().item(), "goal_other": (goal - other).abs().mean().item()}
    return {"guidance_scale": guidance_scale, "condition": modality, "true_error": reference,
            "input_change_l1": input_change,
            "gaps": {kind: paired_gap(changed[kind] - true, reference) for kind in GOAL_COUNTERFACTUALS}}


def native_resolution(root: Path) -> int:
    """The side of the demonstrations' stored frames (``observation.image``), from the dataset's info.json."""
    feature = json.loads((Path(root) / "meta" / "info.json").read_text())["features"]["observation.image"]
    return int(feature["shape"][feature["names"].index("height")])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", type=Path, nargs="+", required=True)
    ap.add_argument("--data", type=Path, required=True, help="a robodreamer-make-demos dataset root (held-out demonstrations)")
    ap.add_argument("--samples", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--guidance-scale", type=float, default=1.0, help="1: the composed prediction; 3: the recipe's sampling")
    ap.add_argument("--whole-sentence", action="store_true", help="condition composed models on the whole instruction")
    ap.add_argument("--goal-image", action="store_true", help="probe the goal-image component instead of the instruction")
    ap.add_argument("--goal-sketch", action="store_true", help="probe the goal-sketch component instead of the instruction")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    if args.goal_image and args.goal_sketch:
        ap.error("--goal-image and --goal-sketch probe one goal component each; give one of them")

    from lerobot_policy_robodreamer import RoboDreamerPolicy
    from lerobot_policy_robodreamer.processor_robodreamer import GOAL_IMAGE_KEY

    report = {"data": str(args.data), "samples": args.samples, "seed": args.seed, "guidance_scale": args.guidance_scale,
              "whole_sentence": args.whole_sentence, "goal_image": args.goal_image, "goal_sketch": args.goal_sketch,
              "command": " ".join(["python", *sys.argv]), "checkpoints": {}}
    loaded: dict = {}  # the demonstrations per image size, and at their own resolution ("native")
    for path in args.checkpoint:
        start = time.time()
        policy = RoboDreamerPolicy.from_pretrained(path).eval()
        cfg = policy.config
        if cfg.image_size not in loaded:
            loaded[cfg.image_size] = load_demos(args.data, cfg.image_size)
        clips = sample_clips(loaded[cfg.image_size], cfg.frame_stride, cfg.plan_frames, args.samples, args.seed)
        modality = "goal_sketch" if args.goal_sketch else "goal_image" if args.goal_image else None
        if modality == "goal_sketch":
            if "native" not in loaded:
                loaded["native"] = load_demos(args.data, native_resolution(args.data))
            with torch.no_grad():
                clips = add_goal_sketches(clips, loaded["native"]["frames"],
                                          lambda images: policy._goal_inputs({GOAL_IMAGE_KEY: images}))
        if modality:
            result = probe_goal(policy.planner.world_model, clips, args.seed, guidance_scale=args.guidance_scale, modality=modality)
            result["token_stats"] = goal_token_stats(policy.planner.world_model, clips, modality=modality)
        else:
            result = probe_world_model(policy.planner.world_model, clips, args.seed, guidance_scale=args.guidance_scale,
                                       whole_sentence=args.whole_sentence)
        result.update(composition=cfg.composition, goal_modalities=list(cfg.goal_modalities), clips=len(clips["texts"]),
                      seconds=round(time.time() - start, 1))
        report["checkpoints"][str(path)] = result
        gaps = "  ".join(f"{k} {100 * v['relative']:+.1f} +- {100 * v['ci95_relative']:.1f}% ({v['gap']:+.5f} +- {v['ci95']:.5f})"
                         for k, v in result["gaps"].items())
        print(f"{path}: true error {result['true_error']:.5f}; {gaps}", flush=True)
        if args.out:  # after every checkpoint: a long probe keeps what it measured
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
