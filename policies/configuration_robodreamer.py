"""Configuration of the RoboDreamer policy (`--policy.type=robodreamer`).

Glossary, paper symbol -> field:

| paper                                   | field                                  |
|-----------------------------------------|----------------------------------------|
| components l_i of the instruction L     | parsed by the `robodreamer_parse_task` processor step |
| guidance weight w                       | `guidance_scale`                       |
| plan length (frames after the current)  | `plan_frames`                          |
| frame sampling interval                 | `frame_stride` (control steps between plan frames) |
| diffusion steps T / DDIM steps          | `num_train_timesteps` / `num_inference_steps` |
| hybrid objective subset S'              | `whole_instruction_prob`, `condition_dropout_prob` (`max_training_components`, not in the paper) |
| non-compositional baseline ("w/o")      | `composition="monolithic"`             |
| closed-loop re-planning                 | `replan_every`                         |
| multimodal components m_j (eq. 6-7)     | `goal_modalities`, `goal_condition_prob`, `goal_only_prob`, `plan_with` |
| goal image / goal sketch (Canny)        | `goal_image_source`, `sketch_canny_low`, `sketch_canny_high` |
| image encoder (SD VAE in the paper)     | `image_condition_encoder`, `image_condition_encoder_path` |
| Perceiver resampler                     | `use_perceiver`, `perceiver_latents`, `perceiver_layers` |
| three-stage cascade (appendix)          | `cascade_resolutions`, `cascade_stage`, `super_resolution_paths` |

Defaults are a CPU recipe (32x32, 4 generated frames, ~1 M-parameter U-Net) that trains at a useful rate
on two cores. The paper's scale is a configuration, not a code change, e.g.
``--policy.image_size=64 --policy.plan_frames=7 --policy.frame_stride=5 --policy.unet_channels='[128,256,512,1024]'
--policy.attention_levels='[false,false,true,true]' --policy.num_train_timesteps=200 --policy.num_inference_steps=100
--policy.guidance_scale=5``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import DiffuserSchedulerConfig

from lerobot_robodreamer.image_backbones import IMAGE_BACKBONES
from lerobot_robodreamer.text_encoding import check_text_encoder_fields

from .optimizer_robodreamer import FusedAdamWConfig

GOAL_MODALITIES = ("goal_image", "goal_sketch")
TRAIN_PARTS = ("world_model", "inverse_dynamics")  # the default: both, in one joint run (the paper)
# what train_parts may name: also the state inverse dynamics of a state-planning world model (plan_states)
TRAIN_PART_CHOICES = (*TRAIN_PARTS, "state_inverse_dynamics")
ACT_FROM = ("frames", "states")
GOAL_IMAGE_SOURCES = ("episode_last_frame", "feature")
# Where a goal image may come from at inference, first match wins: the configured key (a dataset feature
# or an observation the caller adds), what lerobot-eval makes of an env camera named "goal_image"
# (`pixels={"...": ..., "goal_image": ...}`), and a plain key for direct callers of the policy.
GOAL_IMAGE_FALLBACK_KEYS = ("observation.images.goal_image", "goal_image")


def _str_tuple(value) -> tuple[str, ...]:
    """A tuple of strings from what draccus gives for ``tuple[str, ...]``.

    Overrides of a *saved* config (``lerobot-eval --policy.path=... --policy.plan_with=[language]``) are
    decoded in draccus' JSON mode, where ``[language]`` is not JSON and arrives as a string that is then
    split into characters, ``('[', 'l', ...)``. No real entry here is one character long, so such a tuple is
    joined and read as the comma-separated list it was (``["language"]`` with JSON quotes also works).
    """
    if isinstance(value, str):
        text = value
    elif len(value) > 1 and all(isinstance(v, str) and len(v) == 1 for v in value):
        text = "".join(value)
    else:
        return tuple(value)
    text = text.strip()
    if text.startswith("[") and text.endswith("]") or text.startswith("(") and text.endswith(")"):
        text = text[1:-1]
    return tuple(part.strip().strip("'\"") for part in text.split(",") if part.strip())


@PreTrainedConfig.register_subclass("robodreamer")
@dataclass
class RoboDreamerConfig(PreTrainedConfig):
    # Inputs
    image_key: str | None = None  # camera the world model imagines; None = the first image feature
    image_size: int = 32  # frames are resized to image_size x image_size (paper: 64 for the base model)

    # The video plan
    plan_frames: int = 4  # frames generated after the current one (paper: 7)
    frame_stride: int = 4  # control steps between two plan frames (paper: 5 on RT-1)

    # Video U-Net (lerobot_robodreamer.video_unet)
    unet_channels: tuple[int, ...] = (16, 32, 64)  # per level (paper: 128 x (1, 2, 4, 8))
    attention_levels: tuple[bool, ...] = (False, True, True)  # spatial self- + cross-attention per level
    res_blocks_per_level: int = 1
    attention_heads: int = 4
    norm_groups: int = 8
    temporal_attention: bool = False  # paper appendix: last encoder and first decoder block

    # Latent world model (lerobot_robodreamer.frame_autoencoder; not in the paper, which diffuses pixels): the
    # U-Net diffuses the latents of a small frozen AutoencoderKL trained beforehand on the dataset's frames
    # (`robodreamer-train-autoencoder`), e.g. 4 x 8 x 8 numbers per 32 x 32 frame; plans are decoded to frames for
    # the inverse dynamics. The autoencoder's weights are part of the checkpoint: `autoencoder_path` is read when a
    # policy is built for training and may be absent afterwards (null in a shipped config).
    latent_world_model: bool = False
    autoencoder_path: str | None = None  # the `robodreamer-train-autoencoder --output` directory
    autoencoder_channels: tuple[int, ...] = (32, 64, 64)  # its block widths; 2 ** (len - 1) = the downsampling
    autoencoder_latent_channels: int = 4

    # Text conditioning (lerobot_robodreamer.text_encoding)
    text_encoder: str = "hashed"  # "hashed" (trains from scratch, offline) or "pretrained" (frozen HF encoder)
    text_encoder_path: str | None = None  # local directory or Hub id for text_encoder="pretrained"
    cond_dim: int = 64
    text_vocab_size: int = 4096
    text_max_tokens: int = 16
    text_ngrams: int = 1  # hashed encoder: 2 adds word-bigram embeddings ("near red" != "move red")

    # Diffusion (lerobot_robodreamer.diffusion)
    num_train_timesteps: int = 200
    num_inference_steps: int = 20  # DDIM steps (paper code: 100); a sweep is in benchmarks/
    prediction_type: str = "v_prediction"
    min_snr_gamma: float = 5.0
    # Departure from the paper on purpose: diffuse the change from the current frame, which is exactly
    # zero on the static background that a CPU-sized model would otherwise spend its capacity on.
    diffuse_residual: bool = True
    # Not in the paper: > 0 weights the denoising loss toward the positions that change over the plan (the
    # blocks and gripper the instruction decides), e.g. 2.0; 0 is the paper's unweighted loss.
    motion_loss_weight: float = 0.0
    # Not in the paper: a grounding map per language condition (lerobot_robodreamer.grounding) on the U-Net's input
    # channels: the current frame, FiLM-modulated by the condition's tokens, down to the U-Net's grid; its first channel
    # also learns where the plan changes (weight grounding_loss_weight). 0 channels = off, the paper's U-Net.
    grounding_channels: int = 0
    grounding_width: int = 32
    grounding_loss_weight: float = 0.1
    # "roles" (not in the paper; needs grounding_channels >= 2): map channel 0 learns where the object leaves (from the
    # verb phrase), channel 1 where it arrives (from a relation), instead of channel 0 learning the change map.
    grounding_target: str = "change"
    # Not in the paper: > 0 lets each language condition's U-Net pass read its true grounding target instead of its
    # map with this probability in training (the map's target channels then reach the U-Net as probabilities).
    grounding_teacher_forcing: float = 0.0
    # Not in the paper: every language pass reads one canvas of all the components' maps (their channel-wise maximum),
    # each map still computed from its own component; the tokens stay per component.
    grounding_shared: bool = False
    ema_decay: float = 0.995
    sample_with_ema: bool = True

    # Composition (lerobot_robodreamer.guidance)
    composition: str = "compositional"  # or "monolithic": condition on the whole sentence (the baseline)
    guidance_scale: float = 3.0  # w; the reference code uses 5 at 337 M parameters
    whole_instruction_prob: float = 0.2  # hybrid objective: train on the whole sentence this often
    condition_dropout_prob: float = 0.1  # learned null condition, for the unconditional score
    # Not in the paper: the largest subset of language components a training sample draws. 0 = any non-empty subset
    # (the paper's hybrid objective, eq. 4); 1 = one component per sample, each trained alone (as composable
    # diffusion trains its conditions): one U-Net pass per clip instead of ~1.35, so more clips per CPU-second.
    max_training_components: int = 0
    # Not in the paper: at sampling, compose the whole sentence as one more expert beside the components (its score
    # weighs 1/(N+1), as each component's). The hybrid objective trains the sentence as a condition
    # (`whole_instruction_prob`), so the composed model holds a sentence expert that the paper's sampler leaves unused.
    compose_whole_instruction: bool = False
    # Not in the paper: the language experts' relative weights at sampling, by position (the verb phrase first, then
    # each relation); () = equal, the paper's 1/N. E.g. (1, 2): a relation's score weighs twice the verb phrase's.
    component_weights: tuple[float, ...] = ()
    batched_guidance: bool = True  # all N+1 predictions of a DDIM step in one forward pass

    # Multimodal composition (paper section 4.3; lerobot_robodreamer.image_conditioning, .conditioning).
    # Empty = language only, exactly the model without this section.
    goal_modalities: tuple[str, ...] = ()  # subset of ("goal_image", "goal_sketch"), each one more component
    # Where training gets the goal image (the episode's final frame, as in the paper):
    # - "episode_last_frame": one more observation delta index, `goal_frame_offset`, far past any episode end;
    #   LeRobot 0.6.1 clamps it to the episode's last frame (and flags it in `<key>_is_pad`, ignored here).
    #   Cost: one more frame per sample of EVERY observation key (camera and state); with the pyav video
    #   backend the decoder also runs from the current frame to the episode's end; torchcodec seeks.
    # - "feature": the dataset holds the goal image as the feature `goal_image_key` (written at dataset time).
    goal_image_source: str = "episode_last_frame"
    goal_image_key: str = "observation.goal_image"  # also the key a caller / env uses to pass one at inference
    goal_frame_offset: int = 100_000  # frames; any value past the longest episode works
    sketch_canny_low: int = 100  # the goal sketch is cv2.Canny(goal image, low, high): ControlNet's "canny"
    sketch_canny_high: int = 200
    image_condition_encoder: str = "conv"  # "conv" (trains from scratch) or "vae" (frozen diffusers AutoencoderKL)
    image_condition_encoder_path: str | None = None  # local AutoencoderKL directory for "vae" (paper: SD's VAE)
    image_condition_channels: tuple[int, ...] = (16, 32, 64)  # the "conv" encoder's strided conv widths
    # Layer-normalise the goal tokens (no parameters). Without it, a conv encoder trained from scratch sent
    # tokens about as small as the null token, and the CPU recipe's world model ignored the goal image
    # (image_conditioning.GoalEncoder). False only reproduces checkpoints trained before the fix.
    goal_token_norm: bool = True
    # Also give a goal condition's U-Net pass its goal image (or sketch) on the input channels, aligned with
    # the current frame (zeros for the other conditions). Not in the paper, which feeds goals as tokens only:
    # with tokens alone the CPU recipe's world model never read the goal (docs/results.md).
    goal_image_channels: bool = False
    goal_condition_prob: float = 0.5  # training: each goal modality joins the random subset S' this often
    goal_only_prob: float = 0.2  # training: ...and then the language components are left out this often
    plan_with: tuple[str, ...] = ("language", "goal_image", "goal_sketch")  # components composed at inference,
    # among those available (a goal modality counts when trained and when the batch brings a goal image)

    # Perceiver resampler for every condition (paper: text and image tokens). Off = tokens go to the
    # U-Net's cross-attention as they are.
    use_perceiver: bool = False
    perceiver_latents: int = 8  # tokens per condition after resampling
    perceiver_layers: int = 2

    # Super-resolution cascade (paper appendix: 8x64x64 -> 8x128x128 -> 8x256x256; lerobot_robodreamer.cascade).
    # cascade_resolutions lists every stage's frame size; this checkpoint trains stage `cascade_stage`
    # (0 = the base model, k >= 1 = super-resolution from stage k-1) and needs image_size equal to its entry.
    # Empty = no cascade (one model at image_size), the CPU default.
    cascade_resolutions: tuple[int, ...] = ()
    cascade_stage: int = 0
    # On a base checkpoint: the stage 1, 2, ... `pretrained_model` folders run after it at inference. Train
    # every stage on the same dataset: the base's processors normalise state and actions for all of them.
    super_resolution_paths: tuple[str, ...] = ()
    low_res_noise_aug_max: float = 0.25  # stage >= 1: training noise on the low-res input, fraction of the schedule
    low_res_noise_aug_sample: float = 0.1  # stage >= 1: the same at inference (Imagen's conditioning augmentation)
    cascade_actions_from: str = "last"  # inverse dynamics of the "last" stage on its plan, or of the "base"

    # Initial noise of the plans in the closed loop (not in the paper): "fresh" draws new noise at every re-plan;
    # "episode" draws it once per episode (at the first plan after `reset()`) and starts every re-plan from it.
    # DDIM with eta = 0 is deterministic, so similar states then give similar plans. Measured on the shipped
    # checkpoints, "episode" lowered closed-loop progress from 0.21 to 0.05: a bad plan then repeats itself
    # (docs/results.md, session 18). Hence "fresh".
    plan_noise: str = "fresh"

    # Inverse dynamics (lerobot_robodreamer.inverse_dynamics)
    idm_hidden_dim: int = 256
    idm_loss_weight: float = 1.0
    idm_pretrained_path: str | None = None  # optional local torchvision ResNet-18 state dict
    idm_backbone: str = "resnet18"  # the paper's; "small_cnn" (~0.6 M parameters) for small CPU checkpoints
    # Training only, not in the paper: Gaussian noise of this std ([-1, 1] pixels) on the future frames the IDM
    # reads, so that it acts on imperfect imagined frames as well as on the dataset's exact ones (0 = off).
    idm_plan_noise: float = 0.0
    # Training only, not in the paper: weight of a second IDM loss on the world model's own plans. Each step the
    # (frozen, eval-mode) world model imagines a plan from every sample's current frame, as at inference, and the
    # IDM learns the dataset's next `frame_stride` actions from (current frame, the plan's first frame). The IDM
    # then reads what this world model draws, not only exact frames. Costs one plan per sample and step: use it
    # in an IDM stage (`train_parts=[inverse_dynamics]`) after the world model is trained. 0 = off (the paper).
    # Measured (docs/results.md, session 18): better actions in the expert's states, lower closed-loop progress.
    idm_imagined_plan_weight: float = 0.0
    # Not in the paper, with idm_imagined_plan_weight: which frame of the imagined plan that loss pairs with the current
    # frame. 0 = the first (read at replan_every <= frame_stride); plan_frames - 1 = the last (track_plan's goal).
    idm_imagined_plan_frame: int = 0
    # Training only, not in the paper: the dataset feature that holds, at every step, the plan frame the closed loop
    # read there (an image feature, with `<key>_gap` the plan frames it was ahead), and whose `action` column is the
    # label for it (the scripted expert's, at the loop's own states: benchmarks/recipes/loop_dagger_demos.py). Set,
    # the inverse-dynamics loss pairs each real frame of the window with that plan frame instead of with the
    # episode's own future (`RoboDreamerPlanner.plan_target_inverse_dynamics_loss`). None: the paper's real pairs.
    idm_plan_target_key: str | None = None
    # With idm_plan_target_key: learn only from the pairs whose plan was aligned with the instruction (the dataset's
    # `<key>_aligned` verdict as each pair's weight); false: from every pair.
    idm_plan_target_aligned_only: bool = True
    # Training only, not in the paper: the IDM reads (frame k, frame k + g) for g uniform in [1, idm_goal_gap]
    # (within the plan window) and learns the actions after frame k, so that it also heads for a plan frame further
    # ahead (`plan_lookahead`). 1 = consecutive frames only (the paper).
    idm_goal_gap: int = 1
    # Not in the paper: the IDM also reads how many frames ahead its second frame is (1..idm_goal_gap; at training
    # the pair's gap, in the closed loop the gap to the plan frame it reads), so that a near subgoal and a far one
    # that look alike give different actions. Its gap vectors start at zero: a stage trained without it continues.
    idm_gap_input: bool = False
    # Not in the paper: the IDM also reads this many spatial-softmax keypoints of its small CNN's stride-4 feature
    # map (where the blocks and the gripper are, which its global average pool blurs). 0 = off. Zero-initialised,
    # so a stage trained without them continues.
    idm_keypoints: int = 0
    # Not in the paper: the IDM also reads the instruction (a bag of hashed words, its own embedding), so that a push
    # and a carry to the same place, whose plans end alike, give different actions. Zero-initialised, so a stage
    # trained without it continues.
    idm_instruction: bool = False
    # Not in the paper: the world model also plans the robot state of every plan frame (`VideoWorldModel`'s
    # state_channels), and a state inverse dynamics (an MLP on the current and a planned state) learns its actions,
    # in a stage with train_parts=[world_model, state_inverse_dynamics]. Why: the frames draw where a block goes
    # but not the gripper's path to it, which a push needs (docs/results.md, session 24). A checkpoint without
    # states widens into one with them (`--policy.path=<ckpt> --policy.plan_states=true`) and starts unchanged.
    plan_states: bool = False
    # Not in the paper, with track_plan: what the tracked loop reads its actions from: "frames" (the inverse dynamics
    # on the real frame and a plan frame) or "states" (the state inverse dynamics on the real state and the planned
    # state of the same plan frame; needs plan_states).
    act_from: str = "frames"

    # Which networks lerobot-train optimises. Both by default (one joint run, as in the paper). The two
    # never share parameters, so a second stage `--policy.path=<checkpoint> --policy.train_parts=[inverse_dynamics]`
    # trains the inverse dynamics further without running the U-Net (about 10x cheaper per sample on a CPU):
    # the oracle-plan diagnostic found the joint run's IDM failing first in the CPU recipe (docs/results.md).
    train_parts: tuple[str, ...] = TRAIN_PARTS

    # Closed-loop control
    replan_every: int = 4  # actions executed from one plan before re-planning (<= plan_frames * frame_stride)
    # Not in the paper: how the actions of one plan are read when `replan_every > frame_stride`. False (the
    # paper's UniPi-style reading): all of them at the re-plan, from the plan's consecutive frame pairs and the
    # state of the re-plan. True: every `frame_stride` steps the inverse dynamics reads (the *real* current
    # frame and state, the plan's next frame), so the loop follows one imagined plan and corrects its own drift.
    track_plan: bool = False
    # Not in the paper: imagine this many plans at every re-plan (one batch) and follow one of them, chosen by
    # `plan_select`. 1 = one plan, as in the paper.
    plan_samples: int = 1
    # Not in the paper, with plan_samples > 1: "medoid" follows the plan the others agree with most
    # (`planner.medoid_index`); "grounding" the plan that best moves what the world model's own grounding maps point
    # at, from where the verb phrase's map says the object is to where the relation's map says it goes
    # (`grounding.map_agreement`; needs grounding_target="roles"); "verifier" the plan a learned verifier scores
    # highest, summed over the instruction's components (lerobot_robodreamer.plan_verifier; trained from
    # demonstrations into a checkpoint by `robodreamer-train-verifier`, which sets these fields).
    plan_select: str = "medoid"
    verifier_width: int = 32  # with plan_select="verifier": the verifier's first convolution's channels
    verifier_dim: int = 64  # ... and its component embedding's size
    # Not in the paper, with track_plan: the inverse dynamics reads the plan frame this many frames beyond the next
    # one (capped at the plan's last frame), a subgoal further ahead. 0 = the next frame. Train the IDM with
    # idm_goal_gap > plan_lookahead for it.
    plan_lookahead: int = 0
    # Not in the paper, with track_plan: run this many of the inverse dynamics' frame_stride actions before it reads
    # the real frame again (1 = every control step). None = frame_stride: one read per plan frame.
    track_read_every: int | None = None
    save_predicted_video: bool = False  # lerobot-eval writes the imagined plans as pred_episode_N.mp4
    # Not in the paper: a gripper prior per verb, read off the demonstrations (lerobot_robodreamer.gripper_prior;
    # benchmarks/recipes/gripper_prior.py writes it into a checkpoint): {verb: gripper action, normalised} for the
    # verbs whose demonstrations never change the gripper command (on the tabletop: push, closed into a paddle). For
    # their instructions the loop holds the action's last dimension at that value; the arm stays as learned.
    # Empty = off (the paper).
    held_gripper: dict[str, float] = field(default_factory=dict)
    # false: ignore held_gripper (the paper's loop, on a checkpoint that has one: a dict from the CLI merges into the
    # saved one, so `--policy.held_gripper={}` cannot empty it)
    apply_held_gripper: bool = True
    # Not in the paper: re-plan at once (a new plan from fresh noise) when the loop stalls where no demonstration
    # does: its last stall_replan_steps actions all closed the gripper (normalised gripper action above
    # stall_gripper_closed_above) and its normalised state moved less than stall_replan_distance over them
    # (lerobot_robodreamer.stall; benchmarks/recipes/stall_replan.py reads both numbers off the demonstrations into a
    # checkpoint). Why: carries fail by hovering, held over the goal, and the world model asked from there draws the
    # hover again. 0 steps = off (the scheduled re-plans only, as in the paper).
    stall_replan_steps: int = 0
    stall_replan_distance: float = 0.0
    stall_gripper_closed_above: float = 0.0
    # Not in the paper, with stall_replan_steps: a stall after a carry (the tool centre moved at least
    # stall_release_distance, normalised xyz, since the gripper closed) is a hover over the goal, where every
    # demonstration releases. The loop then also opens the gripper (the normalised command stall_release_gripper) for
    # stall_replan_steps steps; a stall while the gripper closes on a block has not moved and only re-plans.
    # 0 = off (benchmarks/recipes/stall_replan.py --release reads both off the demonstrations).
    stall_release_distance: float = 0.0
    stall_release_gripper: float = 0.0

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            # Images arrive in [0, 1] and are mapped to [-1, 1] inside the model.
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,
        }
    )

    # Training presets
    optimizer_lr: float = 3e-4  # paper: 5e-5 at batch 256 and 337 M parameters
    optimizer_betas: tuple[float, float] = (0.9, 0.999)
    optimizer_weight_decay: float = 0.0
    optimizer_grad_clip_norm: float = 1.0
    # AdamW's fused kernel (not in the paper): the same update, a CPU world-model step 2-3 % faster
    optimizer_fused: bool = True
    scheduler_name: str = "cosine"
    scheduler_warmup_steps: int = 100

    def __post_init__(self):
        super().__post_init__()
        if self.stall_replan_steps < 0 or (self.stall_replan_steps > 0 and not self.stall_replan_distance > 0):
            raise ValueError("stall_replan_steps must be >= 0 (0 = off), and stall_replan_distance > 0 when it is on. "
                             f"Got {self.stall_replan_steps=}, {self.stall_replan_distance=}.")
        if self.composition not in ("compositional", "monolithic"):
            raise ValueError(f"composition must be 'compositional' or 'monolithic'. Got {self.composition=}.")
        check_text_encoder_fields(self.text_encoder, self.text_encoder_path, self.text_ngrams)
        if self.grounding_channels < 0 or self.grounding_width < 1 or self.grounding_loss_weight < 0:
            raise ValueError(
                "grounding_channels must be >= 0 (0 = off), grounding_width >= 1 and grounding_loss_weight >= 0. Got "
                f"{self.grounding_channels=}, {self.grounding_width=}, {self.grounding_loss_weight=}."
            )
        if not 0.0 <= self.grounding_teacher_forcing <= 1.0:
            raise ValueError(f"grounding_teacher_forcing must be in [0, 1]. Got {self.grounding_teacher_forcing=}.")
        if self.grounding_target not in ("change", "roles"):
            raise ValueError(f"grounding_target must be 'change' or 'roles'. Got {self.grounding_target=}.")
        if self.grounding_target == "roles" and 0 < self.grounding_channels < 2:
            raise ValueError(f"grounding_target='roles' needs grounding_channels >= 2. Got {self.grounding_channels=}.")
        if len(self.attention_levels) != len(self.unet_channels):
            raise ValueError(
                f"attention_levels needs one flag per U-Net level. Got {self.attention_levels=} and {self.unet_channels=}."
            )
        downsampling = 2 ** (len(self.unet_channels) - 1)
        if self.latent_world_model:
            self._validate_latent_fields(downsampling)
        elif self.image_size % downsampling:
            raise ValueError(
                f"image_size must be divisible by 2 ** (len(unet_channels) - 1) = {downsampling}. "
                f"Got {self.image_size=} and {self.unet_channels=}."
            )
        if self.plan_frames < 1 or self.frame_stride < 1:
            raise ValueError(f"plan_frames and frame_stride must be >= 1. Got {self.plan_frames=}, {self.frame_stride=}.")
        if not 1 <= self.replan_every <= self.plan_frames * self.frame_stride:
            raise ValueError(
                f"replan_every must be in [1, plan_frames * frame_stride = {self.plan_frames * self.frame_stride}]. "
                f"Got {self.replan_every=}."
            )
        if self.track_plan and self.replan_every % self.frame_stride:
            raise ValueError(
                f"track_plan reads {self.frame_stride=} actions per plan frame, so replan_every must be a multiple of "
                f"frame_stride. Got {self.replan_every=}."
            )
        if not 1 <= self.idm_goal_gap <= self.plan_frames or self.plan_lookahead < 0:
            raise ValueError(f"idm_goal_gap must be in [1, plan_frames = {self.plan_frames}] and plan_lookahead >= 0. "
                             f"Got {self.idm_goal_gap=}, {self.plan_lookahead=}.")
        if not 0 <= self.idm_imagined_plan_frame < self.plan_frames:
            raise ValueError(f"idm_imagined_plan_frame indexes the imagined plan's frames: it must be in [0, plan_frames = "
                             f"{self.plan_frames}). Got {self.idm_imagined_plan_frame=}.")
        if self.idm_gap_input and self.idm_goal_gap < 2:
            raise ValueError(f"idm_gap_input lets the IDM read gaps of 1..idm_goal_gap frames, so it needs "
                             f"idm_goal_gap >= 2 (at 1 every gap is 1). Got {self.idm_goal_gap=}.")
        if self.idm_keypoints and (self.idm_backbone != "small_cnn" or self.idm_keypoints < 0):
            raise ValueError(f"idm_keypoints (K > 0) reads the small_cnn backbone's feature map, so it needs "
                             f"idm_backbone='small_cnn'. Got {self.idm_keypoints=}, {self.idm_backbone=}.")
        if self.plan_lookahead and not self.track_plan:
            raise ValueError(f"plan_lookahead sets which plan frame track_plan reads; it needs track_plan=true. "
                             f"Got {self.plan_lookahead=} with {self.track_plan=}.")
        if self.track_read_every is not None and (not self.track_plan or not 1 <= self.track_read_every <= self.frame_stride
                                                  or self.frame_stride % self.track_read_every):
            raise ValueError(f"track_read_every sets how many actions track_plan runs between two reads of the inverse "
                             f"dynamics: it needs track_plan=true and a divisor of frame_stride ({self.frame_stride}). "
                             f"Got {self.track_read_every=} with {self.track_plan=}.")
        if self.plan_samples < 1 or (self.plan_samples > 1 and self.plan_noise == "episode"):
            raise ValueError(f"plan_samples must be >= 1, and 1 with plan_noise='episode' (whose one noise would give "
                             f"identical samples). Got {self.plan_samples=}, {self.plan_noise=!r}.")
        if self.stall_release_distance < 0 or (self.stall_release_distance > 0 and not self.stall_replan_steps):
            raise ValueError(f"stall_release_distance must be >= 0 (0 = off), and it needs the stall re-plan "
                             f"(stall_replan_steps > 0). Got {self.stall_release_distance=}, {self.stall_replan_steps=}.")
        if self.stall_release_distance > 0 and not self.stall_release_gripper < self.stall_gripper_closed_above:
            raise ValueError(f"stall_release_gripper is the open gripper command, below stall_gripper_closed_above. Got "
                             f"{self.stall_release_gripper=}, {self.stall_gripper_closed_above=}.")
        if self.plan_select not in ("medoid", "grounding", "verifier"):
            raise ValueError(f"plan_select must be 'medoid', 'grounding' or 'verifier'. Got {self.plan_select=!r}.")
        if self.plan_select == "verifier" and (self.verifier_width < 8 or self.verifier_width % 8 or self.verifier_dim < 1):
            raise ValueError(f"verifier_width must be a multiple of 8 (its GroupNorm) and verifier_dim >= 1. Got "
                             f"{self.verifier_width=}, {self.verifier_dim=}.")
        if self.plan_select == "grounding" and (self.grounding_target != "roles" or self.grounding_channels < 2):
            raise ValueError(f"plan_select='grounding' scores plans with the departure and arrival maps of "
                             f"grounding_target='roles'. Got {self.grounding_target=!r} "
                             f"with {self.grounding_channels=}.")
        self.train_parts = _str_tuple(self.train_parts)
        if not self.train_parts or any(p not in TRAIN_PART_CHOICES for p in self.train_parts):
            raise ValueError(f"train_parts must be a non-empty subset of {TRAIN_PART_CHOICES}. Got {self.train_parts=}.")
        if "state_inverse_dynamics" in self.train_parts and not self.plan_states:
            raise ValueError("train_parts=[..., state_inverse_dynamics] trains the reader of planned states: it needs "
                             "plan_states=true.")
        if self.act_from not in ACT_FROM or (self.act_from == "states" and not (self.plan_states and self.track_plan)):
            raise ValueError(f"act_from must be one of {ACT_FROM}; 'states' reads the planned states in the tracked "
                             f"loop, so it needs plan_states=true and track_plan=true. Got {self.act_from=!r}, "
                             f"{self.plan_states=}, {self.track_plan=}.")
        if self.plan_states and (self.goal_image_channels or self.cascade_stage or self.super_resolution_paths):
            raise ValueError("plan_states supports neither goal_image_channels nor the super-resolution cascade.")
        if self.plan_noise not in ("fresh", "episode"):
            raise ValueError(f"plan_noise must be 'fresh' (new noise every re-plan) or 'episode' (one draw per episode). "
                             f"Got {self.plan_noise=!r}.")
        if self.max_training_components < 0:
            raise ValueError("max_training_components is the largest language subset a training sample draws (0 = all, "
                             f"the paper's hybrid objective): expected >= 0. Got {self.max_training_components=}.")
        if not self.idm_imagined_plan_weight >= 0:
            raise ValueError("idm_imagined_plan_weight weighs the IDM loss on imagined plans, expected >= 0 (0 = off). "
                             f"Got {self.idm_imagined_plan_weight=}.")
        if not 0 <= self.idm_plan_noise <= 2:
            raise ValueError(f"idm_plan_noise is a std on [-1, 1] pixels, expected in [0, 2]. Got {self.idm_plan_noise=}.")
        if self.idm_backbone not in IMAGE_BACKBONES:
            raise ValueError(f"idm_backbone must be one of {IMAGE_BACKBONES}. Got {self.idm_backbone=}.")
        if self.prediction_type not in ("v_prediction", "epsilon", "sample"):
            raise ValueError(f"prediction_type must be v_prediction, epsilon or sample. Got {self.prediction_type=}.")
        self._validate_paper_extensions()

    @property
    def latent_size(self) -> int:
        """The side of the latents a latent world model diffuses (image_size for a pixel one)."""
        if not self.latent_world_model:
            return self.image_size
        return self.image_size // 2 ** (len(self.autoencoder_channels) - 1)

    def _validate_latent_fields(self, unet_downsampling: int) -> None:
        self.autoencoder_channels = tuple(self.autoencoder_channels)
        ae_down = 2 ** (len(self.autoencoder_channels) - 1)
        if self.image_size % ae_down or self.latent_size % unet_downsampling:
            raise ValueError(
                f"A latent world model needs image_size divisible by the autoencoder's downsampling {ae_down} "
                f"(autoencoder_channels={self.autoencoder_channels}), and the latent side by the U-Net's "
                f"{unet_downsampling}. Got {self.image_size=}, {self.unet_channels=}."
            )
        if self.autoencoder_latent_channels < 1:
            raise ValueError(f"autoencoder_latent_channels must be >= 1. Got {self.autoencoder_latent_channels}.")
        if self.cascade_resolutions:
            raise ValueError("latent_world_model=true does not support cascade_resolutions.")

    def _validate_paper_extensions(self) -> None:
        self.goal_modalities = _str_tuple(self.goal_modalities)
        self.plan_with = _str_tuple(self.plan_with)
        self.cascade_resolutions = tuple(self.cascade_resolutions)
        self.super_resolution_paths = _str_tuple(self.super_resolution_paths)
        bad = [m for m in self.goal_modalities if m not in GOAL_MODALITIES] + (
            ["(repeated)"] if len(set(self.goal_modalities)) != len(self.goal_modalities) else [])
        if bad:
            raise ValueError(f"goal_modalities must be distinct entries of {GOAL_MODALITIES}. Got {self.goal_modalities=}.")
        if any(m not in ("language", *GOAL_MODALITIES) for m in self.plan_with) or not self.plan_with:
            raise ValueError(f"plan_with must be a non-empty subset of ('language', *{GOAL_MODALITIES}). Got {self.plan_with=}.")
        if self.goal_image_source not in GOAL_IMAGE_SOURCES:
            raise ValueError(f"goal_image_source must be one of {GOAL_IMAGE_SOURCES}. Got {self.goal_image_source=}.")
        if self.image_condition_encoder not in ("conv", "vae"):
            raise ValueError(f"image_condition_encoder must be 'conv' or 'vae'. Got {self.image_condition_encoder=}.")
        if self.goal_image_channels and not self.goal_modalities:
            raise ValueError("goal_image_channels=true needs goal_modalities (e.g. --policy.goal_modalities=[goal_image]).")
        if self.goal_modalities and self.image_condition_encoder == "vae" and not self.image_condition_encoder_path:
            raise ValueError("image_condition_encoder='vae' needs image_condition_encoder_path (a local AutoencoderKL directory).")
        if not 0 <= self.sketch_canny_low <= self.sketch_canny_high:
            raise ValueError(f"Need 0 <= sketch_canny_low <= sketch_canny_high. Got {self.sketch_canny_low}, {self.sketch_canny_high}.")
        if self.perceiver_latents < 1 or self.perceiver_layers < 1:
            raise ValueError(f"perceiver_latents and perceiver_layers must be >= 1. Got {self.perceiver_latents}, {self.perceiver_layers}.")
        if self.cascade_resolutions:
            if not 0 <= self.cascade_stage < len(self.cascade_resolutions):
                raise ValueError(f"cascade_stage must index cascade_resolutions. Got {self.cascade_stage=}, {self.cascade_resolutions=}.")
            if self.image_size != self.cascade_resolutions[self.cascade_stage]:
                raise ValueError(
                    f"Stage {self.cascade_stage} of cascade_resolutions={self.cascade_resolutions} runs at "
                    f"{self.cascade_resolutions[self.cascade_stage]}x{self.cascade_resolutions[self.cascade_stage]}: set "
                    f"image_size={self.cascade_resolutions[self.cascade_stage]} (got {self.image_size})."
                )
            if list(self.cascade_resolutions) != sorted(set(self.cascade_resolutions)):
                raise ValueError(f"cascade_resolutions must increase strictly. Got {self.cascade_resolutions}.")
        elif self.cascade_stage != 0:
            raise ValueError(f"cascade_stage={self.cascade_stage} needs cascade_resolutions (every stage's frame size).")
        if self.super_resolution_paths and self.cascade_stage != 0:
            raise ValueError("super_resolution_paths belongs on the base (cascade_stage=0) checkpoint's config.")
        if self.cascade_actions_from not in ("last", "base"):
            raise ValueError(f"cascade_actions_from must be 'last' or 'base'. Got {self.cascade_actions_from=}.")

    @property
    def is_super_resolution(self) -> bool:
        return self.cascade_stage > 0

    @property
    def goal_from_last_frame(self) -> bool:
        """Training batches carry the goal image as one more camera frame (the episode's last)."""
        return bool(self.goal_modalities) and self.goal_image_source == "episode_last_frame"

    # ---- the LeRobot contract ---------------------------------------------------------------------------
    @property
    def observation_delta_indices(self) -> list[int]:
        """The current frame and the plan's future frames, every `frame_stride` control steps; with goal
        modalities from the episode's last frame, one far-future offset that LeRobot clamps to it."""
        indices = [k * self.frame_stride for k in range(self.plan_frames + 1)]
        return indices + [self.goal_frame_offset] if self.goal_from_last_frame else indices

    @property
    def action_delta_indices(self) -> list[int]:
        """Every action of the plan window: the inverse-dynamics targets between consecutive frames.

        A world-model-only stage reads no action, so it asks for the current one only: LeRobot's image datasets
        decode the whole row (camera frames included) of every queried index, so the plan window's
        ``plan_frames * frame_stride`` action rows were most of such a stage's data-loading time."""
        if tuple(self.train_parts) == ("world_model",):
            return [0]
        return list(range(self.plan_frames * self.frame_stride))

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> FusedAdamWConfig:
        return FusedAdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
            fused=self.optimizer_fused,
        )

    def get_scheduler_preset(self) -> DiffuserSchedulerConfig:
        return DiffuserSchedulerConfig(name=self.scheduler_name, num_warmup_steps=self.scheduler_warmup_steps)

    @property
    def camera_key(self) -> str:
        if self.image_key is not None:
            return self.image_key
        cameras = [k for k in self.image_features if k not in (self.goal_image_key, *GOAL_IMAGE_FALLBACK_KEYS)]
        if not cameras:
            raise ValueError("RoboDreamer needs one camera among the input features; none of type VISUAL was given.")
        return cameras[0]

    def validate_features(self) -> None:
        if not self.image_features:
            raise ValueError(
                f"RoboDreamer needs at least one image input feature (type VISUAL). Got {list(self.input_features)}."
            )
        if self.goal_modalities and self.goal_image_source == "feature" and self.goal_image_key not in self.image_features:
            raise ValueError(
                f"goal_image_source='feature' needs the image feature {self.goal_image_key!r}; have {list(self.image_features)}."
            )
        if self.image_key is not None and self.image_key not in self.image_features:
            raise ValueError(f"image_key={self.image_key!r} is not an image input feature; have {list(self.image_features)}.")
        shape = self.image_features[self.camera_key].shape
        if len(shape) != 3 or shape[0] != 3:
            raise ValueError(f"{self.camera_key} must be an RGB image of shape (3, H, W). Got {shape}.")
        if self.robot_state_feature is None:
            raise ValueError("RoboDreamer's inverse dynamics needs `observation.state`; the dataset has none.")
        if self.action_feature is None or len(self.action_feature.shape) != 1:
            raise ValueError(f"RoboDreamer needs a 1-D `action` output feature. Got {self.action_feature}.")
