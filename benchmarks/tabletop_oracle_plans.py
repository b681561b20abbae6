"""Which learned part fails? A RoboDreamer checkpoint's inverse dynamics run closed loop on oracle plans.

    python benchmarks/tabletop_oracle_plans.py --checkpoint checkpoints/robodreamer_tabletop_cpu \
        --plans oracle model --recipe cpu --out benchmarks/results/tabletop_oracle_plans_cpu.json

For every evaluation episode of the recipe (its instructions per set, episodes per instruction, seeds
from its eval seed), the policy acts as in lerobot-eval (pre-processor, action queue, re-plan every
`replan_every` steps, post-processor) with the plan coming from:
- ``oracle``: the scripted expert's look-ahead from the current state (`lerobot_robodreamer.envs.oracle`),
  i.e. a perfect video model; success is then the ceiling the inverse dynamics and re-planning allow;
- ``model``: the checkpoint's own diffusion plans (the policy unchanged; a control for this loop,
  comparable with lerobot-eval's numbers for the same checkpoint);
- ``expert``: the expert's own actions, no learning at all (the benchmark's ceiling, 100 % by design).
Reports success (95 % Wilson) and best progress per set. Not a method of the paper; a diagnostic.

``--plan-error`` also scores the checkpoint's first plan of every episode against the oracle plan from the
same state: mean squared error per plan frame ([-1, 1] pixels), over the whole frame and over the pixels
the oracle changes (where the motion is), next to the same error of a no-change plan (the current frame
repeated). A video model that learned the dynamics beats the no-change plan on the changed pixels.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import functools
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from lerobot_robodreamer.envs.layout import LAYOUT_SEEDS
from lerobot_robodreamer.envs.world import DEFAULT_GRASP_RULE, GRASP_RULES

REPO = Path(__file__).resolve().parent.parent


def results_module():
    spec = importlib.util.spec_from_file_location("tabletop_results", REPO / "benchmarks" / "tabletop_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def oracle_video(frames: np.ndarray, size: int) -> torch.Tensor:
    """Look-ahead frames (T, H, W, 3) uint8 -> a plan as the world model returns it, (1, 3, T, size, size) in [-1, 1]."""
    from lerobot_robodreamer.planner import prepare_frames

    video = torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255  # (T, 3, H, W)
    return prepare_frames(video, size).transpose(0, 1)[None]


@contextlib.contextmanager
def oracle_planning(policy):
    """Within it, `hand(video)` makes the policy's re-plans follow `video` ((1, 3, T, S, S), an oracle plan) instead of
    a world-model sample, one plan per re-plan, so the plan verifier has nothing to choose among. On exit the world
    model's own sampler and the config's `plan_samples` come back, so a later episode plans as the checkpoint says."""
    world_model, cfg = policy.planner.world_model, policy.config
    samples = cfg.plan_samples

    def hand(video: torch.Tensor) -> None:
        world_model.sample = lambda *a, _v=video, **k: _v
        cfg.plan_samples = 1

    try:
        yield hand
    finally:
        vars(world_model).pop("sample", None)
        cfg.plan_samples = samples


def parse_degrade(spec: str) -> tuple[str, float]:
    """``noise:SIGMA``, ``blur:SIGMA``, ``autoencoder`` or ``autoencoder:DIR`` -> (kind, sigma); anything else is a
    ValueError naming the spec."""
    if spec == "autoencoder":
        return "autoencoder", 1.0
    if spec.startswith("autoencoder:"):
        root = Path(spec.partition(":")[2])
        if not (root / "config.json").is_file():
            raise ValueError(f"--degrade {spec!r}: {str(root)!r} is not an autoencoder directory (no config.json); "
                             "expected one written by robodreamer-train-autoencoder --output DIR")
        return "autoencoder", 1.0
    kind, _, value = spec.partition(":")
    try:
        amount = float(value)
    except ValueError:
        amount = -1.0
    if kind not in ("noise", "blur") or not amount >= 0:
        raise ValueError(f"--degrade {spec!r}: expected noise:SIGMA or blur:SIGMA with SIGMA >= 0, e.g. noise:0.1 or blur:1.0, "
                         "or autoencoder (a latent checkpoint's own encode-decode round trip), or autoencoder:DIR (another's)")
    return kind, amount


@functools.lru_cache(maxsize=4)
def autoencoder_at(path: str):
    """The frozen `FrameAutoencoder` saved at `path` by robodreamer-train-autoencoder, its architecture read from there."""
    from lerobot_robodreamer.frame_autoencoder import FrameAutoencoder

    config = json.loads((Path(path) / "config.json").read_text())
    return FrameAutoencoder(tuple(config["block_out_channels"]), config["latent_channels"], config["sample_size"], path=path)


def degrade_plan(video: torch.Tensor, spec: str, generator: torch.Generator, autoencoder=None) -> torch.Tensor:
    """An oracle plan (1, 3, T, S, S) in [-1, 1] made imperfect: ``noise:SIGMA`` adds Gaussian pixel noise of
    that standard deviation (on the [-1, 1] scale), ``blur:SIGMA`` a Gaussian blur of that width in pixels,
    ``autoencoder`` the round trip through a latent world model's frozen autoencoder (the best its plans can be),
    ``autoencoder:DIR`` through the one saved at DIR instead (another latent's ceiling, e.g. a finer grid)."""
    import torchvision.transforms.functional as TF

    kind, amount = parse_degrade(spec)
    if kind == "autoencoder":
        if spec != "autoencoder":  # autoencoder:DIR
            autoencoder = autoencoder_at(spec.partition(":")[2])
        if autoencoder is None:
            raise ValueError("--degrade autoencoder needs a latent world model's checkpoint (latent_world_model=true).")
        return autoencoder.decode_video(autoencoder.encode_video(video))
    if amount == 0:
        return video
    if kind == "noise":
        return (video + amount * torch.randn(video.shape, generator=generator)).clamp(-1, 1)
    frames = video[0].transpose(0, 1)  # (T, 3, S, S)
    size = min(2 * int(3 * amount + 0.5) + 1, 2 * (frames.shape[-1] // 2) - 1)  # +-3 sigma, within the frame
    return TF.gaussian_blur(frames, [size, size], [amount, amount]).transpose(0, 1)[None]


def run_episode(policy, pre, post, text: str, seed: int, plans: str, image_size: int, degrade: str | None = None,
                open_gripper: bool = False, layout_seed: str = "episode", grasp_rule: str = DEFAULT_GRASP_RULE) -> dict:
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.oracle import ExpertLookahead
    from lerobot_robodreamer.envs.tasks import failure_reason

    cfg = policy.config
    env = RoboDreamerTabletopEnv(task=text, image_size=image_size, reward_type="progress", layout_seed=layout_seed,
                                 grasp_rule=grasp_rule)
    with contextlib.closing(env), oracle_planning(policy) as hand_plan:
        obs, _ = env.reset(seed=seed)
        oracle = ExpertLookahead(env)
        oracle.reset()
        policy.reset()
        generator = torch.Generator().manual_seed(seed)
        best, success, steps, plan_mse = 0.0, False, 0, []
        degrade_generator = torch.Generator().manual_seed(seed + 1)
        for steps in range(1, env._max_episode_steps + 1):
            if plans == "expert":
                action = oracle.expert.act()
            else:
                if plans == "oracle" and policy.plans_next_step():  # a re-plan: hand the IDM the expert's future
                    video = oracle_video(oracle.plan(cfg.plan_frames, cfg.frame_stride), cfg.image_size)
                    if degrade:
                        imperfect = degrade_plan(video, degrade, degrade_generator,
                                                 getattr(policy.planner.world_model, "autoencoder", None))
                        plan_mse.append(float((imperfect - video).pow(2).mean()))
                        video = imperfect
                    hand_plan(video)
                frame = torch.from_numpy(obs["pixels"]).permute(2, 0, 1).float() / 255
                batch = pre({cfg.camera_key: frame, "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text})
                action = post(policy.select_action(batch, generator=generator))
                action = np.asarray(action.detach().cpu().numpy(), dtype=np.float32).reshape(-1)
                if open_gripper:  # --open-gripper-verbs: the gripper command held open (<= 0), the arm as learned
                    action[-1] = -1.0
                oracle.track()  # the expert's phase follows the real episode, whatever acted
            obs, reward, terminated, truncated, info = env.step(action)
            best = max(best, float(reward))
            if info["is_success"]:
                success = True
            if terminated or truncated:
                break
        out = {"instruction": text, "seed": seed, "success": success, "best_progress": best, "steps": steps,
               "failure": None if success else failure_reason(env.instruction, env.scene_state())}  # at the episode's end
        if degrade:
            out["plan_mse"] = float(np.mean(plan_mse))  # degraded vs exact oracle plan, [-1, 1] pixels
        return out


def parse_instructions(text: str) -> list[str]:
    """'--instructions' (instructions or split names, comma-separated) -> the tabletop instructions.

    An unknown instruction is a ValueError naming it and the expected forms (`resolve_task`)."""
    from lerobot_robodreamer.envs.split import resolve_task

    if not text.strip(" ,"):
        raise ValueError(f"--instructions {text!r} lists no instruction; expected e.g. 'pick red block,push blue block near green block'.")
    return [ins.text for ins in resolve_task(text.strip(" ,"))]


def plan_error(policy, pre, text: str, seed: int, image_size: int, layout_seed: str = "episode") -> dict:
    """The first plan of an episode vs the oracle plan: MSE per frame, all pixels and the oracle's changed ones."""
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.oracle import ExpertLookahead
    from lerobot_robodreamer.planner import prepare_frames

    cfg = policy.config
    env = RoboDreamerTabletopEnv(task=text, image_size=image_size, layout_seed=layout_seed)
    try:
        obs, _ = env.reset(seed=seed)
        oracle = ExpertLookahead(env)
        oracle.reset()
        target = oracle_video(oracle.plan(cfg.plan_frames, cfg.frame_stride), cfg.image_size)[0]  # (3, T, S, S)
        frame = torch.from_numpy(obs["pixels"]).permute(2, 0, 1).float() / 255
        batch = pre({cfg.camera_key: frame, "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text})
        cfg.save_predicted_video = True
        policy.reset()
        policy.select_action(batch, generator=torch.Generator().manual_seed(seed))
        plan = policy.last_predicted_latents[0].float()  # (3, T, S, S) in [-1, 1]
        still = prepare_frames(frame, cfg.image_size)[:, None].expand_as(target)  # the no-change plan
        moved = (target - still).abs().amax(0, keepdim=True) > 0.1  # (1, T, S, S): where the oracle changes
        out = {"instruction": text, "seed": seed}
        for name, video in (("model", plan), ("no_change", still)):
            err = (video - target).pow(2)  # (3, T, S, S)
            out[name] = {"mse": err.mean(dim=(0, 2, 3)).tolist(),
                         "mse_changed": [(err[:, t][moved[:, t].expand(3, -1, -1)].mean().item() if moved[:, t].any() else None)
                                         for t in range(err.shape[1])]}
        return out
    finally:
        env.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", type=Path, default=REPO / "checkpoints" / "robodreamer_tabletop_cpu")
    ap.add_argument("--plans", nargs="*", choices=["oracle", "model", "expert"], default=["oracle", "expert"],
                    help="closed-loop runs; none (--plans with no value) for --plan-error alone")
    ap.add_argument("--recipe", default="cpu", help="its eval section gives the instructions, episodes and seed")
    ap.add_argument("--episodes-per-instruction", type=int, default=None, help="override the recipe's")
    ap.add_argument("--instructions", default=None,
                    help="comma-separated instructions that replace the recipe's (one set, named 'custom')")
    ap.add_argument("--seed", type=int, default=None, help="reset seed of each instruction's first episode (default: the recipe's eval seed)")
    ap.add_argument("--layout-seed", choices=LAYOUT_SEEDS, default="episode",
                    help="the env's layout_seed: 'episode' (recorded numbers) or 'instruction' (each instruction its own layouts)")
    ap.add_argument("--grasp-rule", choices=GRASP_RULES, default=DEFAULT_GRASP_RULE,
                    help="the env's grasp_rule: 'inner_faces' (default) or 'open_gap' (every number before session 42)")
    ap.add_argument("--degrade", nargs="*", default=[], metavar="SPEC",
                    help="also run oracle plans made imperfect, one closed loop per SPEC: noise:SIGMA or blur:SIGMA "
                         "(reported as plans.oracle_<SPEC>, with the plan's MSE against the exact oracle plan)")
    ap.add_argument("--plan-error", action="store_true", help="also score each episode's first plan against the oracle plan")
    ap.add_argument("--guidance-scale", type=float, default=None, help="override the checkpoint's (a sampler sweep)")
    ap.add_argument("--inference-steps", type=int, default=None, help="DDIM steps; override the checkpoint's")
    ap.add_argument("--replan-every", type=int, default=None, help="actions per plan; override the checkpoint's")
    ap.add_argument("--track-plan", action="store_true",
                    help="follow each plan with the inverse dynamics on the real current frame (policy.track_plan)")
    ap.add_argument("--plan-lookahead", type=int, default=None,
                    help="with --track-plan: read the plan frame this many frames beyond the next (policy.plan_lookahead)")
    ap.add_argument("--open-gripper-verbs", nargs="*", default=[], metavar="VERB",
                    help="a diagnostic: instructions with these verbs (e.g. push) keep the gripper open, whatever the IDM says")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()

    import lerobot_policy_robodreamer  # noqa: F401  (registers the policy)
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_policy_robodreamer import RoboDreamerPolicy

    tr = results_module()
    recipe = tr.load_recipe(args.recipe)
    e = recipe["eval"]
    n = args.episodes_per_instruction or e["episodes_per_instruction"]
    seed = e["seed"] if args.seed is None else args.seed
    sets = {split: tr.eval_instructions(recipe, split) for split in e["sets"]}
    if args.instructions is not None:
        sets = {"custom": parse_instructions(args.instructions)}
    torch.manual_seed(0)
    policy = RoboDreamerPolicy.from_pretrained(args.checkpoint).eval()
    policy.config.plan_with = ("language",)
    if args.guidance_scale is not None:  # read by the sampler at every plan, so no rebuild is needed
        policy.config.guidance_scale = args.guidance_scale
    if args.inference_steps is not None:
        policy.config.num_inference_steps = args.inference_steps
    if args.replan_every is not None or args.track_plan or args.plan_lookahead is not None:  # checked as a config is
        fields = {"replan_every": args.replan_every or policy.config.replan_every,
                  "track_plan": args.track_plan or policy.config.track_plan,
                  "plan_lookahead": policy.config.plan_lookahead if args.plan_lookahead is None else args.plan_lookahead}
        dataclasses.replace(policy.config, **fields)
        for key, value in fields.items():
            setattr(policy.config, key, value)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(args.checkpoint))
    image_size = policy.config.image_features[policy.config.camera_key].shape[-1]
    report = {"checkpoint": str(args.checkpoint.resolve().relative_to(REPO)) if args.checkpoint.resolve().is_relative_to(REPO) else str(args.checkpoint),
              "recipe": args.recipe, "episodes_per_instruction": n, "seed": seed, "layout_seed": args.layout_seed,
              "grasp_rule": args.grasp_rule, "instructions": sets,
              "command": " ".join(["python", *sys.argv]), "guidance_scale": policy.config.guidance_scale,
              "num_inference_steps": policy.config.num_inference_steps, "replan_every": policy.config.replan_every,
              "track_plan": policy.config.track_plan, "plan_lookahead": policy.config.plan_lookahead,
              "open_gripper_verbs": args.open_gripper_verbs, "plans": {}}
    from lerobot_robodreamer.envs.split import resolve_task

    verb = {text: resolve_task(text)[0].verb for texts in sets.values() for text in texts}
    open_verbs = set(args.open_gripper_verbs)
    if open_verbs - set(verb.values()):
        raise ValueError(f"--open-gripper-verbs {sorted(open_verbs - set(verb.values()))}: no instruction here has "
                         f"that verb; the instructions' verbs are {sorted(set(verb.values()))}.")
    for spec in args.degrade:
        parse_degrade(spec)  # a malformed spec fails before any episode
    runs = [(plans, None) for plans in args.plans] + [("oracle", spec) for spec in args.degrade]
    for plans, spec in runs:
        per_set = {}
        for split, texts in sets.items():
            start = time.time()
            episodes = [run_episode(policy, pre, post, text, seed + k, plans, image_size, spec,
                                    open_gripper=verb[text] in open_verbs, layout_seed=args.layout_seed,
                                    grasp_rule=args.grasp_rule)
                        for text in texts for k in range(n)]
            wins = sum(ep["success"] for ep in episodes)
            per_set[split] = {"success": tr.rate(wins, len(episodes)),
                              "progress": tr.mean_ci([ep["best_progress"] for ep in episodes]),
                              "seconds": round(time.time() - start, 1), "episodes": episodes,
                              "failures": dict(collections.Counter(ep["failure"] for ep in episodes if ep["failure"]))}
            if spec:
                per_set[split]["plan_mse"] = float(np.mean([ep["plan_mse"] for ep in episodes]))
            name = f"oracle_{spec}" if spec else plans
            print(f"{name:>6} {split:<12} success {wins}/{len(episodes)}  "
                  f"progress {per_set[split]['progress']['mean']:.2f}  ({per_set[split]['seconds']} s)  "
                  f"failures {per_set[split]['failures']}", flush=True)
        report["plans"][name] = per_set
    if args.plan_error:
        report["plan_error"] = {}
        for split, texts in sets.items():
            rows = [plan_error(policy, pre, text, seed + k, image_size, args.layout_seed) for text in texts for k in range(n)]
            summary = {}
            for name in ("model", "no_change"):
                for measure in ("mse", "mse_changed"):
                    per_frame = list(zip(*[r[name][measure] for r in rows]))
                    summary[f"{name}_{measure}"] = [float(np.mean([v for v in f if v is not None])) for f in per_frame]
            report["plan_error"][split] = {"per_frame": summary, "episodes": rows}
            print(f"plan error {split}: changed-pixel MSE per frame, model "
                  f"{[round(v, 3) for v in summary['model_mse_changed']]} vs no-change {[round(v, 3) for v in summary['no_change_mse_changed']]}", flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
