"""The compositional split: reproducible from its seed, and every test instruction a novel combination."""

import json

import pytest

from lerobot_robodreamer.envs import split
from lerobot_robodreamer.envs.tasks import all_instructions, parse_task


@pytest.fixture(scope="module")
def stored():
    return json.loads((split.SPLITS_DIR / f"{split.DEFAULT_SPLIT}.json").read_text())


def test_regenerating_gives_the_stored_file(stored):
    assert split.generate_split(stored["seed"]) == stored


def test_unseen_instructions_are_novel_combinations_of_seen_components(stored):
    train = set(stored["train"])
    train_components = {c for t in train for c in parse_task(t).components}
    assert stored["test_unseen"]
    for text in stored["test_unseen"]:
        ins = parse_task(text)
        assert text not in train
        assert len(ins.components) == 2
        assert set(ins.components) <= train_components, text
        # each component is seen with *other* partners
        for comp in ins.components:
            assert any(comp in parse_task(t).components for t in train), (text, comp)


def test_split_partitions_the_templates(stored):
    every = {i.text for i in all_instructions()}
    assert set(stored["train"]) | set(stored["test_unseen"]) == every
    assert not set(stored["train"]) & set(stored["test_unseen"])
    assert set(stored["test_seen"]) <= set(stored["train"])
    assert {parse_task(t).verb for t in stored["test_unseen"]} == {"pick", "move", "push", "put", "place"}


def test_seen_test_uses_held_out_seeds(stored):
    assert stored["demo_seed_base"] == split.DEMO_SEED_BASE > 1000 + 10_000  # lerobot-eval starts at 1000


def test_resolve_task():
    assert [i.text for i in split.resolve_task("test_unseen")] == split.load_split()["test_unseen"]
    both = split.resolve_task("pick red block, move red block near blue block")
    assert [i.text for i in both] == ["pick red block", "move red block near blue block"]


@pytest.mark.parametrize("task, match", [("test_unknown", "Unknown split name 'test_unknown'"),
                                         ("", "empty"), ("move the red block", "Unknown tabletop instruction")])
def test_resolve_task_errors(task, match):
    with pytest.raises(ValueError, match=match):
        split.resolve_task(task)


def test_unknown_split_version():
    with pytest.raises(ValueError, match="Unknown split version 'v0'"):
        split.load_split("v0")
