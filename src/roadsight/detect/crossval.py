"""Cross-validation over a few labelled real roots, scored once on the pooled out-of-fold results.

Why this protocol (``roadsight detect cv``): with a handful of labelled frames of a camera there
is no separate test set to spare, and one small fold is a poor score. The KITTI devkit's AP|R40
cannot exceed ``100 (n - 1) / 40`` in a cell of n <= 40 objects, so scoring each fold apart
caps and scatters the numbers. Here every root is held out once: a detector is trained on the
other roots, predicts every frame of the held-out root, and all roots' out-of-fold result files
are scored together in ONE KITTI evaluation against all the labels. No frame is ever scored by
a model that trained on it. The same folds give the baseline row (the same recipe on the real
frames alone, from scratch, same steps), so a recipe's number is always read next to it.

``zero_shot`` scores instead, on every frame of every root, the preset's synthetic pretraining
alone (``data.synthetic.pretrain_steps``, cached): it never saw a real frame.
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from roadsight.core.atomic import atomic_write_text
from roadsight.core.errors import ConfigError, RoadsightError
from roadsight.detect.config import DetectConfig
from roadsight.detect.postprocess import Postprocess
from roadsight.formats.kitti_object import KittiObjectRoot, ObjectLabels, read_labels
from roadsight.metrics.kitti_object_rules import DIFFICULTIES
from roadsight.metrics.kitti_object_rules import EVALUATED_CLASSES as CLASSES

BASELINE = "real frames alone, from scratch"  # the baseline's row name


@dataclass
class Fold:
    """One fold: the roots a detector trains on and the root it predicts (never seen)."""

    train: list[Path]
    held_out: Path


@dataclass
class CrossValResult:
    """The pooled evaluation (``KittiObjectResult``), objects per cell, and each fold's run."""

    name: str
    result: object
    counts: dict[str, dict[str, int]]
    folds: list[dict]

    def ap(self, cls: str, difficulty: str) -> float:
        return _ap(self.to_json_dict(), cls, difficulty)

    def to_json_dict(self) -> dict:
        return {"name": self.name, "counts": self.counts, "folds": self.folds,
                "kitti": self.result.to_json_dict()}


def fold_plan(roots: Sequence[str | Path]) -> list[Fold]:
    """Leave-one-root-out folds; at least two roots, no root twice, no frame id twice."""
    roots = [Path(r) for r in roots]
    if len(roots) < 2:
        raise RoadsightError("cross-validation needs at least two --data roots (each is held "
                             "out once)")
    if len({r.resolve() for r in roots}) != len(roots):
        raise RoadsightError("a --data root is given twice")
    seen: dict[str, Path] = {}
    for root in roots:
        for fid in KittiObjectRoot(root).frame_ids():
            if fid in seen:
                raise RoadsightError(f"frame id {fid} is in both {seen[fid]} and {root}: the "
                                     "pooled evaluation needs unique frame ids")
            seen[fid] = root
    return [Fold([r for r in roots if r != held], held) for held in roots]


def pooled_ground_truth(roots: Sequence[Path]) -> list[tuple[str, ObjectLabels]]:
    """Every frame's labels of every root, as ``(frame id, labels)``."""
    out = []
    for root in roots:
        kitti = KittiObjectRoot(root)
        out += [(fid, read_labels(kitti.label_path(fid))) for fid in kitti.frame_ids()]
    return out


def object_counts(result) -> dict[str, dict[str, int]]:
    """Objects the devkit counted per class and difficulty in ``result`` (a
    ``KittiObjectResult``; its ``n_gt``: DontCare, too small or too occluded ones excluded)."""
    return {c: {d: int(result.classes[c][d].n_gt) if c in result.classes else 0
                for d in DIFFICULTIES} for c in CLASSES}


def baseline_config(config: DetectConfig) -> DetectConfig:
    """The same recipe on the real frames alone, from scratch: no synthetic frames, no
    pretraining, the same steps, batch, augmentation (copy-paste of real crops included)."""
    return replace(config, data=replace(config.data, synthetic=None))


