"""`robodreamer-make-demos`: a loadable LeRobotDataset v3, deterministic, resumable without duplicates."""

import json

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE

from lerobot_robodreamer.dataset_meta import read_components_file
from lerobot_robodreamer.envs import make_demos
from lerobot_robodreamer.envs.split import DEMO_SEED_BASE, load_split
from lerobot_robodreamer.language import parse_instruction

REPO = "local/robodreamer_tabletop"


def run(out, *extra):
    make_demos.main(["--split", "train", "--output", str(out), *extra])


def planned_tasks(n, seed=0):
    return [make_demos.episode_instruction(load_split()["train"], i, seed) for i in range(n)]


def columns(root):
    ds = LeRobotDataset(REPO, root=root)
    hf = ds.hf_dataset.with_format("numpy")
    tasks = ds.meta.tasks.index.tolist()
    return ds, {k: np.asarray(hf[k]) for k in (ACTION, OBS_STATE, "episode_index", "frame_index")}, \
        [tasks[i] for i in np.asarray(hf["task_index"])]


def test_images_dataset(tmp_path):
    out = tmp_path / "demos"
    run(out, "--episodes", "3", "--no-video", "--image-size", "32", "--shard-size", "2")
    ds, cols, frame_tasks = columns(out)
    assert ds.num_episodes == 3 and ds.fps == 10
    feats = ds.meta.features
    assert feats[OBS_IMAGE]["dtype"] == "image" and tuple(feats[OBS_IMAGE]["shape"]) == (32, 32, 3)
    assert feats[OBS_STATE]["names"] == make_demos.STATE_NAMES and feats[ACTION]["names"] == make_demos.ACTION_NAMES
    expected = planned_tasks(3)
    per_episode = [frame_tasks[int(np.flatnonzero(cols["episode_index"] == e)[0])] for e in range(3)]
    assert per_episode == expected
    assert all(t == expected[e] for t, e in zip(frame_tasks, cols["episode_index"], strict=True))
    item = ds[0]
    assert item[OBS_IMAGE].shape == (3, 32, 32) and item["task"] == expected[0]
    assert read_components_file(out) == {t: parse_instruction(t) for t in expected}
    record = json.loads((out / make_demos.RECORD_FILE).read_text())
    assert record["episodes"] == 3 and record["expert_failed_attempts"] >= 0
    assert not (out / make_demos.WORK_DIR).exists()
    # the last frame of an episode is its successful end state, paired with a no-op move
    last = np.flatnonzero(cols["episode_index"] == 0)[-1]
    assert np.all(cols[ACTION][last][:3] == 0)


def test_video_dataset(tmp_path):
    out = tmp_path / "demos"
    run(out, "--episodes", "3", "--video", "--shard-size", "3")
    ds = LeRobotDataset(REPO, root=out, video_backend="pyav")
    assert ds.num_episodes == 3 and ds.meta.features[OBS_IMAGE]["dtype"] == "video"
    assert ds.meta.info.features[OBS_IMAGE]["info"]["video.fps"] == 10
    frame = ds[ds.num_frames - 1][OBS_IMAGE]
    assert frame.shape == (3, 64, 64) and 0.0 <= float(frame.min()) and float(frame.max()) <= 1.0
    assert sorted(ds.meta.tasks.index) == sorted(set(planned_tasks(3)))


def test_interrupted_run_resumes_to_the_clean_result(tmp_path, monkeypatch):
    common = ["--episodes", "5", "--no-video", "--image-size", "32", "--shard-size", "2", "--seed", "3"]
    run(tmp_path / "clean", *common)

    real, calls = make_demos.generate_episode, {"n": 0}

    def crash_after_three(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 3:  # mid-way through the second shard
            raise KeyboardInterrupt("simulated interruption")
        return real(*args, **kwargs)

    monkeypatch.setattr(make_demos, "generate_episode", crash_after_three)
    with pytest.raises(KeyboardInterrupt):
        run(tmp_path / "resumed", *common)
    monkeypatch.setattr(make_demos, "generate_episode", real)
    with pytest.raises(SystemExit):  # refused without --resume
        run(tmp_path / "resumed", *common)
    run(tmp_path / "resumed", *common, "--resume")

    _, clean, clean_tasks = columns(tmp_path / "clean")
    ds, resumed, resumed_tasks = columns(tmp_path / "resumed")
    assert ds.num_episodes == 5 and resumed_tasks == clean_tasks
    for key in clean:
        np.testing.assert_array_equal(resumed[key], clean[key])
    clean_ds = LeRobotDataset(REPO, root=tmp_path / "clean")
    np.testing.assert_array_equal(np.asarray(ds[ds.num_frames - 1][OBS_IMAGE]),
                                  np.asarray(clean_ds[ds.num_frames - 1][OBS_IMAGE]))
    run(tmp_path / "resumed", *common, "--resume")  # complete: a no-op


def test_refusals(tmp_path, capsys):
    out = tmp_path / "demos"
    out.mkdir()
    (out / "something").write_text("x")
    with pytest.raises(SystemExit) as err:
        run(out, "--episodes", "1")
    assert err.value.code == 2 and "--resume" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        make_demos.main(["--split", "validation", "--episodes", "1", "--output", str(tmp_path / "x")])
    assert "Unknown split name 'validation'" in capsys.readouterr().err


def test_resume_with_other_arguments_is_refused(tmp_path, monkeypatch):
    out = tmp_path / "demos"
    monkeypatch.setattr(make_demos, "generate_episode", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("stop")))
    with pytest.raises(RuntimeError):
        run(out, "--episodes", "2", "--no-video")
    with pytest.raises(SystemExit):
        run(out, "--episodes", "2", "--no-video", "--seed", "1", "--resume")


def test_episode_assignment_is_deterministic_and_held_out():
    instructions = load_split()["train"]
    first = [make_demos.episode_instruction(instructions, i, 0) for i in range(2 * len(instructions))]
    assert first == [make_demos.episode_instruction(instructions, i, 0) for i in range(2 * len(instructions))]
    assert sorted(first[: len(instructions)]) == sorted(instructions)  # balanced: each once per pass
    assert make_demos.episode_seed(0, 0, 0) >= DEMO_SEED_BASE
    assert len({make_demos.episode_seed(i, a, s) for i in range(20) for a in range(3) for s in range(3)}) == 180
