"""The plan-tolerance summary places each closed-loop run at its plans' error."""

from bench_scripts import load_benchmark


def test_points_place_oracle_degraded_and_model_runs_at_their_plan_error():
    tolerance = load_benchmark("tabletop_plan_tolerance")
    rate = lambda k, n: {"successes": k, "n": n, "ci95": [0.0, 1.0]}  # noqa: E731
    report = {
        "plans": {
            "expert": {"custom": {"success": rate(4, 4)}},
            "oracle": {"custom": {"success": rate(3, 4)}},
            "oracle_blur:1.0": {"custom": {"success": rate(2, 4), "plan_mse": 0.02}},
            "model": {"custom": {"success": rate(0, 4)}},
        },
        "plan_error": {"custom": {"per_frame": {"model_mse": [0.1, 0.3]}}},
    }
    rows = tolerance.points(report)
    assert [(r["plans"], round(r["plan_mse"], 3), r["successes"]) for r in rows] == [
        ("oracle", 0.0, 3), ("oracle_blur:1.0", 0.02, 2), ("model", 0.2, 0)]
    del report["plan_error"]  # the model's plans without --plan-error have no error to place them at
    assert [r["plans"] for r in tolerance.points(report)] == ["oracle", "oracle_blur:1.0"]
