"""The four-set pooling of the full lerobot-eval reports: counts add up over sets and training-seed folders, and a
missing set is named."""

from __future__ import annotations

import json

import pytest

from bench_scripts import load_benchmark


@pytest.fixture(scope="module")
def pooled():
    return load_benchmark("full_eval_pooled")


def write_sets(folder, name: str, unseen: list[int], seen: list[int]) -> None:
    results = load_benchmark("tabletop_results")
    for (label, pattern), u, s in zip(load_benchmark("full_eval_pooled").SETS.items(), unseen, seen):
        path = folder / pattern.format(name)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"test_unseen": {"success": results.rate(u, 93)},
                                    "test_seen": {"success": results.rate(s, 96)}, "seed": label}))


def test_sets_and_training_seed_folders_are_pooled(pooled, tmp_path):
    write_sets(tmp_path / "a", "robodreamer_tabletop_cpu", [48, 44, 43, 43], [53, 44, 43, 43])
    write_sets(tmp_path / "b", "robodreamer_tabletop_cpu", [42, 54, 36, 43], [59, 48, 42, 43])
    one = pooled.pooled("robodreamer_tabletop_cpu", [tmp_path / "a"])
    assert (one["test_unseen"]["successes"], one["test_unseen"]["n"]) == (178, 372)
    assert one["test_seen"]["sets"]["1000 own layouts"] == (43, 96)
    low, high = one["test_unseen"]["ci95"]
    assert low < 178 / 372 < high
    both = pooled.pooled("robodreamer_tabletop_cpu", [tmp_path / "a", tmp_path / "b"])
    assert (both["test_seen"]["successes"], both["test_seen"]["n"]) == (375, 768)
    assert both["test_unseen"]["sets"]["b: 2000"] == (54, 93)


def test_a_missing_set_is_named(pooled, tmp_path):
    write_sets(tmp_path, "monolithic_tabletop_cpu", [1, 2, 3, 4], [1, 2, 3, 4])
    (tmp_path / "seed3000" / "full_eval_monolithic_tabletop_cpu_seed3000.json").unlink()
    with pytest.raises(SystemExit, match="seed3000/full_eval_monolithic_tabletop_cpu_seed3000.json is missing"):
        pooled.pooled("monolithic_tabletop_cpu", [tmp_path])


def test_success_by_instruction_type_counts_every_instruction(pooled, tmp_path):
    from lerobot_robodreamer.envs.split import split_instructions

    write_sets(tmp_path, "robodreamer_tabletop_cpu", [0, 0, 0, 0], [0, 0, 0, 0])
    stack = next(i.text for i in split_instructions("test_unseen") if i.relation == "on")
    push = next(i.text for i in split_instructions("test_unseen") if i.verb == "push")
    for path in tmp_path.rglob("*.json"):
        report = json.loads(path.read_text())
        report["episodes_per_instruction"] = 3
        report["test_unseen"]["succeeded"] = {stack: 2, push: 1}
        report["test_seen"]["succeeded"] = {}
        path.write_text(json.dumps(report))
    kinds = pooled.by_type("robodreamer_tabletop_cpu", [tmp_path])
    n_stack = sum(i.relation == "on" for i in split_instructions("test_unseen"))
    assert kinds["test_unseen"]["stacking"] == (8, 4 * 3 * n_stack)
    assert kinds["test_unseen"]["push"][0] == 4
    assert sum(n for _, n in kinds["test_seen"].values()) == 4 * 3 * len(split_instructions("test_seen"))
    assert all(k == 0 for k, _ in kinds["test_seen"].values())


def test_a_report_without_per_instruction_successes_is_named(pooled, tmp_path):
    write_sets(tmp_path, "robodreamer_tabletop_cpu", [1, 2, 3, 4], [1, 2, 3, 4])
    with pytest.raises(SystemExit, match="no per-instruction successes"):
        pooled.by_type("robodreamer_tabletop_cpu", [tmp_path])


def test_sets_pools_only_the_sets_named_and_needs_no_others(pooled, tmp_path):
    write_sets(tmp_path, "goal_rows_language", [50, 40, 1, 1], [60, 50, 1, 1])
    for path in [*tmp_path.glob("seed3000/*.json"), *tmp_path.glob("layout_seed/*.json")]:
        path.unlink()  # a row evaluated on two sets only
    two = pooled.pooled("goal_rows_language", [tmp_path], ["1000", "2000"])
    assert (two["test_unseen"]["successes"], two["test_unseen"]["n"]) == (90, 186)
    assert list(two["test_seen"]["sets"]) == ["1000", "2000"]
    with pytest.raises(SystemExit, match="seed3000"):
        pooled.pooled("goal_rows_language", [tmp_path])  # all four by default


