"""`robodreamer-make-demos`: a loadable LeRobotDataset v3, deterministic, resumable without duplicates."""

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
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


def file_bytes(root):
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(Path(root).rglob("*")) if p.is_file()}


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
    partial = tmp_path / "resumed" / make_demos.WORK_DIR / "shard-000001"
    assert partial.is_dir() and not partial.with_suffix(".done").exists()
    (partial / "data.parquet").write_bytes(b"PAR1 truncated by a hard kill")  # what a SIGKILL can leave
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
    assert file_bytes(tmp_path / "resumed") == file_bytes(tmp_path / "clean")  # the same files, byte for byte
    run(tmp_path / "resumed", *common, "--resume")  # complete: a no-op


@pytest.mark.parametrize("video", [False, True], ids=["image", "video"])
def test_output_matches_lerobot_dataset_writer(tmp_path, video):
    """The shard writer + merge write what LeRobotDataset.create / add_frame / save_episode write."""
    storage = ["--video" if video else "--no-video"]
    run(tmp_path / "demos", "--episodes", "3", "--image-size", "32", "--shard-size", "2", *storage)
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv

    env = RoboDreamerTabletopEnv(task="train", image_size=32)
    ref = LeRobotDataset.create(repo_id=REPO, fps=10, features=make_demos.dataset_features(32, video),
                                root=tmp_path / "ref", robot_type=make_demos.ROBOT_TYPE, use_videos=video)
    for i, task in enumerate(planned_tasks(3)):
        for frame in make_demos.generate_episode(env, task, i, 0)[0]:
            ref.add_frame({**frame, "task": task})
        ref.save_episode()
    ref.finalize()
    env.close()
    new, old = tmp_path / "demos", tmp_path / "ref"
    for rel in ("meta/info.json", "meta/stats.json"):
        assert json.loads((new / rel).read_text()) == json.loads((old / rel).read_text()), rel
    for rel in ("data/chunk-000/file-000.parquet", "meta/episodes/chunk-000/file-000.parquet", "meta/tasks.parquet"):
        a, b = pq.read_table(new / rel), pq.read_table(old / rel)
        assert a.schema.equals(b.schema) and a.equals(b), rel  # images: the same PNG bytes
    hf_info = [json.loads(pq.read_schema(r / "data/chunk-000/file-000.parquet").metadata[b"huggingface"])["info"]
               for r in (new, old)]  # fmt: skip
    assert hf_info[0] == hf_info[1]  # LeRobot's also holds a random `fingerprint`
    assert pq.ParquetFile(new / "data/chunk-000/file-000.parquet").num_row_groups == 3  # one per episode
    if video:
        a, b = (LeRobotDataset(REPO, root=r, video_backend="pyav") for r in (new, old))
        for i in (0, 40, a.num_frames - 1):
            np.testing.assert_array_equal(np.asarray(a[i][OBS_IMAGE]), np.asarray(b[i][OBS_IMAGE]))


def test_each_shard_is_read_once_and_no_output_is_read_back(tmp_path, monkeypatch):
    """The writing is linear: the merge reads every shard file once and never rereads what it wrote
    (lerobot's aggregate_datasets reread the growing data file for every shard)."""
    out, reads = tmp_path / "demos", []
    real_file, real_read_table = pq.ParquetFile, pq.read_table

    def name(source):  # a path, or a file object opened by pandas / datasets / fsspec
        path_like = isinstance(source, str | Path)
        return str(source if path_like else getattr(source, "path", getattr(source, "name", source)))

    class RecordingParquetFile(real_file):
        def __init__(self, source, *args, **kwargs):
            reads.append(name(source))
            super().__init__(source, *args, **kwargs)

    def recording_read_table(source, *args, **kwargs):
        reads.append(name(source))
        return real_read_table(source, *args, **kwargs)

    monkeypatch.setattr(pq, "ParquetFile", RecordingParquetFile)
    monkeypatch.setattr(pq, "read_table", recording_read_table)
    run(out, "--episodes", "6", "--no-video", "--image-size", "32", "--shard-size", "2")
    monkeypatch.undo()
    reads = [Path(r).resolve().relative_to(out.resolve()) for r in reads if str(out) in r]
    shard_files = [r for r in reads if r.parts[1].startswith("shard-")]  # .robodreamer_demos/shard-NNNNNN/...
    assert {r.parts[1] for r in shard_files} == {f"shard-{k:06d}" for k in range(3)}  # all three were read
    assert max(Counter(shard_files).values()) == 1, Counter(shard_files)  # ... once each
    assert [r for r in reads if r not in shard_files] == []  # and nothing written was read back
    assert LeRobotDataset(REPO, root=out).num_episodes == 6


