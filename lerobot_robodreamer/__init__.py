"""RoboDreamer: a compositional video world model that plans by imagining video (Zhou et al., ICML 2024).

This package holds the model science, independent of LeRobot's policy API:

- `language`            instruction parser (components l_i)
- `text_encoding`, `image_conditioning`, `perceiver`, `conditioning`: condition tokens of every modality
- `video_unet`, `diffusion`, `guidance`, `world_model`, `cascade`, `ema`: the video world model
- `inverse_dynamics`, `planner`: from imagined frames to actions
- `dataset_meta`        the `meta/` side file mapping each task string to its parsed components
- `video_backend`       hides a torchcodec that cannot load, so LeRobot falls back to PyAV quietly
- `envs`                the MuJoCo tabletop benchmark for compositional instructions

The LeRobot-facing policy lives in `lerobot_policy_robodreamer` (folder `policies/`).
"""

__version__ = "0.1.0"