def test_the_command_prints_the_pooled_rate_and_types_of_the_sets_named(pooled, tmp_path, monkeypatch, capsys):
    import sys

    write_sets(tmp_path, "image_bc_tabletop_cpu", [5, 7, 0, 0], [9, 11, 0, 0])
    for path in tmp_path.rglob("*.json"):
        report = json.loads(path.read_text()) | {"episodes_per_instruction": 3}
        report["test_unseen"]["succeeded"] = report["test_seen"]["succeeded"] = {}
        path.write_text(json.dumps(report))
    monkeypatch.setattr(sys, "argv", ["full_eval_pooled.py", "image_bc_tabletop_cpu", "--by-type", "--sets", "1000",
                                      "2000", "--results", str(tmp_path)])
    pooled.main()
    out = capsys.readouterr().out
    assert "test_unseen: 12/186" in out and "test_seen: 20/192" in out and "over seeds 1000: 5/93, 2000: 7/93" in out
    assert "test_seen by type:" in out


def test_results_of_pools_one_checkpoint_from_its_own_folders_and_plots_the_pooled_rows(pooled, tmp_path, monkeypatch,
                                                                                       capsys):
    import sys

    write_sets(tmp_path / "rd", "robodreamer_tabletop_cpu", [50, 40, 30, 20], [60, 50, 40, 30])
    write_sets(tmp_path / "bc0", "image_bc_tabletop_cpu", [5, 7, 1, 2], [9, 11, 3, 4])
    write_sets(tmp_path / "bc1", "image_bc_tabletop_cpu", [1, 1, 1, 1], [2, 2, 2, 2])
    drawn, table = {}, load_benchmark("full_eval_table")  # the module the command imports its plot from
    monkeypatch.setattr(table, "plot", lambda reports, path, title: drawn.update(reports))
    monkeypatch.setitem(sys.modules, "full_eval_table", table)
    monkeypatch.setattr(sys, "argv", ["full_eval_pooled.py", "robodreamer_tabletop_cpu", "--results", str(tmp_path / "rd"),
                                      "--results-of", "image_bc_tabletop_cpu", str(tmp_path / "bc0"), str(tmp_path / "bc1"),
                                      "--plot", str(tmp_path / "bars.png")])
    pooled.main()
    out = capsys.readouterr().out
    assert "robodreamer_tabletop_cpu test_unseen: 140/372" in out
    assert "image_bc_tabletop_cpu test_unseen: 19/744" in out and "bc1: 2000: 1/93" in out
    assert list(drawn) == ["robodreamer_tabletop_cpu", "image_bc_tabletop_cpu"]
    assert drawn["image_bc_tabletop_cpu"]["test_seen"]["success"]["successes"] == 35


def test_results_of_without_a_folder_is_refused(pooled, monkeypatch):
    import sys

    monkeypatch.setattr(sys, "argv", ["full_eval_pooled.py", "robodreamer_tabletop_cpu", "--results-of", "image_bc_tabletop_cpu"])
    with pytest.raises(SystemExit, match="--results-of image_bc_tabletop_cpu: expected a checkpoint name, then at least one folder"):
        pooled.main()


def test_reports_of_two_grasp_rules_do_not_pool(pooled, tmp_path):
    """A report written before session 42 names no grasp rule: it is the old rule's, and pools only with its like."""
    write_sets(tmp_path / "old", "robodreamer_tabletop_cpu", [1, 2, 3, 4], [1, 2, 3, 4])
    write_sets(tmp_path / "new", "robodreamer_tabletop_cpu", [5, 6, 7, 8], [5, 6, 7, 8])
    for path in (tmp_path / "new").rglob("*.json"):
        path.write_text(json.dumps({**json.loads(path.read_text()), "grasp_rule": "inner_faces"}))
    assert pooled.pooled("robodreamer_tabletop_cpu", [tmp_path / "old"])["grasp_rule"] == "open_gap"
    assert pooled.pooled("robodreamer_tabletop_cpu", [tmp_path / "new"])["grasp_rule"] == "inner_faces"
    with pytest.raises(SystemExit, match="different grasp rules"):
        pooled.pooled("robodreamer_tabletop_cpu", [tmp_path / "old", tmp_path / "new"])
