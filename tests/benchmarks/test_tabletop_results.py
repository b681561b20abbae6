"""The results script's arithmetic and its recipes: intervals, eval summaries, the report, flags that parse."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import draccus
import pytest

from bench_scripts import load_benchmark

REPO = Path(__file__).resolve().parents[2]
RECIPES = sorted((REPO / "benchmarks" / "recipes").glob("*.json"))


@pytest.fixture(scope="module")
def results():
    return load_benchmark("tabletop_results")


def test_wilson_interval_matches_known_values(results):
    low, high = results.wilson(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-3)
    low, high = results.wilson(5, 10)
    assert (low, high) == (pytest.approx(0.2366, abs=1e-3), pytest.approx(0.7634, abs=1e-3))
    low, high = results.wilson(10, 10)
    assert high == 1.0 and low == pytest.approx(0.7225, abs=1e-3)


def eval_info(successes: dict[str, list[bool]]) -> dict:
    return {"per_task": [{"task_group": t, "task_id": 0, "metrics": {"successes": s, "max_rewards": [1.0 if x else 0.5 for x in s]}}
                         for t, s in successes.items()],
            "overall": {"pc_success": 0.0, "n_episodes": sum(map(len, successes.values()))}}


def test_summarise_eval_counts_episodes_per_instruction(results):
    s = results.summarise_eval(eval_info({"move red block near blue block": [True, False], "pick red block": [False, False]}))
    assert (s["episodes"], s["successes"]) == (4, 1)
    assert s["per_instruction"]["move red block near blue block"] == [True, False]


def test_report_pools_seeds_and_groups_alignment_by_relation(results, tmp_path, monkeypatch):
    recipe = json.loads((REPO / "benchmarks" / "recipes" / "cpu.json").read_text())
    out = tmp_path / "out"
    for seed, wins in ((0, [True, False]), (1, [True, True])):
        for split in recipe["eval"]["sets"]:
            d = out / "eval" / f"c_image_bc_s{seed}" / split
            d.mkdir(parents=True)
            (d / "eval_info.json").write_text(json.dumps(eval_info({"move red block near blue block": wins})))
    (out / "align").mkdir()
    (out / "align" / "a_robodreamer_s0.json").write_text(json.dumps({"test_unseen": [
        {"instruction": "move red block near blue block", "seed": 0, "aligned": True, "relation": "near", "static_plan_aligned": True},
        {"instruction": "move red block on blue block", "seed": 0, "aligned": False, "relation": "on", "static_plan_aligned": False},
        {"instruction": "move green block near red block", "seed": 0, "aligned": False, "relation": "near", "static_plan_aligned": False}]}))
    (out / "align" / "a_robodreamer_s1.json").write_text(json.dumps({"test_unseen": [  # a second training seed, same episodes
        {"instruction": "move red block near blue block", "seed": 0, "aligned": False, "relation": "near", "static_plan_aligned": True}]}))
    monkeypatch.setattr(results, "REPO", tmp_path)  # write benchmarks/results and docs/results under tmp_path
    (tmp_path / "benchmarks" / "results").mkdir(parents=True)

    class Args:
        recipe = "cpu"

    results.cmd_report(recipe, out, Args)
    report = json.loads((tmp_path / "benchmarks" / "results" / "tabletop_cpu.json").read_text())
    bc = report["rows"]["c_image_bc"]["pooled"]["test_unseen"]
    assert (bc["successes"], bc["n"], bc["seeds"]) == (3, 4, 2)
    assert bc["progress"]["mean"] == pytest.approx((1 + 0.5 + 1 + 1) / 4)
    align = report["rows"]["a_robodreamer"]["alignment"]["test_unseen"]
    assert align["all"]["successes"] == 1 and align["all"]["n"] == 4  # plans of both training seeds
    assert align["per_relation"]["near"]["n"] == 3 and align["per_relation"]["on"]["successes"] == 0
    # the no-change reference depends only on the episode: three distinct episodes, not one per seed
    assert (align["static_plan"]["successes"], align["static_plan"]["n"]) == (1, 3)
    table = (tmp_path / "benchmarks" / "results" / "tabletop_cpu.md").read_text()
    assert "75.0%" in table and "not run" in table  # rows without runs say so instead of a number


def test_eval_instructions_spread_over_the_split(results):
    from lerobot_robodreamer.envs.split import load_split

    recipe = {"eval": {"instructions_per_set": 8}}
    picked = results.eval_instructions(recipe, "test_unseen")
    split = load_split()["test_unseen"]
    assert len(picked) == len(set(picked)) == 8 and set(picked) <= set(split)
    assert picked[-1] in split[-len(split) // 4 :]  # not just the first few templates


@pytest.mark.parametrize("recipe_path", RECIPES, ids=[p.stem for p in RECIPES])
def test_recipe_flags_parse_into_the_policy_configs(recipe_path):
    """A typo in a recipe (never run on a GPU here) must fail in CI, not hours into a run."""
    import lerobot_policy_robodreamer  # noqa: F401  (registers the policy types)
    from lerobot.configs.policies import PreTrainedConfig

    recipe = json.loads(recipe_path.read_text())
    assert set(r["method"] for r in recipe["rows"].values()) <= set(recipe["methods"])
    for name, method in recipe["methods"].items():
        flags = [*(recipe["train"]["robodreamer_common"] if method["type"] == "robodreamer" else []), *method["flags"]]
        cls = PreTrainedConfig.get_choice_class(method["type"])
        args = [f.replace("--policy.", "--", 1) for f in flags if f.startswith("--policy.")]
        cfg = draccus.parse(cls, args=args)
        assert cfg.type == method["type"], name
        for row in recipe["rows"].values():  # the eval-time overrides of this method's rows parse too
            if row["method"] == name:
                draccus.parse(cls, args=args + [f.replace("--policy.", "--", 1) for f in row["eval_flags"] if f.startswith("--policy.")])


def fake_checkpoint(results, out, method: str, seed: int, step: int = 1000):
    """An (empty) model.safetensors where cmd_train looks for `method`'s checkpoint, as a finished stage leaves it."""
    source = results.checkpoint_dir(out, method, seed, step)
    source.mkdir(parents=True)
    (source / "model.safetensors").write_bytes(b"")
    return source


