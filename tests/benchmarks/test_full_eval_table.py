"""The side-by-side table of the full lerobot-eval reports, and the paper's claims as measured on them."""

from __future__ import annotations

import json

import pytest

from bench_scripts import load_benchmark


@pytest.fixture(scope="module")
def table():
    return load_benchmark("full_eval_table")


def write(folder, name: str, unseen: tuple[int, int], seen: tuple[int, int]) -> None:
    results = load_benchmark("tabletop_results")
    report = {split: {"success": results.rate(*counts), "progress": 0.25, "eval_ep_s": 7.5}
              for split, counts in (("test_unseen", unseen), ("test_seen", seen))}
    (folder / f"full_eval_{name}.json").write_text(json.dumps(report))


def test_rows_follow_the_papers_order_with_wilson_intervals(table, tmp_path):
    write(tmp_path, "image_bc_tabletop_cpu", (9, 93), (20, 96))
    write(tmp_path, "robodreamer_tabletop_cpu", (1, 93), (0, 96))
    write(tmp_path, "monolithic_tabletop_cpu", (0, 93), (3, 96))
    reports = table.load_reports(tmp_path)
    assert list(reports) == ["robodreamer_tabletop_cpu", "monolithic_tabletop_cpu", "image_bc_tabletop_cpu"]
    rows = table.markdown(reports).splitlines()[2:]
    assert rows[0].startswith("| RoboDreamer, composed") and "1/93 (1.1 %, [0.2, 5.8])" in rows[0]
    assert "0/96 (0.0 %, [0.0, 3.8])" in rows[0]


def test_claims_are_reported_as_measured_even_when_they_fail(table, tmp_path):
    write(tmp_path, "robodreamer_tabletop_cpu", (1, 93), (0, 96))
    write(tmp_path, "monolithic_tabletop_cpu", (0, 93), (3, 96))
    write(tmp_path, "image_bc_tabletop_cpu", (30, 93), (20, 96))
    lines = table.claims(table.load_reports(tmp_path))
    assert lines[0].startswith("composed >= 1.3 x monolithic on test_unseen: point estimate holds") and "undefined" in lines[0]
    assert lines[0].endswith("the 95 % intervals overlap: not a measured difference)")
    assert lines[1].startswith("composed > Image-BC on test_unseen: point estimate does not hold")
    assert lines[1].endswith("the 95 % intervals are apart)")
    write(tmp_path, "monolithic_tabletop_cpu", (1, 93), (3, 96))  # equal rates: 1.0x < 1.3x
    assert "does not hold" in table.claims(table.load_reports(tmp_path))[0]


def test_a_report_without_a_test_set_is_named_in_the_error(table, tmp_path):
    (tmp_path / "full_eval_broken.json").write_text(json.dumps({"test_unseen": {}}))
    with pytest.raises(SystemExit, match="full_eval_broken.json: expected a 'test_unseen' entry"):
        table.load_reports(tmp_path)
