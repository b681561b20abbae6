"""benchmarks/recipes/stage4_flags.sh's stage4_demos: the fourth stage's demonstrations are built once, and a failed
build stops the recipe before the merge (robodreamer-make-demos is a stand-in that logs its calls)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def run_stage4_demos(tmp_path: Path, make_demos_rc: int) -> tuple[subprocess.CompletedProcess, list[str]]:
    bin_dir, work, log = tmp_path / "bin", tmp_path / "work", tmp_path / "calls.log"
    bin_dir.mkdir()
    (work / "benchmarks" / "recipes").mkdir(parents=True)
    (bin_dir / "python").write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')
    (bin_dir / "robodreamer-make-demos").write_text(f'#!/bin/sh\necho "$@" >> {log}\nexit {make_demos_rc}\n')
    # the merge stand-in records that it ran
    (work / "benchmarks" / "recipes" / "merge_demos.py").write_text(f"open({str(log)!r}, 'a').write('merge\\n')\n")
    for f in bin_dir.iterdir():
        f.chmod(0o755)
    script = f"set -euo pipefail; BIN={bin_dir}; source {REPO}/benchmarks/recipes/stage4_flags.sh; stage4_demos; echo built"
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO)}
    done = subprocess.run(["bash", "-c", script], cwd=work, env=env, capture_output=True, text=True, timeout=120)
    return done, log.read_text().splitlines() if log.exists() else []


def test_both_sets_are_built_and_then_merged(tmp_path):
    done, calls = run_stage4_demos(tmp_path, 0)
    assert done.returncode == 0 and "built" in done.stdout, done.stderr
    builds = sorted(c for c in calls if c != "merge")
    assert len(builds) == 2 and calls[-1] == "merge"
    assert any("--split train --episodes 1000 --seed 1" in c for c in builds)
    assert any("--episodes 500 --seed 2" in c and c.split("--split ")[1].startswith("push ") for c in builds)


def test_a_failed_build_stops_before_the_merge(tmp_path):
    done, calls = run_stage4_demos(tmp_path, 3)
    assert done.returncode == 3 and "built" not in done.stdout
    assert "merge" not in calls
