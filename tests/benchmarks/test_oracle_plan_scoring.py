"""The oracle-plan diagnostic's scoring: a model that imagines nothing scores exactly like the no-change plan."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench_scripts import load_benchmark

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "checkpoints" / "robodreamer_tabletop_cpu"


@pytest.fixture(scope="module")
def oracle_plans():
    return load_benchmark("tabletop_oracle_plans")


def test_a_still_plan_scores_like_the_no_change_reference(oracle_plans):
    import lerobot_policy_robodreamer  # noqa: F401
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_policy_robodreamer import RoboDreamerPolicy

    policy = RoboDreamerPolicy.from_pretrained(SHIPPED).eval()
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(SHIPPED))
    wm = policy.planner.world_model
    # a world model that repeats the current frame (the first argument of sample) for every plan frame
    wm.sample = lambda frame, *a, num_frames=None, **k: frame[:, :, None].expand(-1, -1, policy.config.plan_frames, -1, -1)
    row = oracle_plans.plan_error(policy, pre, "move red block near yellow block", 1000, 64)
    assert row["model"]["mse"] == pytest.approx(row["no_change"]["mse"], abs=1e-6)
    assert row["model"]["mse_changed"] == pytest.approx(row["no_change"]["mse_changed"], abs=1e-6)
    assert all(v is not None and v > 0.01 for v in row["no_change"]["mse_changed"])  # the oracle plan shows motion
