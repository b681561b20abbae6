"""The grounding-map check (benchmarks/tabletop_grounding_maps.py): its geometry, seeds and input errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench_scripts import load_benchmark

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def maps():
    return load_benchmark("tabletop_grounding_maps")


def test_a_peak_is_near_a_block_within_its_radius_in_cells(maps):
    # an 8 x 8 grid: cell (5, 2) has its centre at (0.6875, 0.3125)
    assert maps.near_cells((5, 2), (0.69, 0.31), 8, 0.05)
    assert maps.near_cells((5, 2), (0.5625, 0.3125), 8, 1.0)  # the next cell to the left
    assert not maps.near_cells((5, 2), (0.4375, 0.3125), 8, 1.0)  # two cells to the left
    assert maps.near_cells((5, 2), (0.4375, 0.3125), 8, 2.0)


def test_chance_counts_the_cells_a_uniform_peak_could_hit(maps):
    assert maps.chance((0.5 + 1 / 16, 0.5 + 1 / 16), 8, 1.0) == pytest.approx(9 / 64)  # a 3 x 3 block of cells
    assert maps.chance((1 / 16, 1 / 16), 8, 1.0) == pytest.approx(4 / 64)  # a corner: 2 x 2


def test_seeds_parse_as_a_range_or_a_list(maps):
    assert maps.parse_seeds("1000-1003") == [1000, 1001, 1002, 1003]
    assert maps.parse_seeds("7,9") == [7, 9]
    with pytest.raises(SystemExit, match="--seeds 'x'"):
        maps.parse_seeds("x")


def test_a_checkpoint_without_grounding_is_refused_by_name(maps, tmp_path):
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_policy_robodreamer import RoboDreamerConfig, RoboDreamerPolicy

    config = RoboDreamerConfig(device="cpu", unet_channels=(8, 16), attention_levels=(False, True), norm_groups=4,
                               idm_backbone="small_cnn",
                               input_features={"observation.image": PolicyFeature(FeatureType.VISUAL, (3, 32, 32)),
                                               "observation.state": PolicyFeature(FeatureType.STATE, (4,))},
                               output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))})
    from lerobot.policies.factory import make_pre_post_processors

    RoboDreamerPolicy(config).save_pretrained(tmp_path / "plain")  # grounding_channels=0: the paper's U-Net
    for processor in make_pre_post_processors(config):
        processor.save_pretrained(tmp_path / "plain")
    with pytest.raises(SystemExit, match="has no grounding network"):
        maps.main(["--checkpoint", str(tmp_path / "plain"), "--instructions", "pick red block", "--seeds", "1000"])


def test_the_shipped_checkpoint_scores_a_verb_phrase_without_a_relation(maps, capsys):
    """An instruction with no relation leaves the relation's tests without episodes; the summary line says so."""
    report = maps.main(["--checkpoint", str(REPO / "checkpoints" / "robodreamer_tabletop_cpu"),
                        "--instructions", "pick red block", "--seeds", "1000"])
    result = next(iter(report["checkpoints"].values()))
    assert any(v["episodes"] == 0 and v["chance"] is None for v in result.values())
    assert any(v["episodes"] > 0 for v in result.values())
    assert "0/0" in capsys.readouterr().out
