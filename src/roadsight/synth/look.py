"""Per-scene appearance: sun, sky, exposure, surface palette, sensor noise and blur.

Everything a detector should be invariant to is drawn here from the scene's random generator,
so that two scenes with the same layout can still look different (time of day, overcast or
sunny, exposure, camera noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Look:
    """Lighting and palette of one scene. Colours are linear RGB in [0, 1]."""

    sun_world: np.ndarray  # (3,) unit vector towards the sun, world axes (X, y down, Z)
    sun: np.ndarray  # (3,) direct light colour/intensity
    ambient: np.ndarray  # (3,) sky light
    sky_top: np.ndarray
    sky_horizon: np.ndarray
    haze: np.ndarray  # colour distant things fade to
    fog_distance: float  # metres at which contrast has dropped to 1/e
    asphalt: np.ndarray
    sidewalk: np.ndarray
    curb: np.ndarray
    grass: np.ndarray
    paving: np.ndarray
    marking: np.ndarray
    exposure: float
    contrast: float
    white_balance: np.ndarray  # (3,) per-channel gain of the sensor
    noise_sigma: float  # standard deviation of sensor noise in 8-bit units
    blur: float  # radius in pixels of the lens softness (a box blur below one pixel)
    shadow_strength: float  # how much of the direct light a shadow removes

    def sun_in_camera(self, yaw: float) -> np.ndarray:
        """The sun direction in a camera heading ``yaw`` (same rotation as CameraPose)."""
        c, s = np.cos(yaw), np.sin(yaw)
        x, y, z = self.sun_world
        return np.array([c * x - s * z, y, s * x + c * z])


def _jitter(rng: np.random.Generator, base, spread: float) -> np.ndarray:
    return np.clip(np.asarray(base, np.float32) * (1 + rng.normal(0, spread, 3)), 0, 1).astype(
        np.float32)


def sample_look(rng: np.random.Generator) -> Look:
    """A random but plausible daytime look: sunny, hazy, overcast or low evening sun."""
    weather = rng.choice(["sunny", "hazy", "overcast", "evening"], p=[0.45, 0.2, 0.25, 0.1])
    azimuth = rng.uniform(-np.pi, np.pi)
    elevation = {"sunny": rng.uniform(0.5, 1.1), "hazy": rng.uniform(0.4, 1.0),
                 "overcast": rng.uniform(0.6, 1.2), "evening": rng.uniform(0.12, 0.35)}[weather]
    sun_world = np.array([np.cos(elevation) * np.sin(azimuth), -np.sin(elevation),
                          np.cos(elevation) * np.cos(azimuth)])
    if weather == "sunny":
        sun, ambient = _jitter(rng, [1.0, 0.96, 0.88], 0.05), _jitter(rng, [0.42, 0.46, 0.55], 0.1)
        sky_top, sky_h = _jitter(rng, [0.25, 0.45, 0.85], 0.1), _jitter(rng, [0.7, 0.8, 0.92], 0.05)
        shadow = rng.uniform(0.6, 0.8)
    elif weather == "hazy":
        sun, ambient = _jitter(rng, [0.8, 0.78, 0.72], 0.05), _jitter(rng, [0.55, 0.56, 0.6], 0.08)
        sky_top, sky_h = _jitter(rng, [0.55, 0.65, 0.8], 0.08), _jitter(rng, [0.85, 0.86, 0.88],
                                                                          0.04)
        shadow = rng.uniform(0.4, 0.6)
    elif weather == "overcast":
        sun, ambient = _jitter(rng, [0.3, 0.3, 0.32], 0.1), _jitter(rng, [0.8, 0.82, 0.86], 0.06)
        sky_top, sky_h = _jitter(rng, [0.68, 0.7, 0.74], 0.06), _jitter(rng, [0.85, 0.86, 0.88],
                                                                          0.03)
        shadow = rng.uniform(0.2, 0.35)
    else:
        sun, ambient = _jitter(rng, [1.0, 0.72, 0.45], 0.06), _jitter(rng, [0.35, 0.36, 0.48], 0.1)
        sky_top, sky_h = _jitter(rng, [0.3, 0.38, 0.65], 0.1), _jitter(rng, [0.95, 0.7, 0.5], 0.06)
        shadow = rng.uniform(0.55, 0.75)
    grey = rng.uniform(0.16, 0.3)
    return Look(
        sun_world=sun_world, sun=sun, ambient=ambient, sky_top=sky_top, sky_horizon=sky_h,
        haze=(0.6 * sky_h + 0.4 * ambient).astype(np.float32),
        fog_distance=float(rng.uniform(150, 450) if weather != "hazy" else rng.uniform(80, 160)),
        asphalt=_jitter(rng, [grey, grey, grey * 1.04], 0.04),
        sidewalk=_jitter(rng, [0.45, 0.43, 0.4], 0.08),
        curb=_jitter(rng, [0.6, 0.6, 0.58], 0.05),
        grass=_jitter(rng, [0.22, 0.36, 0.12], 0.12),
        paving=_jitter(rng, [0.5, 0.42, 0.36], 0.1),
        marking=_jitter(rng, [0.85, 0.85, 0.82], 0.03),
        exposure=float(np.exp(rng.normal(0.0, 0.18))),
        contrast=float(rng.uniform(0.85, 1.15)),
        white_balance=np.clip(1 + rng.normal(0, 0.04, 3), 0.85, 1.15).astype(np.float32),
        noise_sigma=float(rng.uniform(1.0, 4.0)),
        blur=float(rng.uniform(0.2, 0.7)),
        shadow_strength=float(shadow),
    )
