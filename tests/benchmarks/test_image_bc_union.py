"""benchmarks/results/image_bc_budget/union.sh: Image-BC's equal-data run merges the four demonstration sets the
composed chain trained on, then hands the merge to run.sh; a missing set is named with the recipe that makes it, and
nothing is merged or trained (the merge and run.sh are stand-ins that log their calls)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ROOTS = ["outputs/idm3/data", "outputs/detour/data", "outputs/pushdemos/data", "outputs/idm_recovery/recovery"]


def run_union(tmp_path: Path, roots: list[str]) -> tuple[subprocess.CompletedProcess, list[str]]:
    work, log = tmp_path / "work", tmp_path / "calls.log"
    script = work / "benchmarks" / "results" / "image_bc_budget" / "union.sh"
    script.parent.mkdir(parents=True)
    shutil.copy(REPO / "benchmarks" / "results" / "image_bc_budget" / "union.sh", script)
    (script.parent / "run.sh").write_text(f'echo "run.sh DATA=$DATA RESULTS=$RESULTS OUT=$OUT" >> {log}\n')
    (work / ".venv" / "bin").mkdir(parents=True)
    python = work / ".venv" / "bin" / "python"
    python.write_text(f'#!/bin/sh\necho "python $*" >> {log}\n')
    python.chmod(0o755)
    for root in roots:
        (work / root / "meta").mkdir(parents=True)
        (work / root / "meta" / "info.json").write_text("{}")
    done = subprocess.run(["bash", str(script)], cwd=tmp_path, env={"PATH": "/usr/bin:/bin"}, capture_output=True,
                          text=True, timeout=60)
    return done, log.read_text().splitlines() if log.exists() else []


def test_the_four_sets_are_merged_and_trained_on(tmp_path):
    done, calls = run_union(tmp_path, ROOTS)
    assert done.returncode == 0, done.stderr
    assert calls[0] == "python benchmarks/recipes/merge_demos.py outputs/image_bc_union/data " + " ".join(ROOTS)
    assert calls[1] == ("run.sh DATA=outputs/image_bc_union/data RESULTS=benchmarks/results/image_bc_budget/union "
                        "OUT=outputs/image_bc_union")


def test_a_missing_set_is_named_with_its_recipe_and_nothing_runs(tmp_path):
    done, calls = run_union(tmp_path, [r for r in ROOTS if "recovery" not in r])
    assert done.returncode == 2 and calls == []
    assert "outputs/idm_recovery/recovery: no LeRobotDataset there" in done.stderr
    assert "idm_policy_recovery_cpu.sh" in done.stderr
