"""Plan alignment: does an imagined video end in the instructed relation? (the paper's IMO analogue).

RoboDreamer scores generated plans with an object detector; here the objects are flat-coloured, so a
colour detector suffices. Each block is found in a frame by HSV thresholds on its hue (saturated
pixels only: table, bowl and gripper are grey), giving a centroid and a pixel mass; the bowl is the
bright unsaturated region. The instruction's relation is then checked in image coordinates of the
LAST frame (and against the FIRST frame for "picked" = lifted):

  near        centroid offset inside an ellipse of NEAR_MAX block sizes
  left/right  horizontal offset in SIDE_BAND block sizes, inside a cone (small vertical offset)
  front/behind  vertical offset in DEPTH_BAND (front = lower in the image), inside a cone
  on          X above Y by about a block height, horizontally aligned
  into bowl   X's centroid inside the bowl's bounding box (over the first and last frames)
  pick (from bowl)  X's bottom edge rose by >= LIFT_MIN block sizes since the first frame

Offsets are measured in apparent block sizes, so the thresholds hold at 32 and 64 pixels.
The verb's manner (push vs move) is not judged. Thresholds were calibrated on rendered frames
(tests/envs/test_alignment.py: expert end frames pass, initial frames mostly fail).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tasks import DIRECTIONS, Instruction, parse_task

# Hue windows (degrees) of the rendered block colours (measured medians: red 0, orange 34, yellow 58,
# green 125, cyan 183, blue 228, purple 278). Windows wrap around 360 for red.
HUE_WINDOWS: dict[str, tuple[float, float]] = {
    "red": (345.0, 16.0),
    "orange": (22.0, 45.0),
    "yellow": (45.0, 80.0),
    "green": (90.0, 160.0),
    "cyan": (165.0, 200.0),
    "blue": (205.0, 255.0),
    "purple": (260.0, 310.0),
}
MIN_SATURATION = 0.35  # block pixels; the table (0.12), bowl (~0) and gripper (~0.1) stay below
MIN_VALUE = 0.25  # excludes the dark gripper and deep shadow
BOWL_MAX_SATURATION = 0.12
BOWL_MIN_VALUE = 0.80  # the white tray; the lit table peaks near 0.6
MIN_MASS = 0.003  # a detection needs >= 0.3 % of the image (~3 px at 32x32; a block is ~25 px)

# Relation thresholds are in units of the apparent block size s = sqrt(pixel-mass fraction) of the
# blocks involved (about 0.17 image widths), which absorbs resolution and most of the perspective.
# The camera foreshortens world y by about 0.7 in the image, hence the different x and y bands.
NEAR_MAX = (1.6, 1.65)  # "near": (|dx|/NEAR_MAX[0])^2 + (|dy|/NEAR_MAX[1])^2 <= 1
SIDE_BAND = (0.8, 1.9)  # "left/right of": horizontal offset band (block sizes) ...
SIDE_CONE = 0.6  # ... with |dy| <= SIDE_CONE * |dx|
DEPTH_BAND = (0.5, 1.9)  # "in front of / behind": vertical offset band ...
DEPTH_CONE = 1.1  # ... with |dx| <= DEPTH_CONE * |dy|
ON_MAX_DX = 0.45  # "on": horizontal alignment ...
ON_DY = (0.3, 1.0)  # ... and X's centroid this far above Y's
BOWL_MARGIN = 0.01  # "into bowl": X's centroid may sit this far (image units) outside the bowl's bbox
LIFT_MIN = 0.4  # "picked": the blob's bottom edge rose by at least this since the first frame ...
LIFT_MAX_DX = 0.5  # ... while its centroid moved at most this sideways


@dataclass
class Detection:
    """A colour blob: centroid (x right, y down) in [0, 1] image units, and its pixel mass fraction."""

    x: float
    y: float
    mass: float
    bbox: tuple[float, float, float, float] | None = None  # x0, y0, x1, y1 (image units)

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


def rgb_to_hsv(img: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 -> (H, W, 3) float: hue in degrees [0, 360), saturation and value in [0, 1]."""
    rgb = np.asarray(img, dtype=np.float32) / 255.0
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    mx, mn = rgb.max(-1), rgb.min(-1)
    d = mx - mn
    h = np.zeros_like(mx)
    nz = d > 1e-6
    rm = nz & (mx == r)
    gm = nz & (mx == g) & ~rm
    bm = nz & ~rm & ~gm
    h[rm] = ((g - b)[rm] / d[rm]) % 6.0
    h[gm] = (b - r)[gm] / d[gm] + 2.0
    h[bm] = (r - g)[bm] / d[bm] + 4.0
    s = np.where(mx > 1e-6, d / np.maximum(mx, 1e-6), 0.0)
    return np.stack([h * 60.0, s, mx], axis=-1)


def color_mask(hsv: np.ndarray, color: str) -> np.ndarray:
    lo, hi = HUE_WINDOWS[color]
    h = hsv[..., 0]
    in_hue = (h >= lo) | (h < hi) if lo > hi else (h >= lo) & (h < hi)
    return in_hue & (hsv[..., 1] >= MIN_SATURATION) & (hsv[..., 2] >= MIN_VALUE)