@pytest.mark.parametrize("video", [False, True], ids=["image", "video"])
def test_merge_starts_new_files_at_the_size_limits(tmp_path, video):
    """Past `data_files_size_in_mb` / `video_files_size_in_mb` the merge opens the next file; the frames
    read back are the same as from one file."""
    from lerobot_robodreamer.envs import demo_writer
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv

    env = RoboDreamerTabletopEnv(task="train", image_size=32)
    features, tasks = make_demos.dataset_features(32, video), planned_tasks(3)
    table = list(dict.fromkeys(tasks))  # the task table: first appearances
    shards, first = [tmp_path / "s0", tmp_path / "s1"], 0
    for shard, episodes in zip(shards, ([0, 1], [2]), strict=True):
        writer = demo_writer.ShardWriter(shard, features, 10, table, episodes[0], first)
        for i in episodes:
            writer.add_episode(make_demos.generate_episode(env, tasks[i], i, 0)[0], tasks[i])
        writer.close()
        first += writer.num_frames
    env.close()
    common = {"repo_id": REPO, "fps": 10, "features": features, "robot_type": make_demos.ROBOT_TYPE, "tasks": table}
    demo_writer.merge_shards(shards, tmp_path / "one", **common)
    demo_writer.merge_shards(shards, tmp_path / "many", **common, data_files_size_in_mb=0.01,
                             video_files_size_in_mb=0.001)  # fmt: skip
    kind = "videos" if video else "data"
    assert len(list((tmp_path / "one" / kind).rglob("file-*"))) == 1
    assert len(list((tmp_path / "many" / kind).rglob("file-*"))) == 3  # one per episode
    one, many = (LeRobotDataset(REPO, root=tmp_path / r, video_backend="pyav") for r in ("one", "many"))
    assert many.num_frames == one.num_frames == first and many.num_episodes == 3
    for i in (0, 36, first - 1):
        a, b = one[i], many[i]
        assert a["episode_index"] == b["episode_index"] and a["index"] == b["index"] and a["task"] == b["task"]
        np.testing.assert_array_equal(np.asarray(a[OBS_IMAGE]), np.asarray(b[OBS_IMAGE]))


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


def test_detour_demonstrations_start_where_the_gripper_headed_for_a_wrong_block(tmp_path, capsys):
    """--detour-steps/--detour-fraction: the chosen episodes start with the gripper moved from home at the travel
    height (towards a block the instruction does not name); the others are the plain demonstrations."""
    from lerobot_robodreamer.envs.expert import HOVER_Z

    plain, detour = tmp_path / "plain", tmp_path / "detour"
    run(plain, "--episodes", "6", "--no-video", "--image-size", "32")
    run(detour, "--episodes", "6", "--no-video", "--image-size", "32", "--detour-steps", "8", "--detour-fraction", "0.5")
    _, a, _ = columns(plain)
    _, b, _ = columns(detour)
    chosen = [make_demos.is_detour_episode(i, 0, 0.5) for i in range(6)]
    assert 0 < sum(chosen) < 6
    for i, is_detour in enumerate(chosen):
        first_a = a[OBS_STATE][np.flatnonzero(a["episode_index"] == i)[0]]
        first_b = b[OBS_STATE][np.flatnonzero(b["episode_index"] == i)[0]]
        if is_detour:
            assert np.linalg.norm(first_b[:2] - first_a[:2]) > 0.01, i  # moved in the plane
            assert abs(first_b[2] - HOVER_Z) < abs(first_a[2] - HOVER_Z) + 1e-6, i  # towards the travel height
        else:
            assert np.array_equal(a[ACTION][a["episode_index"] == i], b[ACTION][b["episode_index"] == i])
    record = json.loads((detour / make_demos.RECORD_FILE).read_text())
    assert (record["detour_steps"], record["detour_fraction"]) == (8, 0.5)
    with pytest.raises(SystemExit):
        run(tmp_path / "bad", "--episodes", "1", "--detour-steps", "3", "--detour-fraction", "-0.1")
    assert "--detour-fraction" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # mid-episode detours are detours: --detour-latest needs --detour-steps
        run(tmp_path / "bad2", "--episodes", "1", "--detour-latest", "30")
    assert "--detour-latest" in capsys.readouterr().err


def test_episode_assignment_is_deterministic_and_held_out():
    instructions = load_split()["train"]
    first = [make_demos.episode_instruction(instructions, i, 0) for i in range(2 * len(instructions))]
    assert first == [make_demos.episode_instruction(instructions, i, 0) for i in range(2 * len(instructions))]
    assert sorted(first[: len(instructions)]) == sorted(instructions)  # balanced: each once per pass
    assert make_demos.episode_seed(0, 0, 0) >= DEMO_SEED_BASE
    assert len({make_demos.episode_seed(i, a, s) for i in range(20) for a in range(3) for s in range(3)}) == 180


def test_recovery_demonstrations_replace_the_chosen_episodes(tmp_path, capsys):
    """--perturb-steps/--perturb-fraction: the chosen episodes start where the perturbation left the scene
    (not at the reset state, where the gripper is at home); the others are the plain demonstrations."""
    plain, recovery = tmp_path / "plain", tmp_path / "recovery"
    run(plain, "--episodes", "6", "--no-video", "--image-size", "32")
    run(recovery, "--episodes", "6", "--no-video", "--image-size", "32", "--perturb-steps", "6", "--perturb-fraction", "0.5")
    _, a, _ = columns(plain)
    _, b, _ = columns(recovery)
    chosen = [make_demos.is_recovery_episode(i, 0, 0.5) for i in range(6)]
    assert 0 < sum(chosen) < 6
    for i, is_recovery in enumerate(chosen):
        first_a = a[OBS_STATE][np.flatnonzero(a["episode_index"] == i)[0]]
        first_b = b[OBS_STATE][np.flatnonzero(b["episode_index"] == i)[0]]
        assert np.array_equal(first_a, first_b) != is_recovery, i
        if not is_recovery:
            assert np.array_equal(a[ACTION][a["episode_index"] == i], b[ACTION][b["episode_index"] == i])
    record = json.loads((recovery / make_demos.RECORD_FILE).read_text())
    assert (record["perturb_steps"], record["perturb_fraction"]) == (6, 0.5)
    with pytest.raises(SystemExit):
        run(tmp_path / "bad", "--episodes", "1", "--perturb-steps", "3", "--perturb-fraction", "1.5")
    assert "--perturb-fraction" in capsys.readouterr().err