def recorded_train(results, monkeypatch):
    """The CPU recipe, and a cmd_train(method, seed) that records its lerobot-train command instead of running it."""
    recipe = json.loads((REPO / "benchmarks" / "recipes" / "cpu.json").read_text())
    commands = []
    monkeypatch.setattr(results, "run", lambda cmd, out, log, stop_when=None: commands.append((cmd, stop_when)))

    def train(out, method: str, seed: int, **options) -> list[str]:
        args = SimpleNamespace(method=method, seed=seed, steps=None, data=None, **options)
        results.cmd_train(recipe, out, args)
        return commands[-1][0][1:]

    train.commands = commands

    return recipe, train


def test_a_second_stage_method_starts_from_its_first_stage_checkpoint(results, tmp_path, monkeypatch):
    recipe, train = recorded_train(results, monkeypatch)
    stage2 = {name: m for name, m in recipe["methods"].items() if "init_from" in m}
    assert {"robodreamer_idm", "monolithic_idm", "image_bc_more"} <= set(stage2)
    with pytest.raises(SystemExit, match="robodreamer_s3"):  # no first stage yet: says which one to train
        train(tmp_path, "robodreamer_idm", 3)
    source = fake_checkpoint(results, tmp_path, "robodreamer", 3)
    flags = train(tmp_path, "robodreamer_idm", 3)
    assert f"--policy.path={source}" in flags and not any(f.startswith("--policy.type") for f in flags)
    assert "--policy.train_parts=[inverse_dynamics]" in flags and "--batch_size=64" in flags and "--steps=1000" in flags
    assert not any(f.startswith("--policy.unet_channels") or f.startswith("--policy.image_size") for f in flags)  # from the checkpoint
    assert "--seed=3" in flags  # a method without a seed_offset keeps the plain seed
    row = recipe["rows"]["a2_robodreamer_idm"]
    assert results.eval_step(recipe, row) == recipe["methods"]["robodreamer_idm"]["checkpoint_step"]


