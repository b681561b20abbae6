"""The installed `robodreamer-convert-rt1` command, its error exits, and the datatrove front end."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from rt1_helpers import assert_same_episodes, episode_contents, load_dataset, write_tiny_dataset

from lerobot_robodreamer_converters.convert_rt1 import ConversionOptions, main


def console_script() -> str:
    script = Path(sys.executable).parent / "robodreamer-convert-rt1"
    found = str(script) if script.exists() else shutil.which("robodreamer-convert-rt1")
    if found is None:
        pytest.skip("robodreamer-convert-rt1 is not installed (pip install -e .)")
    return found


def test_console_script_converts_the_sample(rt1_sample, tmp_path):
    output = tmp_path / "rt1_sample"
    command = [console_script(), "--input", str(rt1_sample), "--output", str(output), "--repo-id", "local/test_rt1",
               "--no-video", "--max-episodes", "2"]  # fmt: skip
    result = subprocess.run(
        command, capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}, timeout=300
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "Wrote 2 episodes" in result.stdout
    assert load_dataset(output).num_episodes == 2


@pytest.mark.parametrize(
    "args, message",
    [
        (["--input", "{tmp}/missing"], "does not exist"),
        (["--input", "{tmp}"], "dataset_info.json not found"),
        (["--input", "{tmp}", "--resume", "--overwrite"], "exclude each other"),
        (["--input", "{tmp}", "--workers", "0"], "--workers must be >= 1"),
    ],
)
def test_cli_errors_exit_nonzero_with_a_message(tmp_path, capsys, args, message):
    argv = [a.format(tmp=tmp_path) for a in args] + ["--output", str(tmp_path / "out"), "--repo-id", "local/x"]
    assert main(argv) != 0
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


# datatrove's own multiprocess Manager forks; nothing of ours runs in that child.
@pytest.mark.filterwarnings("ignore:This process .* is multi-threaded:DeprecationWarning")
def test_datatrove_local_executor_gives_the_cli_dataset(tmp_path):
    pytest.importorskip("datatrove", reason="datatrove is optional: pip install -e '.[datatrove]'")
    from rt1_helpers import run_convert

    from lerobot_robodreamer_converters.datatrove_step import make_executors

    dataset = write_tiny_dataset(tmp_path / "tfds", [2, 2, 1])
    run_convert(dataset, tmp_path / "cli")
    options = ConversionOptions(input=dataset, output=tmp_path / "dt", repo_id="local/test_rt1", use_videos=False)
    _, merge = make_executors(options, tasks=2, logs_dir=tmp_path / "logs")
    merge.run()
    assert_same_episodes(episode_contents(tmp_path / "dt"), episode_contents(tmp_path / "cli"))
