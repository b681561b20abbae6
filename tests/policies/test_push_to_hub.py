"""`lerobot-train ... --policy.repo_id=<user>/<repo>` uploads a complete RoboDreamer checkpoint.

The real upload code path (LeRobot's push_model_to_hub and processor push_to_hub, huggingface_hub's
commit API) runs against a fake Hub on loopback.
"""

import os

import pytest
from fake_hub import FakeHub


@pytest.mark.slow
def test_lerobot_train_pushes_every_checkpoint_file_and_a_model_card(synthetic_dataset, tmp_path, monkeypatch,
                                                                      run_lerobot_train):
    repo_id = "tester/robodreamer-synthetic"
    with FakeHub() as hub:
        monkeypatch.setenv("HF_ENDPOINT", hub.endpoint)
        monkeypatch.setenv("HF_TOKEN", "hf_fake_token_for_tests")
        monkeypatch.setenv("HF_HUB_OFFLINE", "0")
        monkeypatch.setenv("HF_HUB_DISABLE_XET", "1")
        out = tmp_path / "run"
        proc = run_lerobot_train(synthetic_dataset, out, "--policy.push_to_hub=true", f"--policy.repo_id={repo_id}",
                                 offline=False)
        assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:], hub.unhandled)

    uploaded = hub.files[repo_id]
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
    expected = {p.name for p in checkpoint.iterdir() if p.suffix in (".json", ".safetensors")}
    assert expected <= set(uploaded), expected - set(uploaded)
    for name in expected - {"train_config.json"}:  # train_config is re-serialised at push time
        assert uploaded[name] == (checkpoint / name).read_bytes(), name
    card = uploaded["README.md"].decode()
    assert "robodreamer" in card.lower()
    assert "arxiv.org/abs/2404.12377" in card