def test_a_third_stage_chains_on_the_second_and_draws_a_new_sample_order(results, tmp_path, monkeypatch):
    """robodreamer_wm continues the world model from the IDM stage's checkpoint. Same seed identity (the
    run folder is still ``_s3``) but a shifted lerobot-train seed, so it does not replay stage one's batches."""
    recipe, train = recorded_train(results, monkeypatch)
    with pytest.raises(SystemExit, match="robodreamer_idm_s3"):  # starts from stage two, not stage one
        train(tmp_path, "robodreamer_wm", 3)
    source = fake_checkpoint(results, tmp_path, "robodreamer_idm", 3)
    flags = train(tmp_path, "robodreamer_wm", 3)
    offset = recipe["methods"]["robodreamer_wm"]["seed_offset"]
    assert offset and f"--seed={3 + offset}" in flags and "--seed=3" not in flags
    assert f"--policy.path={source}" in flags and "--policy.train_parts=[world_model]" in flags
    assert f"--output_dir={tmp_path / 'train' / 'robodreamer_wm_s3'}" in flags


def fake_run_checkpoints(run_dir: Path, *steps: int) -> None:
    """lerobot-train's checkpoint folders for `steps`, with `last` pointing at the latest (as it leaves them)."""
    for step in steps:
        (run_dir / "checkpoints" / f"{step:06d}" / "pretrained_model").mkdir(parents=True)
    last = run_dir / "checkpoints" / "last"
    if last.is_symlink():
        last.unlink()
    last.symlink_to(f"{max(steps):06d}")
    (last / "pretrained_model" / "train_config.json").write_text("{}")


def test_last_checkpoint_step_follows_lerobots_last_link(results, tmp_path):
    run_dir = tmp_path / "run"
    assert results.last_checkpoint_step(run_dir) is None
    fake_run_checkpoints(run_dir, 500)
    assert results.last_checkpoint_step(run_dir) == 500
    fake_run_checkpoints(run_dir, 1000)
    assert results.last_checkpoint_step(run_dir) == 1000


def test_stop_at_ends_training_once_that_checkpoint_exists(results, tmp_path, monkeypatch):
    """`--stop-at 1000` hands run() a predicate that holds only once the step-1000 checkpoint is complete."""
    _, train = recorded_train(results, monkeypatch)
    flags = train(tmp_path, "robodreamer", 2, stop_at=1000)
    assert "--steps=1500" in flags  # the schedule keeps its length
    stop_when = train.commands[-1][1]
    run_dir = tmp_path / "train" / "robodreamer_s2"
    assert not stop_when()
    fake_run_checkpoints(run_dir, 500)
    assert not stop_when()
    fake_run_checkpoints(run_dir, 1000)
    assert stop_when()
    train(tmp_path, "robodreamer", 2)
    assert train.commands[-1][1] is None  # no --stop-at: the run goes to its end


def test_resume_continues_the_stopped_run_with_lerobots_own_resume(results, tmp_path, monkeypatch):
    _, train = recorded_train(results, monkeypatch)
    run_dir = tmp_path / "train" / "robodreamer_s1"
    with pytest.raises(SystemExit, match="robodreamer_s1 has no checkpoint to resume from"):
        train(tmp_path, "robodreamer", 1, resume=True)
    fake_run_checkpoints(run_dir, 500)
    flags = train(tmp_path, "robodreamer", 1, resume=True, stop_at=1000)
    assert flags == [f"--config_path={run_dir / 'checkpoints' / 'last' / 'pretrained_model' / 'train_config.json'}", "--resume=true"]
    fake_run_checkpoints(run_dir, 1000)
    before = len(train.commands)
    results.cmd_train(json.loads((REPO / "benchmarks" / "recipes" / "cpu.json").read_text()), tmp_path,
                      SimpleNamespace(method="robodreamer", seed=1, steps=None, data=None, resume=True, stop_at=1000))
    assert len(train.commands) == before  # already at the step asked for: nothing is run


def test_run_stops_a_command_when_asked_and_reports_a_failing_one(results, tmp_path):
    import sys
    import time

    start = time.time()
    results.run([sys.executable, "-c", "import time; time.sleep(60)"], tmp_path, tmp_path / "sleep.log", stop_when=lambda: True)
    assert time.time() - start < 30  # terminated at the first poll, not after the minute
    assert "time.sleep(60)" in (tmp_path / "commands.log").read_text()
    results.run([sys.executable, "-c", "print('ok')"], tmp_path, tmp_path / "ok.log")
    assert (tmp_path / "ok.log").read_text().strip() == "ok"
    with pytest.raises(SystemExit, match="failed \\(3\\)"):
        results.run([sys.executable, "-c", "import sys; print('bad input'); sys.exit(3)"], tmp_path, tmp_path / "bad.log")


