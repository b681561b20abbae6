"""Re-encode an image demo dataset (make_demos.py --no-video) as AV1 video, without rendering again.

    python examples/metaworld/reencode_as_video.py data/metaworld_images data/metaworld_video

The frames go through the same `add_frame` path as `make_demos.py --video`, so the result is what that would
have written from the same rollouts (the PNG frames are lossless copies of the renders). The recorded run in
benchmarks/results/metaworld.json wrote image demos first and re-encoded them with this script: training from
PNG images is about 4x slower in LeRobot 0.6.1 (docs/metaworld.md).
"""

import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

sys.path.insert(0, str(Path(__file__).resolve().parent))
import make_demos as md  # noqa: E402

src_root, dst_root = Path(sys.argv[1]), Path(sys.argv[2])
src = LeRobotDataset(md.REPO_ID, root=src_root)
hf = src.hf_dataset
tasks = src.meta.tasks.index.tolist()
dst = LeRobotDataset.create(repo_id=md.REPO_ID, fps=src.fps, features=md.dataset_features(True), root=dst_root,
                            robot_type=md.ROBOT_TYPE, use_videos=True)
t = time.time()
ep = np.asarray(hf.with_format("numpy")["episode_index"])
for e in range(src.num_episodes):
    for i in np.flatnonzero(ep == e):
        row = hf[int(i)]
        img = (row["observation.image"].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        dst.add_frame({"observation.image": img, "observation.state": row["observation.state"].numpy(),
                       "action": row["action"].numpy(), "task": tasks[int(row["task_index"])]})
    dst.save_episode()
    print(f"episode {e}: {time.time() - t:.0f} s", flush=True)
dst.finalize()
for name in ("robodreamer_components.json", "metaworld_demos.json"):
    shutil.copy(src_root / "meta" / name, dst_root / "meta" / name)
record = json.loads((dst_root / md.RECORD_FILE).read_text())
record.update(video=True, reencoded_from=str(src_root), reencode_seconds=round(time.time() - t, 1))
(dst_root / md.RECORD_FILE).write_text(json.dumps(record, indent=2) + "\n")
