"""The plan-scoring command (benchmarks/tabletop_plan_alignment.py) and `tabletop_results.py align` on top of it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bench_scripts import load_benchmark

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "checkpoints" / "robodreamer_tabletop_cpu"
SHIPPED_CONFIG = json.loads((SHIPPED / "config.json").read_text())
STRIDE, PLAN_FRAMES = SHIPPED_CONFIG["frame_stride"], SHIPPED_CONFIG["plan_frames"]  # the shipped plan layout
# Its no-change plan is aligned at seed 1001 and not at 1000 (the block already sits behind): the counts differ
TEXT = "move green block behind red block"


@pytest.fixture(scope="module")
def scoring():
    return load_benchmark("tabletop_plan_alignment")


@pytest.fixture
def still_world_model(monkeypatch):
    """A world model that repeats the current frame for every plan frame; records the frame counts and the goal
    modalities each plan was asked for."""
    from types import SimpleNamespace

    from lerobot_robodreamer.world_model import VideoWorldModel

    asked = SimpleNamespace(frames=[], goals=[], weights=[])

    def sample(self, first_frame, instructions, components, num_frames, *args, goals=None, **kwargs):
        asked.frames.append(num_frames)
        asked.weights.append(self.component_weights)
        asked.goals.append(sorted(goals or ()))
        return first_frame[:, :, None].expand(-1, -1, num_frames, -1, -1)

    monkeypatch.setattr(VideoWorldModel, "sample", sample)
    return asked


def oracle_verdicts(text: str, seeds, num_frames: int, frame_stride: int) -> list[bool]:
    """The expert look-ahead's frames scored directly with the colour detector."""
    from lerobot_robodreamer.envs.alignment import plan_alignment
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.oracle import ExpertLookahead

    env = RoboDreamerTabletopEnv(task=text, image_size=64)
    out = []
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=seed)
            oracle = ExpertLookahead(env)
            oracle.reset()
            out.append(bool(plan_alignment(np.stack([obs["pixels"], *oracle.plan(num_frames, frame_stride)]), text)["aligned"]))
    finally:
        env.close()
    return out


def test_a_still_model_scores_like_the_no_change_plan_and_the_oracle_like_its_frames(scoring, still_world_model, tmp_path):
    out = tmp_path / "align.json"
    report = scoring.main(["--checkpoint", str(SHIPPED), "--instructions", TEXT, "--episodes-per-instruction", "2",
                           "--seed", "1000", "--out", str(out)])
    written = json.loads(out.read_text())
    assert written == json.loads(json.dumps(report))
    assert {"aligned", "plans", "reference_aligned", "oracle_aligned"} <= set(written)
    assert written["plans"] == 2 and still_world_model.frames == [PLAN_FRAMES] * 2  # the checkpoint's, one plan per episode
    assert written["aligned"] == written["reference_aligned"] == 1
    assert [e["seed"] for e in written["episodes"]] == [1000, 1001]
    assert [e["aligned"] for e in written["episodes"]] == [e["static_plan_aligned"] for e in written["episodes"]] == [False, True]
    expected = oracle_verdicts(TEXT, [1000, 1001], PLAN_FRAMES, STRIDE)
    assert [e["oracle_aligned"] for e in written["episodes"]] == expected
    assert written["oracle_aligned"] == sum(expected)
    assert written["per_instruction"] == {TEXT: {k: written[k] for k in ("plans", "aligned", "reference_aligned", "oracle_aligned")}}
    assert written["rates"]["reference"]["successes"] == 1 and written["rates"]["reference"]["n"] == 2
    low, high = written["rates"]["oracle"]["ci95"]
    assert 0 <= low <= written["rates"]["oracle"]["rate"] <= high <= 1
    assert (written["checkpoint"], written["horizon_frames"], written["frame_stride"]) == ("checkpoints/robodreamer_tabletop_cpu", PLAN_FRAMES, STRIDE)
    assert "--episodes-per-instruction 2" in written["command"]
    assert set(written["episodes"][0]["checks"]) == {"model", "still", "oracle"}


