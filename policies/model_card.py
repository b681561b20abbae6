"""The Hub model card of a RoboDreamer checkpoint: LeRobot's own template plus what the policy is.

LeRobot's `generate_model_card` ends with `ModelCard.validate()`, which posts the card to a hard-coded
huggingface.co URL (it ignores `HF_ENDPOINT`), so a push to a private or local Hub endpoint fails there
even though the upload itself would work. The Hub validates cards on upload anyway; we build the same
card from the same template and skip that extra round trip.
"""

from __future__ import annotations

from importlib.resources import files

from huggingface_hub import ModelCard, ModelCardData
from lerobot.policies.pretrained import _build_card_context

PAPER_URL = "https://arxiv.org/abs/2404.12377"
DESCRIPTION = (
    f"[RoboDreamer]({PAPER_URL}) (Zhou et al., ICML 2024) is a compositional video world model that plans by "
    "imagining video: the instruction is parsed into components (verb and prepositional phrases), a video "
    "diffusion model conditioned on the current frame composes one score per component (a product of "
    "experts with classifier-free guidance), and an inverse-dynamics model turns consecutive imagined "
    "frames into actions, re-planning in a closed loop. Trained with the "
    "[lerobot_policy_robodreamer](https://pypi.org/project/lerobot_policy_robodreamer/) plugin "
    "(`--policy.type=robodreamer`)."
)


def robodreamer_model_card(policy, dataset_repo_id: str, model_type: str, license: str | None,
                           tags: list[str] | None, cfg=None, dataset_meta=None) -> ModelCard:
    card_data = ModelCardData(
        license=license or "apache-2.0",
        library_name="lerobot",
        pipeline_tag="robotics",
        tags=sorted(set(tags or []) | {"robotics", "lerobot", model_type, "world-model", "video-planning"}),
        model_name=model_type,
        datasets=dataset_repo_id,
    )
    context = _build_card_context(cfg, dataset_meta, policy.config.input_features, policy.config.output_features)
    context["policy_repo_id"] = getattr(policy.config, "repo_id", None)
    context["base_model"] = None
    template = files("lerobot.templates").joinpath("lerobot_modelcard_template.md").read_text(encoding="utf-8")
    card = ModelCard.from_template(card_data, template_str=template, **context)
    title = f"# Model Card for {model_type}"
    card.text = card.text.replace(title, f"{title}\n\n{DESCRIPTION}", 1) if title in card.text else f"{DESCRIPTION}\n\n{card.text}"
    return card
