"""The action-agreement diagnostic (benchmarks/tabletop_action_agreement.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench_scripts import load_benchmark

TEXT = "move green block behind red block"


@pytest.fixture(scope="module")
def bench():
    return load_benchmark("tabletop_action_agreement")


def test_agreement_on_known_chunks(bench):
    expert = np.array([[0.5, 0.0, 0.0, 1.0], [0.5, 0.0, 0.0, 1.0]])
    same = bench.agreement(expert.copy(), expert)
    assert same == {"cos": pytest.approx(1.0), "gripper": 1.0, "mse": 0.0}
    opposite = bench.agreement(np.array([[-0.5, 0.0, 0.0, 1.0], [-0.5, 0.0, 0.0, -1.0]]), expert)
    assert opposite["cos"] == pytest.approx(-1.0) and opposite["gripper"] == 0.5
    assert bench.agreement(np.zeros((2, 4)), expert)["cos"] == 0.0  # no motion: no direction


def test_expert_episode_is_scored_along_its_own_path(bench, tmp_path, monkeypatch):
    """A world model that draws nothing: the inverse dynamics on oracle plans agrees with the expert, on the
    no-change plans it does not; the look-ahead leaves the expert's episode as it would have been."""
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.expert import ScriptedExpert
    from lerobot_robodreamer.world_model import VideoWorldModel

    monkeypatch.setattr(VideoWorldModel, "sample",
                        lambda self, first_frame, *a, **k: first_frame[:, :, None].expand(-1, -1, a[2], -1, -1))
    out = tmp_path / "agreement.json"
    report = bench.main(["--instructions", TEXT, "--every", "6", "--samples", "2", "--out", str(out)])
    env = RoboDreamerTabletopEnv(task=TEXT, image_size=64)
    env.reset(seed=1000)
    expert, length = ScriptedExpert(env), 0
    for length in range(1, env._max_episode_steps + 1):
        _, _, terminated, truncated, _ = env.step(expert.act())
        if terminated or truncated:
            break
    env.close()
    steps = [r["step"] for r in report["rows"]]
    assert steps == list(range(0, length, 6))
    overall = report["overall"]
    assert overall["states"] == len(steps) and json.loads(out.read_text())["overall"] == overall
    cos = {source: np.median([r[source]["cos"] for r in report["rows"]]) for source in ("oracle", "model")}
    assert cos["oracle"] > 0.8 and overall["oracle"]["gripper"] > 0.8  # the median: a near-still chunk has no direction
    assert cos["model"] < cos["oracle"] - 0.2


def test_bad_counts_are_refused(bench, tmp_path):
    with pytest.raises(SystemExit, match="--every 0: must be at least 1"):
        bench.main(["--instructions", TEXT, "--every", "0", "--out", str(tmp_path / "x.json")])