def _blob(mask: np.ndarray, with_bbox: bool = False) -> Detection | None:
    n = int(mask.sum())
    h, w = mask.shape
    if n < MIN_MASS * h * w:
        return None
    ys, xs = np.nonzero(mask)
    # Pixel centres in [0, 1] image units.
    cx, cy = (xs.mean() + 0.5) / w, (ys.mean() + 0.5) / h
    bbox = ((xs.min()) / w, ys.min() / h, (xs.max() + 1) / w, (ys.max() + 1) / h) if with_bbox else None
    return Detection(float(cx), float(cy), n / (h * w), bbox)


def detect(frame: np.ndarray, colors: tuple[str, ...] = tuple(HUE_WINDOWS)) -> dict[str, Detection | None]:
    """Blocks (by colour) and the bowl in one (H, W, 3) uint8 frame."""
    hsv = rgb_to_hsv(frame)
    out: dict[str, Detection | None] = {c: _blob(color_mask(hsv, c), with_bbox=True) for c in colors}
    out["bowl"] = _blob((hsv[..., 1] <= BOWL_MAX_SATURATION) & (hsv[..., 2] >= BOWL_MIN_VALUE), with_bbox=True)
    return out


def _relation_ok(rel: str, x: Detection, y: Detection) -> bool:
    # Offsets in block sizes; "on" uses X's size only (Y is half hidden under X).
    scale = np.sqrt(x.mass) if rel == "on" else 0.5 * (np.sqrt(x.mass) + np.sqrt(y.mass))
    dx, dy = (x.x - y.x) / scale, (x.y - y.y) / scale  # image: +x right, +y down (towards the camera)
    if rel == "near":
        return float((dx / NEAR_MAX[0]) ** 2 + (dy / NEAR_MAX[1]) ** 2) <= 1.0
    if rel == "on":
        return abs(dx) <= ON_MAX_DX and ON_DY[0] <= -dy <= ON_DY[1]
    wx, wy = DIRECTIONS[rel]  # world direction; image y is flipped (behind = up = -y)
    if wx != 0:
        along, across = dx * wx, dy
        return SIDE_BAND[0] <= along <= SIDE_BAND[1] and abs(across) <= SIDE_CONE * along
    along, across = -dy * wy, dx
    return DEPTH_BAND[0] <= along <= DEPTH_BAND[1] and abs(across) <= DEPTH_CONE * along


def _lifted(first: Detection, last: Detection) -> bool:
    """The blob's bottom edge rose by LIFT_MIN block sizes; the centroid stayed roughly above its start."""
    scale = np.sqrt(first.mass)
    rise = (first.bbox[3] - last.bbox[3]) / scale
    return rise >= LIFT_MIN and abs(last.x - first.x) / scale <= LIFT_MAX_DX


def plan_alignment(video: np.ndarray, instruction: str | Instruction) -> dict:
    """Score an imagined video (T, H, W, 3) uint8 against a tabletop instruction.

    Returns ``{"aligned": bool, "score": float in [0, 1], "checks": {...}, "detections": {...}}``;
    `score` is the fraction of checks passed (object found, reference found, relation holds).
    """
    video = np.asarray(video)
    if video.ndim != 4 or video.shape[-1] != 3 or video.dtype != np.uint8:
        raise ValueError(f"video must be (T, H, W, 3) uint8, got shape {video.shape} dtype {video.dtype}.")
    ins = instruction if isinstance(instruction, Instruction) else parse_task(instruction)
    colors = tuple(c for c in (ins.obj, ins.ref) if c)
    last = detect(video[-1], colors)
    checks: dict[str, bool] = {"object_found": last[ins.obj] is not None}
    x = last[ins.obj]
    if ins.verb == "pick":
        first = detect(video[0], colors)[ins.obj]
        checks["object_found"] = checks["object_found"] and first is not None
        checks["lifted"] = bool(x is not None and first is not None and _lifted(first, x))
    elif ins.relation == "into bowl":
        # The block in the bowl hides part of it: use the bowl's extent over the first and last frames.
        boxes = [d["bowl"].bbox for d in (detect(video[0], ()), last) if d["bowl"] is not None]
        checks["bowl_found"] = bool(boxes)
        x0, y0 = (min(b[i] for b in boxes) - BOWL_MARGIN for i in (0, 1)) if boxes else (1.0, 1.0)
        x1, y1 = (max(b[i] for b in boxes) + BOWL_MARGIN for i in (2, 3)) if boxes else (0.0, 0.0)
        checks["in_bowl"] = bool(x is not None and x0 <= x.x <= x1 and y0 <= x.y <= y1)
    else:
        y = last[ins.ref]
        checks["reference_found"] = y is not None
        checks["relation"] = bool(x is not None and y is not None and _relation_ok(ins.relation, x, y))
    detections = {k: (None if v is None else {"x": v.x, "y": v.y, "mass": v.mass}) for k, v in last.items()}
    passed = sum(checks.values())
    return {
        "aligned": passed == len(checks),
        "score": passed / len(checks),
        "checks": checks,
        "detections": detections,
    }


def alignment_rate(videos, instructions) -> float:
    """Fraction of (video, instruction) pairs that are aligned."""
    results = [plan_alignment(v, i)["aligned"] for v, i in zip(videos, instructions, strict=True)]
    return float(np.mean(results)) if results else float("nan")
