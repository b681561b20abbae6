"""The colour-based plan-alignment score: expert successes pass, initial states mostly fail."""

import numpy as np
import pytest
from tabletop_helpers import downsample

from lerobot_robodreamer.envs.alignment import alignment_rate, detect, plan_alignment

MIN_PASS_64 = 0.97  # end frames of expert successes, at the env's 64 px
MIN_PASS_32 = 0.93  # ... and downsampled to the policy's 32 px
MAX_PASS_INITIAL = 0.15  # initial frames (nothing done yet)


def videos(rollouts, size):
    prep = (lambda f: f) if size == 64 else downsample
    return [np.stack([prep(r["first"]), prep(r["last"])]) for r in rollouts]


@pytest.mark.parametrize("size, floor", [(64, MIN_PASS_64), (32, MIN_PASS_32)])
def test_expert_end_frames_are_aligned(expert_rollouts, size, floor):
    ok = [r for r in expert_rollouts if r["success"]]
    rate = alignment_rate(videos(ok, size), [r["instruction"] for r in ok])
    assert rate >= floor, rate


@pytest.mark.parametrize("size", [64, 32])
def test_initial_frames_are_mostly_not_aligned(expert_rollouts, size):
    first_only = [v[:1] for v in videos(expert_rollouts, size)]
    rate = alignment_rate(first_only, [r["instruction"] for r in expert_rollouts])
    assert rate <= MAX_PASS_INITIAL, rate


def test_diagnostics(expert_rollouts):
    r = next(r for r in expert_rollouts if r["template"] == ("put", "on"))
    result = plan_alignment(np.stack([r["first"], r["last"]]), r["instruction"].text)
    assert result["aligned"] and result["score"] == 1.0
    assert set(result["checks"]) == {"object_found", "reference_found", "relation"}
    det = result["detections"][r["instruction"].obj]
    assert 0 < det["x"] < 1 and 0 < det["y"] < 1 and det["mass"] > 0


def synthetic(red_xy, blue_xy, size=64):
    """A grey image with a red and a blue 10 px square at pixel positions (x, y)."""
    img = np.full((size, size, 3), 128, np.uint8)
    for (x, y), rgb in ((red_xy, (220, 20, 20)), (blue_xy, (25, 60, 230))):
        img[y : y + 10, x : x + 10] = rgb
    return img[None]


def test_synthetic_relations():
    left = synthetic((10, 30), (26, 30))
    assert plan_alignment(left, "move red block to the left of blue block")["aligned"]
    assert not plan_alignment(left, "move red block to the right of blue block")["aligned"]
    assert plan_alignment(left, "push red block near blue block")["aligned"]
    far = synthetic((2, 2), (50, 50))
    assert not plan_alignment(far, "push red block near blue block")["aligned"]
    det = detect(left[0])
    assert det["green"] is None and det["bowl"] is None
    missing = plan_alignment(left, "move green block near blue block")
    assert not missing["aligned"] and missing["checks"]["object_found"] is False


@pytest.mark.parametrize("video", [np.zeros((64, 64, 3), np.uint8), np.zeros((2, 64, 64, 3), np.float32),
                                   np.zeros((2, 64, 64, 4), np.uint8)])
def test_bad_video(video):
    with pytest.raises(ValueError, match=r"\(T, H, W, 3\) uint8"):
        plan_alignment(video, "pick red block")


def test_bad_instruction():
    with pytest.raises(ValueError, match="Unknown tabletop instruction"):
        plan_alignment(synthetic((0, 0), (20, 20)), "stack everything")
