"""Throughput and memory of `robodreamer-convert-rt1` on a synthetic multi-shard RT-1 dataset.

Builds the dataset by replicating the records of the TFDS-written sample (shared/fixtures/rt1_tfds_sample)
into `--shards` shards of `--episodes-per-shard` episodes, converts it with 1 and 2 workers (default video
storage; `--no-video` adds image-storage runs), and reports episodes/s, frames/s, MB/s of TFRecord input
and peak RSS (largest process, and all processes together), sampled from the process tree of each run.
Measures; asserts nothing. Writes benchmarks/results/convert_rt1.json and prints an estimate for full RT-1.

    .venv/bin/python benchmarks/bench_convert_rt1.py            # 4 shards x 16 episodes, workers 1 and 2
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SAMPLE = Path("fixtures") / "rt1_tfds_sample" / "fractal20220817_data" / "0.1.0"
RT1_EPISODES, RT1_GIB = 87_212, 111  # the published train split (see shared/notes/rt1-rlds.md)

# Runs in the child: one conversion, timed inside (so interpreter start-up is not counted).
CHILD = """
import json, sys, time
from pathlib import Path
from lerobot_robodreamer_converters.convert_rt1 import ConversionOptions, convert
args = json.loads(sys.argv[1])
start = time.perf_counter()
report = convert(ConversionOptions(input=Path(args["input"]), output=Path(args["output"]), repo_id="local/bench_rt1",
                                   workers=args["workers"], use_videos=args["use_videos"]))
seconds = time.perf_counter() - start
print(json.dumps({"seconds": seconds, "seconds_merge": report.seconds_merge, "episodes": report.episodes,
                  "frames": report.frames, "input_bytes": report.input_bytes}))
