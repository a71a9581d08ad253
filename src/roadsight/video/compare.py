"""Table 4.1 over seeds: every temporal variant trained with the same budget, scored per frame.

One run answers "is the temporal gain real?": each variant (D, F, FD, ConvLSTM) is trained
once per seed on the same frozen detector, the same sequences and the same number of steps,
then run online over the val sequences. Base is the detector alone, so it has no seed.
The frozen detector's share of that work is the same for every model, so it is done once:
the val frames are observed once and every model is replayed on those observations (the
same detections as streaming, tested), and the variants of one seed share one training
cache. FPS is still streamed for real, detector included, once per variant.
Cells are mean ± std over seeds (sample std, ddof=1), and each variant's mAP gain over Base is
set against its own seed-to-seed spread: a gain smaller than the spread is not evidence.

The devkit caps AP|R40 at 100·(n−1)/40 for a cell with n ≤ 40 objects (``kitti-object-eval``),
so the ground-truth count of every cell is reported with the table and cells under 41 objects
are flagged.

Each model's val detections are also written as KITTI tracking result files
(``OUT/detections/<variant>-s<seed>/SSSS.txt``, Base as ``base``), the input of
``roadsight track compare``, which tracks them with SORT and ours.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from roadsight.core.atomic import atomic_write_text
from roadsight.core.errors import RoadsightError
from roadsight.metrics.kitti_object_rules import DIFFICULTIES
from roadsight.metrics.spread import mean_std

VARIANTS = ("D", "F", "FD", "convlstm")
PRESET_OF = {"D": "d", "F": "f", "FD": "fd", "convlstm": "convlstm"}
TABLE_CLASSES = ("Car", "Pedestrian", "Cyclist")
MIN_OBJECTS = 41  # below this the devkit's AP|R40 cap binds


@dataclass
class VariantScores:
    """Per seed: mAP, FPS and the AP|R40 of every class x difficulty cell (nan: not detected)."""

    name: str
    seeds: list[int]
    map_r40: list[float]
    fps: list[float]
    cells: dict[str, list[float]]  # "Car/moderate" -> one AP per seed


def _cells(result) -> dict[str, float]:
    """AP|R40 per 'Class/difficulty'; 0 for a class the model never detected (as mAP counts)."""
    return {f"{cls}/{d}": float(result.classes[cls][d].ap_r40) if cls in result.classes else 0.0
            for cls in TABLE_CLASSES for d in DIFFICULTIES}


def gt_counts(stream) -> dict[str, int]:
    """Ground-truth objects per 'Class/difficulty' cell of the evaluated frames (devkit rules)."""
    from roadsight.metrics.kitti_object import evaluate_arrays

    # Scoring the ground truth against itself makes the devkit count every cell's objects.
    perfect = [dataclasses.replace(g, score=np.ones(len(g))) for g in stream.gt]
    result = evaluate_arrays(stream.gt, perfect, classes=TABLE_CLASSES)
    return {f"{cls}/{d}": int(result.classes[cls][d].n_gt) if cls in result.classes else 0
            for cls in TABLE_CLASSES for d in DIFFICULTIES}


def _score(model, observed, detections_dir: Path, sequences: dict[str, int]):
    """Score ``model`` on the val frames observed beforehand; detections written."""
    from roadsight.video.evaluate import evaluate_stream, stream_observed
    from roadsight.video.predict import write_stream_result

    stream = stream_observed(model, observed)
    write_stream_result(stream, sequences, detections_dir)
    return evaluate_stream(stream, model.detector.classes)


def _fps(model, data: str | Path, sequences: dict[str, int], device: str) -> float:
    """FPS streamed for real (detector and temporal part, batch 1) on the first val sequence."""
    from roadsight.video.evaluate import stream_sequences

    first = next(iter(sequences))
    return stream_sequences(model, data, [first], device, {first: sequences[first]}).fps


def compare_variants(detector_path: str | Path, data: str | Path, out_dir: str | Path,
                     variants: Sequence[str] = VARIANTS, seeds: Sequence[int] = (0, 1, 2),
                     steps: int | None = None, overrides: Sequence[str] = (),
                     device: str = "cpu", progress: bool = True) -> dict[str, Any]:
    """Train every variant for every seed, score all on the val split; writes compare.json.

    Work that does not depend on the variant is done once: the frozen detector observes the
    val frames once (every model is scored on those observations, which gives the detections
    streaming would give; FPS is streamed for real on the first val sequence), and the
    variants of one seed share one training cache (``video.train.build_cache``). Seeds are
    the outer loop, and compare.json is rewritten after each seed, so a run cut short still
    leaves the table of the seeds it finished.
    """
    from roadsight.core.checkpoint import load_model
    from roadsight.core.config import apply_overrides
    from roadsight.video.config import load_video_config
    from roadsight.video.evaluate import evaluate_stream, observe_sequences, stream_sequences
    from roadsight.video.model import TemporalDetector, VideoModelConfig
    from roadsight.video.predict import write_stream_result
    from roadsight.video.train import (
        build_cache,
        cache_key,
        load_frozen_detector,
        split_sequences,
        train,
        train_clips,
    )

    if not variants:
        raise RoadsightError(f"give at least one variant to train ({', '.join(VARIANTS)})")
    unknown = [v for v in variants if v not in PRESET_OF]
    if unknown:
        raise RoadsightError(f"unknown variant(s) {', '.join(unknown)}; choose from "
                             f"{', '.join(VARIANTS)} (Base is always scored)")
    if not seeds:
        raise RoadsightError("give at least one seed")
    out_dir = Path(out_dir)
    detector, detector_config = load_frozen_detector(detector_path)

    def config_of(variant: str, seed: int):
        edits = [f"seed={seed}", *overrides] + ([f"loop.steps={steps}"] if steps else [])
        return apply_overrides(load_video_config(PRESET_OF[variant]), edits)

    for variant in variants:  # a variant this detector cannot carry is refused before training
        TemporalDetector(detector, config_of(variant, seeds[0]).model)
    probe = config_of(variants[0], seeds[0])
    val = split_sequences(data, probe.data.val_split)
    base_model = TemporalDetector(detector, VideoModelConfig(variant="base"))
    stream = stream_sequences(base_model, data, list(val), device, val, progress=progress)
    write_stream_result(stream, val, out_dir / "detections" / "base")
    base_result = evaluate_stream(stream, detector.classes)
    counts = gt_counts(stream)
    scores = {"Base": VariantScores("Base", [], [float(base_result.map_r40)], [stream.fps],
                                    {k: [v] for k, v in _cells(base_result).items()})}
    for variant in variants:
        scores[variant] = VariantScores(variant, [], [], [], {k: [] for k in counts})
    observed: dict[tuple, Any] = {}  # (top_k, tap) -> the val frames' observations
    cache, key = None, None  # the last training cache built, and its cache_key
    for seed in seeds:
        for variant in variants:
            config = config_of(variant, seed)
            model = TemporalDetector(detector, config.model)
            wanted = cache_key(config)
            if config.data.cache_candidates and wanted != key:
                # Equal but for the seed: the new cache borrows the old one's plain frames.
                lend = cache if key is not None and key[1:] == wanted[1:] else None
                cache = None  # freed before the build unless lent
                cache = build_cache(config, model, train_clips(config, detector_config, data),
                                    device, progress, plain_from=lend)
                key, lend = wanted, None
            run = out_dir / "runs" / f"{variant}-s{seed}"
            result, _ = train(config, detector_path, data, run, device=device,
                              progress=progress, validate=False,
                              cache=cache if config.data.cache_candidates else None)
            trained = load_model(result.last_path, task="video")
            view = (trained.config.top_k, trained.tap)
            if view not in observed:
                observed[view] = observe_sequences(trained, data, list(val), device, val,
                                                   progress)
            scored = _score(trained, observed[view],
                            out_dir / "detections" / f"{variant}-s{seed}", val)
            entry = scores[variant]
            entry.seeds.append(int(seed))
            entry.map_r40.append(float(scored.map_r40))
            if not entry.fps:  # a property of the architecture, not of the seed
                entry.fps.append(_fps(trained, data, val, device))
            for cell, value in _cells(scored).items():
                entry.cells[cell].append(value)
        summary = _summary(scores, counts, config.loop.steps, list(val),
                           list(seeds[:seeds.index(seed) + 1]))
        atomic_write_text(out_dir / "compare.json", json.dumps(summary, indent=2) + "\n")
    return summary


def _summary(scores: dict[str, VariantScores], counts: dict[str, int], steps: int | None,
             val: list[str], seeds: list[int]) -> dict[str, Any]:
    base_map = scores["Base"].map_r40[0]
    rows = []
    for name, entry in scores.items():
        mean, std = mean_std(entry.map_r40)
        gain = None if name == "Base" else round(mean - base_map, 2)
        rows.append({
            "variant": name, "seeds": entry.seeds, "map_r40": [round(mean, 2), round(std, 2)],
            "gain_over_base": gain,
            # a gain is evidence only when it is larger than the variant's own seed spread;
            # one seed has no spread to beat (its std reads 0), so that stays undecided
            "gain_exceeds_spread": (None if gain is None or len(entry.map_r40) < 2
                                    else bool(gain > std)),
            "fps": round(float(np.mean(entry.fps)), 1),
            "cells": {k: [round(v, 2) for v in mean_std(values)]
                      for k, values in entry.cells.items()},
        })
    thin = [k for k, n in counts.items() if n < MIN_OBJECTS and k.split("/")[0] != "Cyclist"]
    return {"steps": steps, "seeds": seeds, "val_sequences": val, "gt_counts": counts,
            "cells_under_41_objects": thin, "rows": rows,
            "order_by_map": [r["variant"] for r in sorted(rows, key=lambda r: -r["map_r40"][0])]}


def format_table(summary: dict[str, Any]) -> str:
    """The summary as text: one row per variant, mean ± std per cell, gain vs spread."""
    keys = list(summary["gt_counts"])
    head = f"{'variant':<10}{'mAP':>14}{'gain':>8}{'>spread':>9}{'FPS':>7}" + "".join(
        f"{k.replace('/', ' ')[:15]:>16}" for k in keys)
    lines = [head]
    for row in summary["rows"]:
        mean, std = row["map_r40"]
        gain = "" if row["gain_over_base"] is None else f"{row['gain_over_base']:+.2f}"
        beyond = "" if row["gain_over_base"] is None else (
            "1 seed" if row["gain_exceeds_spread"] is None
            else "yes" if row["gain_exceeds_spread"] else "no")
        cells = "".join(f"{m:>9.2f}±{s:<6.2f}" for m, s in row["cells"].values())
        lines.append(f"{row['variant']:<10}{mean:>8.2f}±{std:<5.2f}{gain:>8}{beyond:>9}"
                     f"{row['fps']:>7.1f}{cells}")
    lines.append(f"{'GT objects':<48}" + "".join(f"{summary['gt_counts'][k]:>16}" for k in keys))
    return "\n".join(lines)
