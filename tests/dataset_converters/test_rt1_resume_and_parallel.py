"""Resumable, atomic, parallel: an interrupted conversion resumed ends with exactly the episodes of a clean
run; a finished output is never overwritten by accident; --workers 2 gives the --workers 1 dataset."""

from __future__ import annotations

import pytest
from rt1_helpers import assert_same_episodes, episode_contents, run_convert

from lerobot_robodreamer_converters.episode import EpisodeDecoder
from lerobot_robodreamer_converters.errors import ConversionError


class Interrupted(Exception):
    """Stands for a crash or Ctrl-C in the middle of a conversion."""


@pytest.fixture(scope="module")
def clean_run(tmp_path_factory):
    from rt1_helpers import write_tiny_dataset

    root = tmp_path_factory.mktemp("clean")
    dataset = write_tiny_dataset(root / "tfds", [3, 3])
    run_convert(dataset, root / "out")
    return dataset, episode_contents(root / "out")


def count_decodes(monkeypatch, fail_after: int | None = None) -> list:
    """Patch the decoder to count episodes (and raise Interrupted once `fail_after` have been decoded)."""
    calls, decode = [], EpisodeDecoder.decode

    def counting_decode(self, payload, shard, record_index):
        if fail_after is not None and len(calls) == fail_after:
            raise Interrupted(f"simulated crash before {shard} record {record_index}")
        calls.append((shard, record_index))
        return decode(self, payload, shard, record_index)

    monkeypatch.setattr(EpisodeDecoder, "decode", counting_decode)
    return calls


def test_resume_after_interruption_equals_a_clean_run(clean_run, tmp_path, monkeypatch):
    dataset, clean = clean_run
    output = tmp_path / "out"
    with monkeypatch.context() as patch:
        count_decodes(patch, fail_after=4)  # shard 0 complete (3 episodes), shard 1 stopped after 1
        with pytest.raises(Interrupted):
            run_convert(dataset, output)
    assert (output / ".partial" / "part-00000.done.json").is_file()
    assert not (output / ".partial" / "part-00001.done.json").exists()
    assert not (output / "meta").exists()  # nothing looks like a dataset yet

    with pytest.raises(ConversionError, match=r"--resume .*--overwrite"):
        run_convert(dataset, output)  # a plain rerun must not silently mix in the partial work

    calls = count_decodes(monkeypatch)
    report = run_convert(dataset, output, resume=True)
    assert sorted({record for shard, record in calls}) == [0, 1, 2] and all("00001-of" in shard for shard, _ in calls)
    assert report.episodes == 6
    assert_same_episodes(episode_contents(output), clean)  # same episodes, same frames, in order, no duplicates
    assert not (output / ".partial").exists()


def test_resume_after_interrupted_merge(clean_run, tmp_path, monkeypatch):
    import lerobot.datasets.aggregate

    dataset, clean = clean_run
    output = tmp_path / "out"
    with monkeypatch.context() as patch:
        patch.setattr(
            lerobot.datasets.aggregate, "aggregate_datasets", lambda **kw: (_ for _ in ()).throw(Interrupted())
        )
        with pytest.raises(Interrupted):
            run_convert(dataset, output)
    calls = count_decodes(monkeypatch)
    run_convert(dataset, output, resume=True)
    assert calls == []  # every part was complete: only the merge was redone
    assert_same_episodes(episode_contents(output), clean)


def test_finished_output_is_kept_unless_overwrite(clean_run, tmp_path, monkeypatch):
    dataset, clean = clean_run
    output = tmp_path / "out"
    run_convert(dataset, output, max_episodes=2)
    with pytest.raises(ConversionError, match=r"already holds a finished dataset.*--overwrite"):
        run_convert(dataset, output)
    calls = count_decodes(monkeypatch)
    assert run_convert(dataset, output, resume=True).episodes == 2  # finished: nothing redone
    assert calls == []
    run_convert(dataset, output, overwrite=True)
    assert_same_episodes(episode_contents(output), clean)


def test_foreign_output_is_refused(clean_run, tmp_path):
    dataset, _ = clean_run
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("mine")
    with pytest.raises(ConversionError, match=r"already holds files"):
        run_convert(dataset, tmp_path / "out")
    with pytest.raises(ConversionError, match=r"--resume: .* holds neither a conversion in progress"):
        run_convert(dataset, tmp_path / "out", resume=True)
    with pytest.raises(ConversionError, match=r"--overwrite: refusing to delete .*notes\.txt"):
        run_convert(dataset, tmp_path / "out", overwrite=True)
    assert (tmp_path / "out" / "notes.txt").read_text() == "mine"


def test_resume_with_other_settings_is_refused(clean_run, tmp_path, monkeypatch):
    dataset, _ = clean_run
    output = tmp_path / "out"
    with monkeypatch.context() as patch:
        count_decodes(patch, fail_after=1)
        with pytest.raises(Interrupted):
            run_convert(dataset, output)
    with pytest.raises(ConversionError, match=r"other settings \(image_size differ"):
        run_convert(dataset, output, resume=True, image_size=(12, 16))


def test_two_workers_give_the_one_worker_dataset(clean_run, tmp_path):
    dataset, clean = clean_run
    report = run_convert(dataset, tmp_path / "out", workers=2)
    assert report.episodes == 6
    assert_same_episodes(episode_contents(tmp_path / "out"), clean)
