"""Wall time of ``robodreamer-make-demos`` (generation + writing + merge), one run, written as JSON.

    taskset -c 1 env OMP_NUM_THREADS=1 MUJOCO_GL=egl python benchmarks/bench_make_demos.py \\
        --episodes 2000 --output /tmp/demos2000 --out benchmarks/results/make_demos_2000.json [-- --no-video ...]

Runs the CLI once in a subprocess (it inherits this process's CPU affinity: pin it with ``taskset``),
and records the seconds, the merge's seconds (from the CLI's last line), the episodes and frames of the
dataset, its size, the child's peak RSS, the CPU model (``lscpu``) and the load average before and after
(the machine may be shared). It measures; it asserts nothing about the timings.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import resource
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path


def cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return platform.processor()
    return next((line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name")), "")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, required=True)
    ap.add_argument("--output", required=True, help="dataset folder (deleted first if it exists)")
    ap.add_argument("--out", required=True, help="the JSON record")
    ap.add_argument("--note", default=None, help="free text stored in the record (e.g. the code's commit)")
    ap.add_argument("extra", nargs="*", help="more robodreamer-make-demos arguments, after --")
    args = ap.parse_args(argv)
    exe = Path(sys.executable).with_name("robodreamer-make-demos")
    cli = [str(exe) if exe.exists() else "robodreamer-make-demos", "--split", "train", "--episodes", str(args.episodes),
           "--output", args.output, *args.extra]  # fmt: skip
    if Path(args.output).exists():
        shutil.rmtree(args.output)
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    proc = subprocess.run(cli, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-4000:])
        raise SystemExit(f"robodreamer-make-demos failed ({proc.returncode})")
    merge = re.search(r"merged in ([0-9.]+) s", proc.stdout)
    info = json.loads((Path(args.output) / "meta/info.json").read_text())
    size = sum(p.stat().st_size for p in Path(args.output).rglob("*") if p.is_file())
    affinity = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    pinned = f"taskset -c {','.join(map(str, affinity))} " if affinity and len(affinity) < os.cpu_count() else ""
    record = {
        "command": pinned + shlex.join(["robodreamer-make-demos", *cli[1:]]),
        "benchmark_command": pinned + shlex.join(["python", *sys.argv]),
        "note": args.note,
        "episodes": info["total_episodes"],
        "frames": info["total_frames"],
        "seconds": round(seconds, 1),
        "seconds_merge": float(merge.group(1)) if merge else None,
        "seconds_per_episode": round(seconds / info["total_episodes"], 4),
        "dataset_mb": round(size / 1024**2, 1),
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, 1),
        "machine": {
            "cpu_model": cpu_model(), "cpus": os.cpu_count(), "affinity": affinity,
            "omp_num_threads": os.environ.get("OMP_NUM_THREADS"), "python": platform.python_version(),
            "load_average_1min_before_after": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        },
        "date": datetime.date.today().isoformat(),
    }  # fmt: skip
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
