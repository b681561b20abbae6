"""benchmarks/tabletop_paired_loop.py: A and B play the same episodes with the same plan noise, and the report counts
what B gained and lost with an exact sign test."""

import importlib.util
import json
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def load_script():
    spec = importlib.util.spec_from_file_location("tabletop_paired_loop", REPO / "benchmarks" / "tabletop_paired_loop.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_mcnemar_is_the_exact_two_sided_sign_test():
    script = load_script()
    assert script.mcnemar_p(0, 0) == 1.0
    assert script.mcnemar_p(8, 0) == pytest.approx(2 / 2**8)
    assert script.mcnemar_p(1, 1) == 1.0
    assert script.mcnemar_p(5, 1) == pytest.approx(2 * (1 + 6) / 64)


def test_overrides_are_literals_and_bad_ones_are_named():
    script = load_script()
    assert script.parse_overrides(["stall_replan_steps=8", "plan_lookahead=0", "composition=monolithic"]) == \
        {"stall_replan_steps": 8, "plan_lookahead": 0, "composition": "monolithic"}
    assert script.parse_overrides(["track_plan=true", "batched_guidance=False", "guidance_scale=2.5"]) == \
        {"track_plan": True, "batched_guidance": False, "guidance_scale": 2.5}  # LeRobot's spelling of booleans too
    with pytest.raises(SystemExit, match="KEY=VALUE"):
        script.parse_overrides(["stall_replan_steps"])


def test_a_short_paired_run_writes_both_sides_of_every_episode(tmp_path):
    script = load_script()
    out = tmp_path / "paired.json"
    report = script.main(["--checkpoint", str(REPO / "checkpoints" / "robodreamer_tabletop_cpu"),
                          "--instructions", "move red block near blue block", "--episodes-per-instruction", "2",
                          "--max-steps", "2", "--set", "plan_lookahead=0", "--out", str(out)])
    assert json.loads(out.read_text()) == report
    assert [(e["seed"], set(e)) for e in report["episodes"]] == [(1000, {"instruction", "seed", "a", "b"}),
                                                                (1001, {"instruction", "seed", "a", "b"})]
    assert report["a_values"] == {"plan_lookahead": 7} and report["b_overrides"] == {"plan_lookahead": 0}
    assert report["a"]["n"] == report["b"]["n"] == 2
    other = script.main(["--checkpoint", str(REPO / "checkpoints" / "robodreamer_tabletop_cpu"),
                         "--checkpoint-b", str(REPO / "checkpoints" / "monolithic_tabletop_cpu"),
                         "--instructions", "move red block near blue block", "--max-steps", "2", "--out", str(out)])
    assert other["checkpoint_b"].endswith("monolithic_tabletop_cpu") and other["b"]["n"] == 1
    with pytest.raises(SystemExit, match="not fields"):
        script.main(["--instructions", "move red block near blue block", "--set", "no_such_field=1", "--out", str(out)])


def test_overrides_build_b_so_that_construction_time_fields_take_effect():
    alignment = load_script().sibling("tabletop_plan_alignment")
    checkpoint = REPO / "checkpoints" / "robodreamer_tabletop_cpu"
    plain, _ = alignment.load_policy(checkpoint)
    built, _ = alignment.load_policy(checkpoint, {"compose_whole_instruction": True, "plan_lookahead": 0})
    # read by the world model when it is built: setting it on a loaded policy's config would change nothing
    assert built.planner.world_model.compose_whole_instruction and not plain.planner.world_model.compose_whole_instruction
    assert built.config.plan_lookahead == 0 and plain.config.plan_lookahead == 7
    with pytest.raises(ValueError, match="plan_lookahead"):  # a built config is checked as a saved one is
        alignment.load_policy(checkpoint, {"plan_lookahead": -1})