def predict_root(model_path: Path | Sequence[Path], root: Path, out_dir: Path,
                 device: str = "cpu", postprocess: Postprocess | None = None) -> int:
    """Write ``model_path``'s result file (or, given several, their ensemble's:
    ``detect.predictor.load_predictors``) for every frame of ``root`` into ``out_dir``, with
    ``postprocess`` instead of the checkpoint's own if given."""
    from roadsight.datasets.detection import DetectionFrames
    from roadsight.detect.evaluate import predict_frames
    from roadsight.detect.predictor import load_predictors
    from roadsight.formats.kitti_object import write_results

    paths = [model_path] if isinstance(model_path, str | Path) else list(model_path)
    predictor = load_predictors(paths, device)
    if postprocess is not None:
        for member in getattr(predictor, "members", [predictor]):
            member.model.postprocess = postprocess
    w, h = predictor.input_size[1], predictor.input_size[0]
    frames = DetectionFrames(root, predictor.classes, [w, h], split="all")
    rows = predict_frames(predictor, frames)
    for fid, labels in zip(frames.frame_ids, rows, strict=True):
        write_results(out_dir / f"{fid}.txt", labels)
    return len(rows)


def crossval(config: DetectConfig, roots: Sequence[str | Path], out: str | Path, *,
             name: str = "run", zero_shot: bool = False, device: str = "cpu",
             progress: bool = True) -> CrossValResult:
    """Train fold by fold into ``out/fold-<k>/`` (a finished fold is reused), predict each
    held-out root into ``out/data/``, score all of it once; writes ``out/cv.json``.

    Every model is scored with ``config``'s post-processing (it does not change training),
    so changing only that re-scores a finished run without training it again."""
    from roadsight.detect.train import detection_frames, pretraining_of, train, training_roots
    from roadsight.metrics.kitti_object import evaluate_frames

    folds = fold_plan(roots)
    out = Path(out)
    data = out / "data"
    data.mkdir(parents=True, exist_ok=True)
    runs = []
    if zero_shot:
        if config.data.synthetic is None or config.data.synthetic.pretrain_steps <= 0:
            raise ConfigError("--zero-shot scores the preset's synthetic pretraining, but it "
                              "has none (data.synthetic.pretrain_steps)")
        for fold in folds:
            start = time.perf_counter()
            # The same pretraining as the fold's own (anchors from its training roots' labels
            # with ``anchors_from: data``; otherwise one pretraining serves every fold).
            sources, _ = training_roots(config, fold.train, progress)
            frames = [detection_frames(config, root, config.data.train_split)
                      for root in sources]
            _, model = pretraining_of(config, frames, device, progress)
            wall = time.perf_counter() - start
            n = predict_root(model, fold.held_out, data, device, config.model.postprocess)
            runs.append({"model": str(model), "trained_on": [], "scored": str(fold.held_out),
                         "frames": n, "train_wall_s": round(wall, 1)})
    for k, fold in enumerate([] if zero_shot else folds):
        run_dir = out / f"fold-{k}"
        last, done = run_dir / "checkpoints" / "last.pt", run_dir / "done.json"
        if done.exists():
            wall = json.loads(done.read_text())["train_wall_s"]
        else:
            start = time.perf_counter()
            # An interrupted fold continues bit for bit (core.trainer) instead of restarting.
            train(config, fold.train, run_dir, resume=last.exists(), device=device,
                  progress=progress)
            wall = round(time.perf_counter() - start, 1)
            atomic_write_text(done, json.dumps({"train_wall_s": wall}))
        n = predict_root(last, fold.held_out, data, device, config.model.postprocess)
        runs.append({"model": str(last), "trained_on": [str(r) for r in fold.train],
                     "scored": str(fold.held_out), "frames": n, "train_wall_s": wall})
    gt = pooled_ground_truth([f.held_out for f in folds])
    result = evaluate_frames(gt, data, classes=CLASSES)
    cv = CrossValResult(name, result, object_counts(result), runs)
    atomic_write_text(out / "cv.json", json.dumps(cv.to_json_dict(), indent=1))
    return cv


def cross_validate(config: DetectConfig, roots: Sequence[str | Path], out: str | Path, *,
                   name: str, seeds: Sequence[int] | None = None, zero_shot: bool = False,
                   baseline: bool = True, device: str = "cpu", progress: bool = True
                   ) -> tuple[list[CrossValResult], str]:
    """:func:`crossval` of ``config`` into ``out`` (or, with ``seeds``, once per seed into
    ``out/seed-<s>/``), each with its :func:`baseline_config` row under ``baseline/`` and the
    pooled precision-recall curves under ``plots/``; writes ``out/table.md``, the rows followed,
    over seeds, by their :func:`seed_summary`. Returns the recipe's results and the table."""
    from roadsight.report.pr_curves import write_pr_curves

    out = Path(out)
    runs = ([(config, out, "")] if seeds is None else
            [(replace(config, seed=s), out / f"seed-{s}", f", seed {s}") for s in seeds])
    recipe, alone = [], []
    for run_config, where, suffix in runs:
        recipe.append(crossval(run_config, roots, where, name=name + suffix,
                               zero_shot=zero_shot, device=device, progress=progress))
        write_pr_curves(recipe[-1].result, where / "plots")
        if baseline:
            alone.append(crossval(baseline_config(run_config), roots, where / "baseline",
                                  name=BASELINE + suffix, device=device, progress=progress))
            write_pr_curves(alone[-1].result, where / "baseline" / "plots")
    rows = [row.to_json_dict() for row in recipe]
    base_rows = [row.to_json_dict() for row in alone]
    if seeds is not None:
        rows += seed_summary(rows, name)
        base_rows += seed_summary(base_rows, BASELINE) if base_rows else []
    table = markdown_table(rows + base_rows)
    atomic_write_text(out / "table.md", table + "\n")
    return recipe, table