def test_horizon_frames_sets_the_model_and_oracle_horizon_and_split_names_resolve(scoring, still_world_model, tmp_path, monkeypatch):
    from lerobot_robodreamer.envs.split import resolve_task

    unseen = [ins.text for ins in resolve_task("test_unseen")]
    assert scoring.parse_instructions("test_unseen") == unseen
    assert scoring.parse_instructions(f" {unseen[1]} , test_unseen,") == [unseen[1], unseen[0], *unseen[2:]]  # de-duplicated
    monkeypatch.setattr(scoring, "parse_instructions", lambda text: [TEXT])  # one instruction is enough here
    report = scoring.main(["--checkpoint", str(SHIPPED), "--instructions", "test_unseen", "--seed", "1001",
                           "--horizon-frames", "2", "--out", str(tmp_path / "h2.json")])
    assert still_world_model.frames == [2] and report["horizon_frames"] == 2 and report["horizon_steps"] == 2 * STRIDE
    assert report["oracle_aligned"] == sum(oracle_verdicts(TEXT, [1001], 2, STRIDE))


def test_set_builds_the_policy_with_config_fields_and_records_them(scoring, still_world_model, tmp_path):
    report = scoring.main(["--checkpoint", str(SHIPPED), "--instructions", TEXT, "--episodes-per-instruction", "1",
                           "--set", "component_weights=(2,1)", "--out", str(tmp_path / "w.json")])
    assert still_world_model.weights == [(2.0, 1.0)]  # a field read when the world model is built
    assert report["overrides"] == {"component_weights": (2, 1)} and report["layout_seed"] == "episode"


def test_layout_seed_instruction_scores_the_instructions_own_layouts(scoring, still_world_model, tmp_path, monkeypatch):
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv

    layouts = []
    reset = RoboDreamerTabletopEnv.reset

    def recording_reset(self, *args, **kwargs):
        out = reset(self, *args, **kwargs)
        layouts.append((self.layout_seed, self.scene_state().positions[self.instruction.obj][:2].copy()))
        return out

    monkeypatch.setattr(RoboDreamerTabletopEnv, "reset", recording_reset)
    for layout_seed in ("episode", "instruction"):
        report = scoring.main(["--checkpoint", str(SHIPPED), "--instructions", TEXT, "--layout-seed", layout_seed,
                               "--out", str(tmp_path / f"{layout_seed}.json")])
        assert report["layout_seed"] == layout_seed
    assert {mode for mode, _ in layouts} == {"episode", "instruction"}
    first = {mode: xy for mode, xy in reversed(layouts)}  # each mode's first reset (the episode's own)
    assert np.abs(first["episode"] - first["instruction"]).max() > 0.01
    with pytest.raises(SystemExit, match="no_such_field"):
        scoring.main(["--checkpoint", str(SHIPPED), "--instructions", TEXT, "--set", "no_such_field=1",
                      "--out", str(tmp_path / "never.json")])


@pytest.mark.parametrize("flags, message", [
    (["--instructions", "pick red block,fly red block"], "fly red block"),
    (["--instructions", "test_unknown"], "test_unknown"),
    (["--instructions", " , "], "lists no instruction"),
    (["--instructions", TEXT, "--episodes-per-instruction", "0"], "--episodes-per-instruction 0: must be at least 1"),
    (["--instructions", TEXT, "--horizon-frames", "0"], "--horizon-frames 0"),
    (["--instructions", TEXT, "--checkpoint", "no/such/checkpoint"], "no/such/checkpoint"),
])
def test_bad_input_is_refused_by_name(scoring, tmp_path, flags, message):
    out = tmp_path / "never.json"
    with pytest.raises(SystemExit, match=message):
        scoring.main([*flags, "--out", str(out)])
    assert not out.exists()


