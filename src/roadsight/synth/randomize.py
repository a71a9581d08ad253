"""Domain randomisation of synthetic object frames, in levels (``data synth object --randomize``).

Why: a detector trained on one clean synthetic look learns that look (flat-shaded bodies under
uniform skies) and finds little on real frames. Randomising what it should be invariant to
pushes it towards shape and context instead. Levels add up:

- 0: the frames as before, byte for byte (nothing here runs, nothing is drawn from any RNG).
- 1 (sensor): exposure/gamma, white balance, lens blur, sensor noise, JPEG compression.
- 2 (scene): also random colours for every surface (road, sidewalk, kerb, grass, paving,
  markings, sky) and road user (paint, clothes), random light (sun and sky colour and
  strength, shadows, haze), a random multiplicative texture over the whole image, and a
  random camera height (1.3–2.0 m) and pitch (principal row ±6 % of the height; the renderer
  assumes a level camera, and for these angles a shifted principal point is a pitched one).
- 3 (clutter): also distractor shapes (poles, boards, blobs in random colours and textures)
  drawn where they cover no labelled box and no DontCare region, so every label stays true.

Everything is drawn from the frame's own generator ``default_rng([seed, index, 2])``: the
same seed and level give the same bytes, and a frame's randomisation does not change its
street layout (which comes from ``[seed, index]``).
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from roadsight.formats.kitti_object import ObjectLabels
from roadsight.synth.camera import Camera
from roadsight.synth.scene import Scene

LEVELS = range(4)


def _colour(rng: np.random.Generator, n: int = 1) -> np.ndarray:
    """Random colours, biased towards the muted ones real streets are full of."""
    grey = rng.uniform(0.05, 0.85, (n, 1))
    tint = rng.uniform(-0.25, 0.25, (n, 3)) * rng.uniform(0, 1, (n, 1))
    return np.clip(grey * (1 + tint), 0.02, 0.98).astype(np.float32)


def randomize_scene(scene: Scene, camera: Camera, level: int, rng: np.random.Generator
                    ) -> tuple[Scene, Camera]:
    """Level >= 2: random surface, object and light colours, camera height and pitch."""
    if level < 2:
        return scene, camera
    look = scene.look
    surfaces = _colour(rng, 6)
    sun_gain, sky_gain = rng.uniform(0.2, 1.4), rng.uniform(0.5, 1.3)
    look = replace(
        look, asphalt=surfaces[0], sidewalk=surfaces[1], curb=surfaces[2], grass=surfaces[3],
        paving=surfaces[4], marking=np.clip(surfaces[5] + 0.4, 0, 1).astype(np.float32),
        sun=(look.sun * sun_gain * rng.uniform(0.8, 1.2, 3)).astype(np.float32),
        ambient=(look.ambient * sky_gain * rng.uniform(0.8, 1.2, 3)).astype(np.float32),
        sky_top=_colour(rng)[0] * rng.uniform(0.6, 1.2),
        sky_horizon=np.clip(_colour(rng)[0] + 0.3, 0, 1).astype(np.float32),
        fog_distance=float(rng.uniform(100, 500)),
        shadow_strength=float(rng.uniform(0.1, 0.85)))
    look = replace(look, haze=(0.6 * look.sky_horizon + 0.4 * look.ambient).astype(np.float32))
    agents = []
    for agent in scene.agents:
        palette = agent.palette.copy()
        recolour = rng.random(len(palette)) < 0.5
        palette[recolour] = _colour(rng, int(recolour.sum()))
        agents.append(replace(agent, palette=palette))
    pitch = rng.uniform(-0.06, 0.06) * camera.height
    camera = replace(camera, mount_height=float(rng.uniform(1.3, 2.0)),
                     cy=float(np.clip(camera.cy + pitch, 0.2 * camera.height,
                                      0.7 * camera.height)))
    return replace(scene, look=look, agents=agents), camera


def _texture(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """A random multiplicative texture: two octaves of smooth noise around 1."""
    h, w = shape
    out = np.ones((h, w), np.float32)
    for cells, strength in ((int(rng.integers(4, 12)), rng.uniform(0, 0.2)),
                            (int(rng.integers(20, 80)), rng.uniform(0, 0.12))):
        coarse = rng.standard_normal((max(2, cells * h // w), cells)).astype(np.float32)
        out += strength * cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    return np.clip(out, 0.4, 1.6)


def _free(mask: np.ndarray, x1: int, y1: int, x2: int, y2: int) -> bool:
    return not mask[max(y1, 0):y2, max(x1, 0):x2].any()


def _distractors(image: np.ndarray, labels: ObjectLabels, rng: np.random.Generator) -> None:
    """Draw clutter in place, only where no labelled box or DontCare region is (with 2 px)."""
    h, w = image.shape[:2]
    taken = np.zeros((h, w), bool)
    for x1, y1, x2, y2 in labels.bbox:
        taken[max(int(y1) - 2, 0):int(y2) + 3, max(int(x1) - 2, 0):int(x2) + 3] = True
    for _ in range(int(rng.integers(2, 12))):
        kind = rng.choice(["pole", "board", "blob"])
        bh = int(h * (rng.uniform(0.2, 0.7) if kind == "pole" else rng.uniform(0.03, 0.25)))
        bw = max(2, int(bh * (rng.uniform(0.03, 0.1) if kind == "pole"
                              else rng.uniform(0.4, 2.5))))
        x1, y1 = int(rng.integers(0, max(1, w - bw))), int(rng.integers(0, max(1, h - bh)))
        x2, y2 = min(w, x1 + bw), min(h, y1 + bh)
        if not _free(taken, x1, y1, x2, y2):
            continue
        colour = _colour(rng)[0] * 255
        patch = np.ones((y2 - y1, x2 - x1, 3), np.float32) * colour
        patch *= _texture((y2 - y1, x2 - x1), rng)[..., None]
        region = image[y1:y2, x1:x2].astype(np.float32)
        if kind == "blob":
            mask = np.zeros((y2 - y1, x2 - x1), np.uint8)
            cv2.ellipse(mask, ((x2 - x1) // 2, (y2 - y1) // 2), ((x2 - x1) // 2, (y2 - y1) // 2),
                        0, 0, 360, 1, -1)
            patch = np.where(mask[..., None] > 0, patch, region)
        image[y1:y2, x1:x2] = np.clip(patch, 0, 255).astype(np.uint8)
        taken[y1:y2, x1:x2] = True


def randomize_image(image: np.ndarray, labels: ObjectLabels, level: int,
                    rng: np.random.Generator) -> np.ndarray:
    """Levels 1–3 on a rendered uint8 RGB frame (labels are only read, to keep them true)."""
    if level < 1:
        return image
    out = image.copy()
    if level >= 3:
        _distractors(out, labels, rng)
    lin = out.astype(np.float32) / 255
    if level >= 2:
        lin *= _texture(lin.shape[:2], rng)[..., None]
    gain = np.exp(rng.normal(0, 0.3)) * rng.uniform(0.8, 1.2, 3)  # exposure x white balance
    lin = np.clip(lin * gain, 0, 1) ** rng.uniform(0.7, 1.4)
    if rng.random() < 0.5:
        lin = cv2.GaussianBlur(lin, (0, 0), float(rng.uniform(0.3, 1.5)))
    lin += rng.normal(0, rng.uniform(0, 8) / 255, lin.shape).astype(np.float32)
    out = np.clip(lin * 255 + 0.5, 0, 255).astype(np.uint8)
    if rng.random() < 0.7:
        _, data = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY,
                                                         int(rng.integers(20, 96))])
        out = cv2.imdecode(data, cv2.IMREAD_COLOR)[..., ::-1].copy()
    return out
