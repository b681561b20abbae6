"""The oracle-plan diagnostic's scoring: a model that imagines nothing scores exactly like the no-change plan."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench_scripts import load_benchmark

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "checkpoints" / "robodreamer_tabletop_cpu"


@pytest.fixture(scope="module")
def oracle_plans():
    return load_benchmark("tabletop_oracle_plans")


def test_a_still_plan_scores_like_the_no_change_reference(oracle_plans):
    import lerobot_policy_robodreamer  # noqa: F401
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_policy_robodreamer import RoboDreamerPolicy

    policy = RoboDreamerPolicy.from_pretrained(SHIPPED).eval()
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(SHIPPED))
    wm = policy.planner.world_model
    # a world model that repeats the current frame (the first argument of sample) for every plan frame
    wm.sample = lambda frame, *a, num_frames=None, **k: frame[:, :, None].expand(-1, -1, policy.config.plan_frames, -1, -1)
    row = oracle_plans.plan_error(policy, pre, "move red block near yellow block", 1000, 64)
    assert row["model"]["mse"] == pytest.approx(row["no_change"]["mse"], abs=1e-6)
    assert row["model"]["mse_changed"] == pytest.approx(row["no_change"]["mse_changed"], abs=1e-6)
    assert all(v is not None and v > 0.01 for v in row["no_change"]["mse_changed"])  # the oracle plan shows motion


def test_the_sampler_overrides_reach_the_sampler_and_the_report(oracle_plans, tmp_path, monkeypatch):
    """`--guidance-scale` / `--inference-steps` (the sampler sweep) change what the DDIM sampler runs with."""
    import json
    import sys

    import lerobot_robodreamer.world_model as world_model

    seen = []
    real = world_model.VideoSampler

    def recording(scheduler, num_inference_steps, guidance_scale, *a, **k):
        seen.append((num_inference_steps, guidance_scale))
        return real(scheduler, num_inference_steps, guidance_scale, *a, **k)

    monkeypatch.setattr(world_model, "VideoSampler", recording)
    recipe = json.loads((REPO / "benchmarks" / "recipes" / "cpu.json").read_text())
    recipe["eval"].update(sets=["test_unseen"], instructions_per_set=1, episodes_per_instruction=1)
    (tmp_path / "one.json").write_text(json.dumps(recipe))
    out = tmp_path / "report.json"
    monkeypatch.setattr(sys, "argv", ["tabletop_oracle_plans.py", "--checkpoint", str(SHIPPED), "--recipe", str(tmp_path / "one.json"),
                                      "--plans", "--plan-error", "--guidance-scale", "1.5", "--inference-steps", "3", "--out", str(out)])
    oracle_plans.main()
    assert seen == [(3, 1.5)]  # one episode, one plan, with the overrides
    report = json.loads(out.read_text())
    assert (report["guidance_scale"], report["num_inference_steps"]) == (1.5, 3)
    assert len(report["plan_error"]["test_unseen"]["episodes"]) == 1


def test_instructions_and_seed_choose_the_episodes_and_keep_the_report_layout(oracle_plans, tmp_path, monkeypatch):
    """`--instructions` replaces the recipe's sets by one set 'custom', `--seed` is the first episode's seed, and
    the expert's own run (the benchmark's ceiling) succeeds on them; `--out` keeps plans.<plans>.<set>.success."""
    import json
    import sys

    out = tmp_path / "report.json"
    monkeypatch.setattr(sys, "argv", ["tabletop_oracle_plans.py", "--checkpoint", str(SHIPPED), "--plans", "expert",
                                      "--instructions", "pick red block, push blue block near green block",
                                      "--episodes-per-instruction", "2", "--seed", "77", "--out", str(out)])
    oracle_plans.main()
    report = json.loads(out.read_text())
    custom = report["plans"]["expert"]["custom"]
    assert set(report["plans"]["expert"]) == {"custom"}
    assert custom["success"]["successes"] == custom["success"]["n"] == 4
    assert [(e["instruction"], e["seed"]) for e in custom["episodes"]] == [
        ("pick red block", 77), ("pick red block", 78), ("push blue block near green block", 77), ("push blue block near green block", 78)]
    assert report["seed"] == 77


def test_bad_instructions_and_degrade_specs_are_refused_by_name(oracle_plans, monkeypatch):
    import sys

    import torch

    with pytest.raises(ValueError, match="fly red block"):
        oracle_plans.parse_instructions("pick red block,fly red block")
    with pytest.raises(ValueError, match="lists no instruction"):
        oracle_plans.parse_instructions(" , ")
    for spec in ("noise", "blur:-1", "smear:0.5"):
        with pytest.raises(ValueError, match="noise:SIGMA or blur:SIGMA"):
            oracle_plans.degrade_plan(torch.zeros(1, 3, 2, 8, 8), spec, torch.Generator())


def test_degraded_plans_move_away_from_the_oracle_plan_as_the_sigma_grows(oracle_plans):
    import torch

    video = torch.rand(1, 3, 4, 32, 32, generator=torch.Generator().manual_seed(0)) * 2 - 1
    for kind in ("noise", "blur"):
        errors = [float((oracle_plans.degrade_plan(video, f"{kind}:{s}", torch.Generator().manual_seed(1)) - video).pow(2).mean())
                  for s in (0, 0.1, 0.5, 1.5)]
        assert errors[0] == 0 and errors == sorted(errors) and errors[-1] > 0.05, (kind, errors)
        assert oracle_plans.degrade_plan(video, f"{kind}:0.5", torch.Generator()).shape == video.shape
    small = torch.zeros(1, 3, 1, 4, 4)  # a kernel wider than the frame is cut to fit
    assert oracle_plans.degrade_plan(small, "blur:1.5", torch.Generator()).shape == small.shape


def test_the_autoencoder_degradation_is_the_round_trip_and_needs_a_latent_checkpoint(oracle_plans):
    import torch

    from lerobot_robodreamer.frame_autoencoder import FrameAutoencoder

    video = torch.rand(1, 3, 2, 16, 16, generator=torch.Generator().manual_seed(0)) * 2 - 1
    with pytest.raises(ValueError, match="latent world model"):
        oracle_plans.degrade_plan(video, "autoencoder", torch.Generator())
    ae = FrameAutoencoder((8, 16), 4, 16)
    ae.is_trained.fill_(True)
    out = oracle_plans.degrade_plan(video, "autoencoder", torch.Generator(), ae)
    torch.testing.assert_close(out, ae.decode_video(ae.encode_video(video)))
    assert out.shape == video.shape


def test_autoencoder_dir_degrades_through_the_autoencoder_saved_there_whatever_the_checkpoint(oracle_plans, tmp_path):
    import torch

    from lerobot_robodreamer.frame_autoencoder import FrameAutoencoder, make_autoencoder_kl

    make_autoencoder_kl((8, 16), 2, 16).save_pretrained(tmp_path / "ae")  # a 2-channel, 8 x 8 latent of 16 px frames
    video = torch.rand(1, 3, 2, 16, 16, generator=torch.Generator().manual_seed(0)) * 2 - 1
    own = FrameAutoencoder((8, 16, 16), 4, 16)  # the checkpoint's (another grid): not the one used
    own.is_trained.fill_(True)
    out = oracle_plans.degrade_plan(video, f"autoencoder:{tmp_path / 'ae'}", torch.Generator(), own)
    saved = FrameAutoencoder((8, 16), 2, 16, path=str(tmp_path / "ae"))
    torch.testing.assert_close(out, saved.decode_video(saved.encode_video(video)))
    assert oracle_plans.parse_degrade(f"autoencoder:{tmp_path / 'ae'}") == ("autoencoder", 1.0)
    with pytest.raises(ValueError, match="not an autoencoder directory"):
        oracle_plans.parse_degrade(f"autoencoder:{tmp_path / 'missing'}")


def test_layout_seed_reaches_every_episode_env_and_the_report(oracle_plans, tmp_path, monkeypatch):
    import json
    import sys

    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv

    modes = []
    reset = RoboDreamerTabletopEnv.reset

    def recording_reset(self, *args, **kwargs):
        modes.append(self.layout_seed)
        return reset(self, *args, **kwargs)

    monkeypatch.setattr(RoboDreamerTabletopEnv, "reset", recording_reset)
    out = tmp_path / "report.json"
    monkeypatch.setattr(sys, "argv", ["tabletop_oracle_plans.py", "--checkpoint", str(SHIPPED), "--plans", "expert",
                                      "--instructions", "pick red block", "--episodes-per-instruction", "1",
                                      "--layout-seed", "instruction", "--out", str(out)])
    oracle_plans.main()
    assert json.loads(out.read_text())["layout_seed"] == "instruction"
    assert modes and set(modes) == {"instruction"}


def test_oracle_planning_follows_the_handed_plan_and_restores_the_sampler_and_plan_samples(oracle_plans):
    import torch

    from lerobot_policy_robodreamer import RoboDreamerPolicy

    policy = RoboDreamerPolicy.from_pretrained(SHIPPED).eval()
    cfg, world_model = policy.config, policy.planner.world_model
    assert cfg.plan_samples > 1  # the shipped checkpoint chooses among several plans
    video = torch.zeros(1, 3, cfg.plan_frames, cfg.image_size, cfg.image_size)
    with pytest.raises(RuntimeError, match="mid-episode"), oracle_plans.oracle_planning(policy) as hand_plan:
        hand_plan(video)
        assert world_model.sample(None) is video and cfg.plan_samples == 1
        raise RuntimeError("mid-episode")
    # an episode that stops with an error still leaves the next one planning as the checkpoint says
    assert "sample" not in vars(world_model) and cfg.plan_samples > 1
    with oracle_plans.oracle_planning(policy):  # nothing handed: the checkpoint's own planning throughout
        assert "sample" not in vars(world_model) and cfg.plan_samples > 1
