"""Contact sheets: a grid of frames with their boxes, the quick way to look at a data set.

Works on the three layouts roadsight writes and reads: a KITTI object root (image_2 +
label_2), a KITTI tracking root (image_02/SSSS + label_02, boxes labelled with track ids) and a
Udacity recording (driving_log.csv; the centre image with its steering value drawn as a bar).
Boxes get one colour per class; DontCare regions are hatched, as they are regions, not objects.
With a folder of KITTI result files (an object root's detections, e.g. ``detect cv``'s
out-of-fold ``data/``), the detections at or above a score are drawn in their class colour with
their score, over the ground truth in thin white, so what was found, missed or invented shows
at a glance.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from roadsight.core.atomic import atomic_write_bytes
from roadsight.core.errors import RoadsightError

CLASS_COLOURS = {
    "Car": (255, 60, 60), "Van": (255, 150, 40), "Truck": (170, 90, 30),
    "Pedestrian": (60, 230, 60), "Person_sitting": (40, 220, 220), "Person": (40, 220, 220),
    "Cyclist": (80, 120, 255), "Tram": (255, 240, 40), "Misc": (190, 190, 190),
    "DontCare": (255, 255, 255),
}


def _hatch(draw: ImageDraw.ImageDraw, box, colour, step: int = 6) -> None:
    """Diagonal lines (x - y = c) clipped to ``box``, plus its outline."""
    x1, y1, x2, y2 = box
    draw.rectangle(box, outline=colour, width=1)
    for c in np.arange(x1 - y2, x2 - y1, step):
        # Points on x - y = c inside the box: y from max(y1, x1 - c) to min(y2, x2 - c).
        ya, yb = max(y1, x1 - c), min(y2, x2 - c)
        if ya < yb:
            draw.line([(c + ya, ya), (c + yb, yb)], fill=colour, width=1)


def _draw_boxes(image: Image.Image, types, boxes, scale: float, tags=None,
                colour: tuple[int, int, int] | None = None, width: int = 2) -> None:
    """Boxes in their class colour (or ``colour``), each tagged with its class (and ``tags``;
    no text with ``colour``, which is for the ground truth under detections)."""
    draw = ImageDraw.Draw(image)
    for i, (kind, b) in enumerate(zip(types, boxes, strict=True)):
        box = [float(v) * scale for v in b]
        ink = colour or CLASS_COLOURS.get(str(kind), (255, 0, 255))
        if kind == "DontCare":
            _hatch(draw, box, ink)
            continue
        draw.rectangle(box, outline=ink, width=width)
        if colour is None:
            label = str(kind) if tags is None else f"{kind} {tags[i]}"
            draw.text((box[0] + 2, max(box[1] - 11, 0)), label, fill=ink)


def _thumb(path: Path, width: int) -> tuple[Image.Image, float]:
    img = Image.open(path).convert("RGB")
    scale = width / img.width
    return img.resize((width, max(1, round(img.height * scale))), Image.BILINEAR), scale


def _object_tiles(root: Path, k: int, width: int, results: Path | None = None,
                  min_score: float = 0.5) -> list[Image.Image]:
    from roadsight.formats.kitti_object import KittiObjectRoot, read_labels, read_results

    kitti = KittiObjectRoot(root)
    ids = kitti.frame_ids()
    tiles = []
    for fid in _spread(ids, k):
        img, scale = _thumb(kitti.image_path(fid), width)
        labels = read_labels(kitti.label_path(fid)) if kitti.label_path(fid).exists() else None
        title = fid
        if results is None:
            if labels is not None:
                _draw_boxes(img, labels.type, labels.bbox, scale)
        else:
            path = results / f"{fid}.txt"
            if not path.is_file():
                raise RoadsightError(f"{path}: no result file for frame {fid} of {root}")
            if labels is not None:
                _draw_boxes(img, labels.type, labels.bbox, scale, colour=(255, 255, 255),
                            width=1)
            found = read_results(path)
            keep = found.score >= min_score
            _draw_boxes(img, found.type[keep], found.bbox[keep], scale,
                        tags=[f"{v:.2f}" for v in found.score[keep]])
            title = f"{fid}: {int(keep.sum())} detections >= {min_score:g}, labels white"
        ImageDraw.Draw(img).text((4, 4), title, fill=(255, 255, 0))
        tiles.append(img)
    return tiles


def _tracking_tiles(root: Path, k: int, width: int) -> list[Image.Image]:
    from roadsight.formats.kitti_tracking import KittiTrackingRoot, read_tracking_labels

    kitti = KittiTrackingRoot(root)
    picks = [(seq, f) for seq in kitti.sequences()
             for f in range(kitti.frame_count(seq) or 0)]
    tiles = []
    cache: dict[str, object] = {}
    for seq, f in _spread(picks, k):
        if seq not in cache:
            path = kitti.label_path(seq)
            cache[seq] = read_tracking_labels(path) if path.exists() else None
        img, scale = _thumb(kitti.image_path(seq, f), width)
        labels = cache[seq]
        if labels is not None:
            rows = labels.at_frame(f)
            _draw_boxes(img, rows.type, rows.bbox, scale, tags=rows.track_id.tolist())
        ImageDraw.Draw(img).text((4, 4), f"{seq}/{f:06d}", fill=(255, 255, 0))
        tiles.append(img)
    return tiles


def _steering_tiles(log_path: Path, k: int, width: int) -> list[Image.Image]:
    from roadsight.formats.udacity import read_driving_log

    log = read_driving_log(log_path)
    rows = log.rows()
    tiles = []
    for i in _spread(list(range(len(rows))), k):
        row = rows[i]
        img, _ = _thumb(Path(row.center), width)
        draw = ImageDraw.Draw(img)
        w, h = img.size
        # Steering as a bar from the centre of the bottom edge: full width = +-1.
        mid = w / 2
        end = mid + row.steering * (w / 2 - 4)
        draw.rectangle([min(mid, end), h - 10, max(mid, end), h - 4], fill=(255, 60, 60))
        draw.line([(mid, h - 14), (mid, h)], fill=(255, 255, 255), width=1)
        draw.text((4, 4), f"steer {row.steering:+.3f}  {row.speed:.1f} mph", fill=(255, 255, 0))
        tiles.append(img)
    return tiles


def _spread(items: list, k: int) -> list:
    """``k`` items evenly spread over the list (all of them if there are fewer)."""
    if len(items) <= k:
        return list(items)
    return [items[int(i)] for i in np.linspace(0, len(items) - 1, k).round()]


def dataset_kind(root: Path) -> str:
    """'object', 'tracking' or 'steering', from the folder layout."""
    if (root / "driving_log.csv").is_file():
        return "steering"
    for base in (root / "training", root):
        if (base / "image_02").is_dir() or (base / "label_02").is_dir():
            return "tracking"
        if (base / "image_2").is_dir():
            return "object"
    raise RoadsightError(f"{root}: neither a KITTI object root (image_2), a KITTI tracking root "
                         "(image_02) nor a Udacity recording (driving_log.csv)")


def contact_sheet(root: str | Path, out: str | Path, frames: int = 12,
                  columns: int | None = None, results: str | Path | None = None,
                  min_score: float = 0.5) -> Path:
    """Draw ``frames`` frames of the data set at ``root`` into one PNG (or JPEG, by the suffix)
    at ``out``; with ``results`` (a folder of KITTI result files, object roots only) the
    detections scoring at least ``min_score``, over the labels."""
    root = Path(root)
    results = None if results is None else Path(results)
    if frames < 1:
        raise RoadsightError(f"--frames must be at least 1, not {frames}")
    kind = dataset_kind(root)
    if results is not None and kind != "object":
        raise RoadsightError(f"{root}: --results draws KITTI object detections, but this is "
                             f"{kind} data")
    if kind == "steering":
        tiles = _steering_tiles(root / "driving_log.csv", frames, 320)
        columns = columns or 4
    elif kind == "tracking":
        tiles = _tracking_tiles(root, frames, 620)
        columns = columns or 2
    else:
        tiles = _object_tiles(root, frames, 620, results, min_score)
        columns = columns or 2
    if not tiles:
        raise RoadsightError(f"{root}: no frames to draw")
    tw = max(t.width for t in tiles)
    th = max(t.height for t in tiles)
    rows = (len(tiles) + columns - 1) // columns
    sheet = Image.new("RGB", (columns * tw + (columns - 1) * 4, rows * th + (rows - 1) * 4),
                      (30, 30, 30))
    for i, tile in enumerate(tiles):
        sheet.paste(tile, ((i % columns) * (tw + 4), (i // columns) * (th + 4)))
    buffer = io.BytesIO()
    # JPEG for sheets of photos meant for a page (a fifth of the PNG's bytes), else lossless.
    if Path(out).suffix.lower() in (".jpg", ".jpeg"):
        sheet.save(buffer, format="JPEG", quality=85)
    else:
        sheet.save(buffer, format="PNG")
    atomic_write_bytes(out, buffer.getvalue())
    return Path(out)