@pytest.mark.parametrize("row", ["a_robodreamer", "d_goal_image"])  # language alone; language + the episode's goal image
def test_tabletop_results_align_scores_with_it_and_keeps_its_layout(scoring, still_world_model, tmp_path, monkeypatch, row):
    import argparse
    import shutil

    # a checkpoint trained with the goal-image component (the shipped one is language only): the shipped files with
    # goal_modalities on; the goal encoder's weights start from their initialisation (the world model is replaced here)
    with_goal = tmp_path / "with_goal"
    shutil.copytree(SHIPPED, with_goal)
    (with_goal / "config.json").write_text(json.dumps({**SHIPPED_CONFIG, "goal_modalities": ["goal_image"]}))

    results = load_benchmark("tabletop_results")
    recipe = json.loads((REPO / "benchmarks" / "recipes" / "cpu.json").read_text())
    recipe["eval"].update(sets=["test_seen"], episodes_per_instruction=2, seed=1000)
    monkeypatch.setattr(results, "eval_instructions", lambda recipe, split: [TEXT])
    monkeypatch.setattr(results, "checkpoint_dir", lambda *a, **k: with_goal)
    results.cmd_align(recipe, tmp_path, argparse.Namespace(row=row, seed=0))
    rows = json.loads((tmp_path / "align" / f"{row}_s0.json").read_text())["test_seen"]
    assert [set(r) for r in rows] == [{"instruction", "seed", "relation", "aligned", "static_plan_aligned", "oracle_aligned"}] * 2
    assert [(r["seed"], r["aligned"], r["static_plan_aligned"]) for r in rows] == [(1000, False, False), (1001, True, True)]
    assert [r["oracle_aligned"] for r in rows] == oracle_verdicts(TEXT, [1000, 1001], 4, 8)
    assert still_world_model.goals == [["goal_image"] if row == "d_goal_image" else []] * 2
    assert results.pool_alignment({"0": {"test_seen": rows}})["test_seen"]["static_plan"]["successes"] == 1


def test_block_displacement_measures_how_far_and_which_way_the_named_block_moved(scoring):
    import numpy as np

    first = np.full((32, 32, 3), 120, dtype=np.uint8)
    first[4:9, 4:9] = (220, 30, 30)  # a red block at the top left
    moved, still = first.copy(), first.copy()
    moved[4:9, 4:9] = 120
    moved[4:9, 20:25] = (220, 30, 30)  # 16 px to the right: half the image
    out = scoring.block_displacement(first, {"model": still, "oracle": moved}, "red")
    assert out["model"] == 0 and out["oracle"] == pytest.approx(0.5, abs=0.02) and out["cosine"] is None
    out = scoring.block_displacement(first, {"model": moved, "oracle": moved}, "red")
    assert out["cosine"] == pytest.approx(1.0)
    gone = scoring.block_displacement(first, {"model": np.full_like(first, 120), "oracle": moved}, "red")
    assert gone["model"] is None and gone["cosine"] is None
    rows = [{"displacement": {"model": 0.01, "oracle": 0.3, "cosine": 0.9}},
            {"displacement": {"model": 0.2, "oracle": 0.3, "cosine": 0.8}}, {"displacement": gone}]
    summary = scoring.displacement_summary(rows)
    assert summary == {"episodes": 2, "median_model": pytest.approx(0.105), "median_oracle": 0.3,
                       "moved_half_the_oracles_way": 1}