def _ap(row: dict, cls: str, difficulty: str) -> float:
    cells = row["kitti"]["classes"].get(cls)
    return float(cells[difficulty]["ap_r40"] or 0.0) if cells else 0.0


def markdown_table(rows: Sequence[dict]) -> str:
    """One line per row (``CrossValResult.to_json_dict()``, i.e. a ``cv.json``): Car /
    Pedestrian / Cyclist AP|R40 E / M / H, objects per cell in the head, each fold's
    training minutes."""
    counts = rows[0]["counts"]
    objects = {c: " / ".join(str(counts[c][d]) for d in DIFFICULTIES) for c in CLASSES}
    head = (["run"] + [f"{c} AP\\|R40 E / M / H ({objects[c]} objects)" for c in CLASSES]
            + ["train min (per fold)"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        if row["counts"] != counts:
            raise RoadsightError(f"{row['name']}: scored on other frames than {rows[0]['name']}")
        cells = [" / ".join(f"{_ap(row, c, d):.2f}" for d in DIFFICULTIES) for c in CLASSES]
        minutes = ", ".join(f"{f['train_wall_s'] / 60:.1f}" for f in row["folds"])
        lines.append("| " + " | ".join([row["name"], *cells, minutes]) + " |")
    return "\n".join(lines)


def seed_summary(rows: Sequence[dict], name: str) -> list[dict]:
    """Rows in ``cv.json``'s shape holding the mean and, from two rows on, the sample standard
    deviation over ``rows`` (one run per seed, same folds) of every AP|R40 cell and of each
    fold's training time, for :func:`markdown_table`.

    Why: on 40 real frames one seed is not a measurement. The same recipe on the same folds
    gave Car Moderate 23.4 to 37.6 over four seeds, so a recipe is read as its mean with the
    spread beside it, never as its best seed."""
    if not rows:
        raise RoadsightError("no runs to summarise")
    counts = rows[0]["counts"]
    for row in rows:
        if row["counts"] != counts or len(row["folds"]) != len(rows[0]["folds"]):
            raise RoadsightError(f"{row['name']}: scored on other frames or folds than "
                                 f"{rows[0]['name']}")
    stats = [("mean", statistics.mean)] + ([("sd", statistics.stdev)] if len(rows) > 1 else [])
    out = []
    for label, stat in stats:
        classes = {c: {d: {"ap_r40": stat([_ap(r, c, d) for r in rows])} for d in DIFFICULTIES}
                   for c in CLASSES}
        folds = [{"train_wall_s": stat([r["folds"][k]["train_wall_s"] for r in rows])}
                 for k in range(len(rows[0]["folds"]))]
        out.append({"name": f"{name}: {label} of {len(rows)}", "counts": counts,
                    "folds": folds, "kitti": {"classes": classes}})
    return out


def read_cv_files(paths: Sequence[str | Path]) -> list[dict]:
    """Saved ``cv.json`` files (or folders holding one), in order."""
    rows = []
    for path in map(Path, paths):
        path = path / "cv.json" if path.is_dir() else path
        if not path.exists():
            raise RoadsightError(f"{path}: no cv.json (run `roadsight detect cv` first)")
        try:
            rows.append(json.loads(path.read_text()))
        except json.JSONDecodeError as err:
            raise RoadsightError(f"{path}:{err.lineno}: not a cv.json ({err.msg})") from None
    return rows


def table_of_files(paths: Sequence[str | Path], summary: str | None = None) -> str:
    """:func:`markdown_table` of saved ``cv.json`` files (or folders holding one); with
    ``summary`` (a row name) followed by their :func:`seed_summary`."""
    rows = read_cv_files(paths)
    return markdown_table(rows + (seed_summary(rows, summary) if summary else []))
