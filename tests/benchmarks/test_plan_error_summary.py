"""The paired plan-error comparison: per-episode differences, not differences of means."""

from __future__ import annotations

import json
import sys

import pytest

from bench_scripts import load_benchmark


@pytest.fixture(scope="module")
def summary():
    return load_benchmark("tabletop_plan_error_summary")


def report(model: list[list[float | None]], still: list[list[float]], seeds: list[int]) -> dict:
    episodes = [{"instruction": "move red block near yellow block", "seed": s, "model": {"mse_changed": m}, "no_change": {"mse_changed": n}}
                for m, n, s in zip(model, still, seeds)]
    mean = lambda rows: [sum(r[t] for r in rows if r[t] is not None) / len(rows) for t in range(len(rows[0]))]
    return {"plan_error": {"test_unseen": {"episodes": episodes, "per_frame": {"model_mse_changed": mean(model)}}}}


def test_the_paired_difference_averages_per_episode_and_skips_frames_without_motion(summary):
    r = report(model=[[0.2, None], [0.3, 0.5], [0.1, 0.1]], still=[[0.4, 0.4], [0.4, 0.4], [0.4, 0.4]], seeds=[1000, 1001, 1002])
    model, still = summary.episode_means(r), summary.episode_means(r, "no_change")
    assert model[("test_unseen", "move red block near yellow block", 1000)] == pytest.approx(0.2)  # None frame left out
    d = summary.paired_difference(model, still)
    assert d["episodes"] == 3 and d["mean"] == pytest.approx(((0.2 - 0.4) + (0.4 - 0.4) + (0.1 - 0.4)) / 3)
    assert d["ci95_half"] > 0


def test_reports_of_different_episodes_are_refused(summary):
    a = summary.episode_means(report([[0.2], [0.3]], [[0.4], [0.4]], [1000, 1001]))
    b = summary.episode_means(report([[0.2], [0.3]], [[0.4], [0.4]], [5000, 5001]))
    with pytest.raises(ValueError, match="same recipe"):
        summary.paired_difference(a, b)


def test_the_command_line_prints_each_report_against_the_others(summary, tmp_path, monkeypatch, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps({**report([[0.2], [0.3]], [[0.4], [0.4]], [1000, 1001]), "guidance_scale": 3.0, "num_inference_steps": 10}))
    b.write_text(json.dumps(report([[0.3], [0.4]], [[0.4], [0.4]], [1000, 1001])))
    monkeypatch.setattr(sys, "argv", ["x", str(a), "--against", str(b)])
    summary.main()
    out = capsys.readouterr().out
    assert "a (w=3.0, 10 DDIM steps)" in out and "mean over episodes 0.250, no-change plan 0.400" in out and "- no-change: -0.1500" in out and "- b: -0.1000" in out
    (tmp_path / "bad.json").write_text("{}")
    monkeypatch.setattr(sys, "argv", ["x", str(tmp_path / "bad.json")])
    with pytest.raises(SystemExit, match="bad.json: no 'plan_error'"):
        summary.main()
