"""Write a latent checkpoint's frozen autoencoder as a `robodreamer-train-autoencoder` directory.

A new world model on the same latents (`world_model_cpu.sh` with AE=OUT) then needs no autoencoder run (25 min at one
thread): `python benchmarks/recipes/export_autoencoder.py checkpoints/robodreamer_tabletop_cpu outputs/latent/ae`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from safetensors.torch import load_file

from lerobot_robodreamer.frame_autoencoder import LATENT_STATS_FILE, FrameAutoencoder

PREFIX = "planner.world_model.autoencoder."


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", help="a policy directory of a latent world model (config.json, model.safetensors)")
    parser.add_argument("output", help="the autoencoder directory to write")
    args = parser.parse_args(argv)
    root = Path(args.checkpoint)
    config = json.loads((root / "config.json").read_text())
    if not config.get("latent_world_model"):
        raise SystemExit(f"{root} is not a latent world model's checkpoint (latent_world_model is not true).")
    state = {k[len(PREFIX):]: v for k, v in load_file(str(root / "model.safetensors")).items() if k.startswith(PREFIX)}
    autoencoder = FrameAutoencoder(tuple(config["autoencoder_channels"]), config["autoencoder_latent_channels"],
                                   config["image_size"])
    autoencoder.load_state_dict(state)
    out = Path(args.output)
    if (out / "config.json").exists():
        raise SystemExit(f"{out} already holds an autoencoder: remove it or choose another output.")
    autoencoder.vae.save_pretrained(str(out))
    stats = {"mean": autoencoder.latent_mean.tolist(), "std": autoencoder.latent_std.tolist()}
    (out / LATENT_STATS_FILE).write_text(json.dumps(stats, indent=2) + "\n")
    print(f"wrote {out} from {root}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