def test_oracle_maps_hand_each_language_slot_its_target_from_the_oracle_plan_and_restore_the_maps(scoring):
    from types import SimpleNamespace

    import torch

    from lerobot_robodreamer.grounding import GroundingMap, departure_and_arrival_maps
    from lerobot_robodreamer.planner import prepare_frames
    from lerobot_robodreamer.text_encoding import HashedWordTextEncoder
    from lerobot_robodreamer.video_unet import VideoUNetConfig
    from lerobot_robodreamer.world_model import VideoWorldModel

    unet = VideoUNetConfig(channels=(8, 16), attention_levels=(False, True), cond_dim=16, norm_groups=4, grounding_channels=3)
    world_model = VideoWorldModel(unet, HashedWordTextEncoder(16, vocab_size=256, max_tokens=8),
                                  grounding=GroundingMap(16, 3, width=8), grounding_target="roles")
    policy = SimpleNamespace(planner=SimpleNamespace(world_model=world_model), config=SimpleNamespace(image_size=16))
    first = np.full((32, 32, 3), 120, dtype=np.uint8)
    first[0:8, 0:8] = (220, 30, 30)
    last = np.full_like(first, 120)
    last[24:32, 24:32] = (220, 30, 30)
    text, rows = "move red block near blue block", [[None, "move red block", "near blue block"]]
    frame = prepare_frames(torch.from_numpy(first).permute(2, 0, 1)[None].float() / 255, 16)
    tokens, mask = world_model.encode_conditions(rows)
    own = world_model.grounding_maps(rows, tokens, mask, frame)
    with scoring.exact_grounding_maps(policy, first, [first, last], text):
        exact = world_model.grounding_maps(rows, tokens, mask, frame)
    px = lambda f: prepare_frames(torch.from_numpy(f).permute(2, 0, 1)[None].float() / 255, 16)  # noqa: E731
    departure, arrival = departure_and_arrival_maps(torch.stack([px(first)[0], px(last)[0]], 1)[None], px(first), 16)
    assert not exact[0, 0].any()  # the null slot keeps no map
    assert torch.allclose(exact[0, 1, 0].sigmoid(), departure[0, 0].clamp(1e-4, 1 - 1e-4), atol=1e-5)  # verb: leaves
    assert torch.allclose(exact[0, 2, 1].sigmoid(), arrival[0, 0].clamp(1e-4, 1 - 1e-4), atol=1e-5)  # relation: arrives
    assert (exact[0, 1, 1].sigmoid() < 1e-3).all()  # the verb phrase names no arrival
    assert torch.equal(exact[0, 1:, 2], own[0, 1:, 2])  # the free channel is the model's own
    assert torch.equal(world_model.grounding_maps(rows, tokens, mask, frame), own)  # restored afterwards


def test_plan_samples_report_starts_with_the_plan_scoring_commands_plan_and_bounds_the_choice(tmp_path, scoring):
    """benchmarks/results/plan_select/plan_samples.py: its first sample of an episode is the plan that
    tabletop_plan_alignment.py judges, and its counts are consistent (a choice never beats any-of-k)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("plan_samples", REPO / "benchmarks" / "results" / "plan_select" / "plan_samples.py")
    plan_samples = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plan_samples)
    args = ["--checkpoint", str(SHIPPED), "--instructions", TEXT, "--episodes-per-instruction", "1", "--seed", "1000"]
    report = plan_samples.main([*args, "--samples", "3", "--out", str(tmp_path / "samples.json")])
    single = scoring.main([*args, "--out", str(tmp_path / "one.json")])
    (episode,) = report["episodes"]
    assert episode["aligned"][0] == single["episodes"][0]["aligned"] and len(episode["aligned"]) == 3
    assert episode["oracle_aligned"] == single["episodes"][0]["oracle_aligned"]
    assert all(0.0 <= a <= 1.0 for a in episode["agreement"])
    assert report["any_aligned"][3] == int(any(episode["aligned"]))
    assert report["selected_aligned"][3] == int(episode["aligned"][int(np.argmax(episode["agreement"]))])
    assert report["any_aligned"][1] == report["selected_aligned"][1] == int(episode["aligned"][0])
    assert json.loads((tmp_path / "samples.json").read_text())["per_verb"]["move"]["episodes"] == 1
    with pytest.raises(SystemExit, match="--samples 0"):
        plan_samples.main([*args, "--samples", "0", "--out", str(tmp_path / "x.json")])