def test_report_keeps_committed_seeds_whose_outputs_are_gone(results, tmp_path, monkeypatch):
    """Raw outputs do not outlive a machine: a seed evaluated elsewhere keeps its committed entry, a seed
    evaluated here is added, and alignment pools the committed per-seed plans with the new ones."""
    recipe = json.loads((REPO / "benchmarks" / "recipes" / "cpu.json").read_text())
    monkeypatch.setattr(results, "REPO", tmp_path)
    (tmp_path / "benchmarks" / "results").mkdir(parents=True)

    class Args:
        recipe = "cpu"

    verdict = {"instruction": "move red block near blue block", "seed": 0, "relation": "near", "static_plan_aligned": False}

    def machine_outputs(root: Path, seed: int, success: bool) -> Path:
        """One machine's raw outputs: an Image-BC eval and a RoboDreamer alignment file of one seed."""
        for split in recipe["eval"]["sets"]:
            d = root / "eval" / f"c_image_bc_s{seed}" / split
            d.mkdir(parents=True)
            (d / "eval_info.json").write_text(json.dumps(eval_info({"move red block near blue block": [success, success]})))
        (root / "align").mkdir()
        (root / "align" / f"a_robodreamer_s{seed}.json").write_text(json.dumps({"test_unseen": [{**verdict, "aligned": success}]}))
        return root

    results.cmd_report(recipe, machine_outputs(tmp_path / "first", 0, True), Args)
    second = machine_outputs(tmp_path / "second", 1, False)  # a fresh machine: only seed 1's outputs
    results.cmd_report(recipe, second, Args)
    report = json.loads((tmp_path / "benchmarks" / "results" / "tabletop_cpu.json").read_text())
    bc = report["rows"]["c_image_bc"]
    assert sorted(bc["seeds"]) == ["0", "1"]
    assert (bc["pooled"]["test_unseen"]["successes"], bc["pooled"]["test_unseen"]["n"]) == (2, 4)
    align = report["rows"]["a_robodreamer"]["alignment"]["test_unseen"]
    assert (align["all"]["successes"], align["all"]["n"]) == (1, 2)
    assert align["static_plan"]["n"] == 1  # the same episode under both seeds

    # a committed alignment without its per-seed plans cannot be pooled with new plans: refused, file untouched
    path = tmp_path / "benchmarks" / "results" / "tabletop_cpu.json"
    report["rows"]["a_robodreamer"].pop("alignment_plans")
    path.write_text(json.dumps(report))
    with pytest.raises(SystemExit, match="a_robodreamer"):
        results.cmd_report(recipe, second, Args)
    assert json.loads(path.read_text()) == report


def test_eval_set_runs_only_the_named_set_and_refuses_an_unknown_one(results, tmp_path, monkeypatch):
    recipe = json.loads((REPO / "benchmarks" / "recipes" / "cpu.json").read_text())
    ran = []

    def fake_run(cmd, out, log, stop_when=None):  # lerobot-eval's result, without running it
        output_dir = Path(next(f.split("=", 1)[1] for f in cmd if f.startswith("--output_dir=")))
        output_dir.mkdir(parents=True)
        (output_dir / "eval_info.json").write_text(json.dumps(eval_info({"move red block near blue block": [True, False]})))
        ran.append(output_dir.name)

    monkeypatch.setattr(results, "run", fake_run)
    args = SimpleNamespace(row="a_robodreamer", seed=0, videos=False, set="test_seen")
    results.cmd_eval(recipe, tmp_path, args)
    assert ran == ["test_seen"]
    args.set = None  # all sets; the one already done is kept
    results.cmd_eval(recipe, tmp_path, args)
    assert ran == ["test_seen", *[s for s in recipe["eval"]["sets"] if s != "test_seen"]]
    args.set = "test_unseen_typo"
    with pytest.raises(SystemExit, match="test_unseen_typo.*expected one of"):
        results.cmd_eval(recipe, tmp_path, args)
