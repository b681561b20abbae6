"""benchmarks/recipes/jobs.sh: wait_jobs stops a recipe when one of its background jobs failed, naming the logs,
where a bare `wait` would let it go on to merge a dataset that was never built."""

from __future__ import annotations

import subprocess
from pathlib import Path

JOBS = Path(__file__).resolve().parents[2] / "benchmarks" / "recipes" / "jobs.sh"


def run(second_job: str) -> subprocess.CompletedProcess:
    script = (f"set -euo pipefail\nsource {JOBS}\n{{ sleep 0.2; true; }} &\n{{ sleep 0.1; {second_job}; }} &\n"
              "wait_jobs part0.log part1.log\necho merged\n")
    return subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=30)


def test_every_job_succeeding_lets_the_recipe_go_on():
    done = run("true")
    assert done.returncode == 0 and done.stdout == "merged\n", done.stderr


def test_a_failed_job_stops_the_recipe_before_the_merge_and_names_the_logs():
    done = run("exit 3")
    assert done.returncode == 1 and "merged" not in done.stdout
    assert "1 background job(s) failed; their logs: part0.log part1.log" in done.stderr