"""


def run_and_watch_memory(command: list[str], env: dict) -> tuple[subprocess.CompletedProcess, dict]:
    """Run `command`, sampling the RSS of it and all its descendants (workers, forkserver) every 0.1 s."""
    import psutil

    # Output goes to files, not pipes: a pipe nobody reads while polling fills up (the AV1 encoder logs a
    # lot) and blocks the child.
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        process = subprocess.Popen(command, stdout=out, stderr=err, text=True, env=env)
        root, largest, total = psutil.Process(process.pid), 0, 0
        while process.poll() is None:
            try:
                tree = [root, *root.children(recursive=True)]
                rss = [p.memory_info().rss for p in tree]
            except psutil.Error:  # a process ended between listing and reading
                continue
            largest, total = max(largest, *rss), max(total, sum(rss))
            time.sleep(0.1)
        out.seek(0), err.seek(0)
        stdout, stderr = out.read(), err.read()
    memory = {"peak_rss_largest_process_mib": largest / 2**20, "peak_rss_all_processes_mib": total / 2**20}
    return subprocess.CompletedProcess(command, process.returncode, stdout, stderr), memory


def find_sample() -> Path:
    for shared in (os.environ.get("ROBODREAMER_SHARED"), REPO.parent / "shared"):
        if shared and (Path(shared) / SAMPLE / "dataset_info.json").is_file():
            return Path(shared) / SAMPLE
    sys.exit(f"RT-1 sample not found under {REPO.parent / 'shared'}; set ROBODREAMER_SHARED.")


def run_one(input_dir: Path, output: Path, workers: int, use_videos: bool) -> dict:
    args = json.dumps({"input": str(input_dir), "output": str(output), "workers": workers, "use_videos": use_videos})
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result, memory = run_and_watch_memory([sys.executable, "-c", CHILD, args], env)
    if result.returncode != 0:
        sys.exit(f"conversion failed:\n{result.stderr[-4000:]}")
    measured = {**json.loads(result.stdout.strip().splitlines()[-1]), **memory}
    seconds = measured["seconds"]
    return {
        "workers": workers,
        "storage": "video" if use_videos else "image",
        **measured,
        "episodes_per_s": measured["episodes"] / seconds,
        "frames_per_s": measured["frames"] / seconds,
        "input_mb_per_s": measured["input_bytes"] / 1e6 / seconds,
    }


def reader_peak_mib(tfds_dir: Path) -> float:
    """Peak Python-heap memory (tracemalloc) of reading and decoding every episode of `tfds_dir`, no writer."""
    import tracemalloc

    from lerobot_robodreamer_converters.episode import EpisodeDecoder
    from lerobot_robodreamer_converters.mapping import RT1
    from lerobot_robodreamer_converters.tfds_metadata import load_tfds_dataset
    from lerobot_robodreamer_converters.tfrecord import iter_records

    dataset = load_tfds_dataset(tfds_dir)
    decoder = EpisodeDecoder(RT1, dataset)
    tracemalloc.start()
    for shard in dataset.shard_paths("train"):
        for index, payload in enumerate(iter_records(shard)):
            decoder.decode(payload, shard, index)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def report(run: dict) -> None:
    print(
        f"{run['layout']} shards, workers={run['workers']}, {run['storage']}: {run['episodes']} episodes in "
        f"{run['seconds']:.1f} s = {run['episodes_per_s']:.2f} episodes/s, {run['frames_per_s']:.1f} frames/s, "
        f"{run['input_mb_per_s']:.2f} MB/s input; peak RSS {run['peak_rss_largest_process_mib']:.0f} MiB "
        f"largest process, {run['peak_rss_all_processes_mib']:.0f} MiB all processes"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shards", type=int, default=4)
    parser.add_argument("--episodes-per-shard", type=int, default=16)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--no-video", action="store_true", help="Also measure image (PNG) storage.")
    parser.add_argument("--output", type=Path, default=REPO / "benchmarks" / "results" / "convert_rt1.json")
    args = parser.parse_args()

    from lerobot_robodreamer_converters.testing import replicate_tfds_dataset

    load_before = os.getloadavg()[0]  # the machine may be shared: say how busy it was
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench_rt1_") as tmp:
        tmp = Path(tmp)
        sample, total = find_sample(), args.shards * args.episodes_per_shard
        source = replicate_tfds_dataset(
            sample, tmp / "many" / "fractal20220817_data" / "0.1.0", args.shards, args.episodes_per_shard
        )
        layout = f"{args.shards}x{args.episodes_per_shard}"
        for use_videos in [True, False] if args.no_video else [True]:
            for workers in args.workers:
                runs.append(
                    run_one(source, tmp / f"out_{workers}_{use_videos}", workers, use_videos) | {"layout": layout}
                )
                report(runs[-1])
        # Same episodes in one shard: memory must not grow with the shard (records are streamed).
        one_shard = replicate_tfds_dataset(sample, tmp / "one" / "fractal20220817_data" / "0.1.0", 1, total)
        runs.append(run_one(one_shard, tmp / "out_one_shard", 1, True) | {"layout": f"1x{total}"})
        report(runs[-1])
        # The reader alone, on one shard 8x bigger again: its peak is one episode, not one shard.
        big_shard = replicate_tfds_dataset(sample, tmp / "big" / "fractal20220817_data" / "0.1.0", 1, 8 * total)
        reader = {f"1x{total}": reader_peak_mib(one_shard), f"1x{8 * total}": reader_peak_mib(big_shard)}
        print(f"reader + decoder alone, peak traced memory: {reader} MiB")

    best = max(
        (r for r in runs if r["storage"] == "video" and r["layout"] == layout), key=lambda r: r["episodes_per_s"]
    )
    by_episodes_h = RT1_EPISODES / best["episodes_per_s"] / 3600
    by_bytes_h = RT1_GIB * 2**30 / 1e6 / best["input_mb_per_s"] / 3600
    estimate = {
        "workers": best["workers"],
        "hours_by_episodes_per_s": by_episodes_h,
        "hours_by_input_mb_per_s": by_bytes_h,
        "note": "A bracket, not a prediction. The episodes/s figure assumes episodes as short as the sample's "
        "(RT-1's are longer, so it is optimistic); the MB/s figure assumes the sample's cost per input byte "
        "(RT-1's real JPEGs carry many more bytes per pixel, so it is pessimistic). Both scale with free cores.",
    }
    print(
        f"Full RT-1 ({RT1_EPISODES:,} episodes, ~{RT1_GIB} GiB) on this machine with {best['workers']} workers: "
        f"~{by_episodes_h:.0f} h at the measured episodes/s, ~{by_bytes_h:.1f} h at the measured input MB/s."
    )
    result = {
        "command": "python benchmarks/bench_convert_rt1.py " + " ".join(sys.argv[1:]),
        "dataset": {"shards": args.shards, "episodes_per_shard": args.episodes_per_shard, "source": str(SAMPLE)},
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "load_average_1min_before_after": [load_before, os.getloadavg()[0]],
        },
        "date": time.strftime("%Y-%m-%d"),
        "runs": runs,
        "reader_peak_traced_mib_by_shard_layout": reader,
        "full_rt1_estimate": estimate,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(f"Saved {args.output}")


if __name__ == "__main__":
    main()
