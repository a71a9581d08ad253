"""KITTI tracking files: the real labels parse, bad rows fail with path:line, writes round-trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from roadsight.core.errors import FormatError
from roadsight.formats.kitti_tracking import (
    TRACKING_TYPES,
    KittiTrackingRoot,
    SeqmapEntry,
    TrackingLabels,
    read_seqmap,
    read_tracking_labels,
    read_tracking_results,
    write_seqmap,
    write_tracking_labels,
    write_tracking_results,
)

REAL_FRAMES = {"0000": 154, "0001": 447, "0002": 233, "0003": 144, "0004": 314}
GOOD = ("0 3 Car 1 2 -1.5 10.000000 20.5 110.25 80 1.5 1.6 3.9 1.0 1.7 20.0 -1.57")
DONT_CARE = ("0 -1 DontCare -1 -1 -10 5 5 30 30 -1000 -1000 -1000 -10 -1 -1 -1")


def _write(tmp_path: Path, *rows: str) -> Path:
    path = tmp_path / "0000.txt"
    path.write_text("".join(r + "\n" for r in rows))
    return path


def _error(path: Path, **kwargs) -> FormatError:
    with pytest.raises(FormatError) as caught:
        read_tracking_labels(path, **kwargs)
    return caught.value


def test_real_label_files_parse_with_their_sequence_lengths(shared_data: Path) -> None:
    root = KittiTrackingRoot(shared_data / "kitti_tracking")
    assert root.sequences() == sorted(REAL_FRAMES)
    for seq, n_frames in REAL_FRAMES.items():
        labels = read_tracking_labels(root.label_path(seq), n_frames=n_frames)
        assert labels.frame.max() == n_frames - 1
        cares = labels.type != "DontCare"
        assert (labels.track_id[cares] >= 0).all() and (labels.track_id[~cares] == -1).all()
        assert set(np.unique(labels.truncated[cares])) <= {0, 1, 2}
    first = read_tracking_labels(root.label_path("0000"))
    assert len(first) == 1089
    assert first.type[2] == "Van" and first.track_id[2] == 0
    np.testing.assert_allclose(first.bbox[2], [296.744956, 161.752147, 455.226042, 292.372804])


def test_real_file_rewrites_to_identical_text(shared_data: Path, tmp_path: Path) -> None:
    source = shared_data / "kitti_tracking/training/label_02/0003.txt"
    labels = read_tracking_labels(source)
    write_tracking_labels(tmp_path / "0003.txt", labels)
    again = read_tracking_labels(tmp_path / "0003.txt")
    _assert_equal(labels, again)
    # Six-decimal values are written back exactly as KITTI prints them.
    assert (tmp_path / "0003.txt").read_text().split()[:17] == source.read_text().split()[:17]


def _with(index: int, token: str) -> str:
    """GOOD with field ``index`` replaced."""
    tokens = GOOD.split()
    tokens[index] = token
    return " ".join(tokens)


@pytest.mark.parametrize(("row", "why"), [
    (GOOD + " 0.9", "expected 17 fields"),
    (_with(0, "x"), "frame must be an integer"),
    (_with(6, "ten"), "x1 must be a number"),
    (_with(5, "nan"), "alpha must be finite"),
    (_with(0, "-1"), "frame must be >= 0"),
    (_with(0, "99999999999"), "frame out of range"),
    (_with(2, "Person_sitting"), "spells it 'Person'"),
    (_with(2, "car"), "unknown type 'car'"),
    (_with(3, "3"), "truncated must be 0, 1 or 2"),
    (_with(3, "0.5"), "must be an integer"),
    (_with(3, "-1"), "truncated must be 0, 1 or 2"),
    (_with(4, "4"), "occluded must be 0..3"),
    (_with(1, "-2"), "track_id must be >= -1"),
    ("0 4 DontCare -1 -1 -10 5 5 30 30 -1000 -1000 -1000 -10 -1 -1 -1", "DontCare rows must have"),
    (_with(6, "200"), "x2 < x1"),
])
def test_bad_row_is_reported_with_its_line(tmp_path: Path, row: str, why: str) -> None:
    error = _error(_write(tmp_path, DONT_CARE, row))
    assert error.line == 2
    assert why in str(error)
    assert str(error).startswith(f"{tmp_path / '0000.txt'}:2: ")


def test_duplicate_identity_in_a_frame_is_rejected_but_dontcare_may_repeat(tmp_path: Path) -> None:
    assert len(read_tracking_labels(_write(tmp_path, DONT_CARE, DONT_CARE, GOOD))) == 3
    error = _error(_write(tmp_path, GOOD, DONT_CARE, GOOD))
    assert error.line == 3 and "track 3 appears twice in frame 0 (first on line 1)" in error.why
    same_id_next_frame = "1" + GOOD[1:]
    assert len(read_tracking_labels(_write(tmp_path, GOOD, same_id_next_frame))) == 2


def test_frames_past_the_sequence_length_are_rejected(tmp_path: Path) -> None:
    path = _write(tmp_path, "5" + GOOD[1:])
    assert len(read_tracking_labels(path, n_frames=6)) == 1
    error = _error(path, n_frames=5)
    assert "past the sequence length (5 frames)" in error.why


def test_results_need_the_score_and_accept_identity_less_detections(tmp_path: Path) -> None:
    path = tmp_path / "r.txt"
    path.write_text("0 -1 Car 0 0 -1.5 10 20 110 80 1.5 1.6 3.9 1.0 1.7 20.0 -1.57 0.75\n"
                    "0 -1 Car 0 0 -1.5 12 20 110 80 1.5 1.6 3.9 1.0 1.7 20.0 -1.57 0.5\n")
    results = read_tracking_results(path)
    np.testing.assert_array_equal(results.score, [0.75, 0.5])
    np.testing.assert_array_equal(results.track_id, [-1, -1])
    with pytest.raises(FormatError, match="expected 18 fields"):
        read_tracking_results(_write(tmp_path, GOOD))
    with pytest.raises(FormatError, match="expected 17 fields"):
        read_tracking_labels(path)


def test_missing_binary_or_unreadable_file_is_a_format_error(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="no such file"):
        read_tracking_labels(tmp_path / "nope.txt")
    (tmp_path / "bin.txt").write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(FormatError, match="not UTF-8 text"):
        read_tracking_labels(tmp_path / "bin.txt")
    # A folder passed where a label file belongs: an OSError other than "not found".
    with pytest.raises(FormatError, match="cannot read"):
        read_tracking_labels(tmp_path)


def test_empty_file_is_an_empty_sequence(tmp_path: Path) -> None:
    labels = read_tracking_labels(_write(tmp_path))
    assert len(labels) == 0 and labels.bbox.shape == (0, 4) and labels.score is None
    assert read_tracking_results(_write(tmp_path)).score.shape == (0,)


def test_writer_refuses_what_the_reader_would_refuse(tmp_path: Path) -> None:
    labels = read_tracking_labels(_write(tmp_path, GOOD))
    bad = TrackingLabels(**{**labels.__dict__, "type": np.asarray(["Person_sitting"], "<U14")})
    with pytest.raises(FormatError, match="spells it 'Person'"):
        write_tracking_labels(tmp_path / "out.txt", bad)
    assert not (tmp_path / "out.txt").exists()
    with pytest.raises(ValueError, match="score"):
        write_tracking_results(tmp_path / "out.txt", labels)


def test_seqmap_round_trip_and_validation(tmp_path: Path) -> None:
    entries = [SeqmapEntry("0000", 0, 154), SeqmapEntry("0003", 0, 144)]
    write_seqmap(tmp_path / "map", entries)
    assert (tmp_path / "map").read_text().splitlines()[0] == "0000 empty 000000 000154"
    assert read_seqmap(tmp_path / "map") == entries
    assert read_seqmap(tmp_path / "map")[1].n_frames == 144
    (tmp_path / "bad").write_text("0000 empty 000000 000154\n0000 empty 000000 000154\n")
    with pytest.raises(FormatError, match="listed twice"):
        read_seqmap(tmp_path / "bad")
    (tmp_path / "bad").write_text("0000 empty 000000\n")
    with pytest.raises(FormatError, match=r"bad:1: expected"):
        read_seqmap(tmp_path / "bad")


def test_root_accepts_the_folder_or_its_training_child(tmp_path: Path) -> None:
    (tmp_path / "training/label_02").mkdir(parents=True)
    (tmp_path / "training/image_02/0002").mkdir(parents=True)
    (tmp_path / "training/label_02/0002.txt").write_text("")
    for n in range(3):
        (tmp_path / f"training/image_02/0002/{n:06d}.png").write_bytes(b"")
    for given_root in (tmp_path, tmp_path / "training"):
        root = KittiTrackingRoot(given_root)
        assert root.sequences() == ["0002"]
        assert root.frame_count("0002") == 3 and root.frame_count("0009") is None
        assert root.image_path("0002", 7) == tmp_path / "training/image_02/0002/000007.png"
        assert root.seqmap_path("val") == tmp_path / "training/evaluate_tracking.seqmap.val"


# ---------------------------------------------------------------------------- properties

_finite = st.floats(-1e6, 1e6, allow_nan=False, width=64)


@st.composite
def tracking_labels(draw, with_score: bool) -> TrackingLabels:
    n = draw(st.integers(0, 12))
    rows = []
    used: set[tuple[int, int]] = set()
    for _ in range(n):
        kind = draw(st.sampled_from(TRACKING_TYPES))
        frame = draw(st.integers(0, 50))
        if kind == "DontCare":
            track_id, trunc, occ = -1, -1, -1
        else:
            track_id = draw(st.integers(-1 if with_score else 0, 40))
            if track_id >= 0 and (frame, track_id) in used:
                continue
            used.add((frame, track_id))
            trunc, occ = draw(st.integers(0, 2)), draw(st.integers(0, 3))
        x1, y1 = draw(_finite), draw(_finite)
        w, h = draw(st.floats(0, 1e3)), draw(st.floats(0, 1e3))
        rest = draw(st.lists(_finite, min_size=8, max_size=8))
        rows.append((frame, track_id, kind, trunc, occ, x1, y1, x1 + w, y1 + h, rest,
                     draw(_finite)))
    if not rows:
        return TrackingLabels.empty(with_score)
    col = list(zip(*rows, strict=True))
    rest = np.asarray(col[9], np.float64).reshape(-1, 8)
    return TrackingLabels(
        frame=np.asarray(col[0], np.int64), track_id=np.asarray(col[1], np.int64),
        type=np.asarray(col[2], "<U14"), truncated=np.asarray(col[3], np.int64),
        occluded=np.asarray(col[4], np.int64), alpha=rest[:, 0],
        bbox=np.stack([col[5], col[6], col[7], col[8]], axis=1).astype(np.float64),
        dimensions=rest[:, 1:4], location=rest[:, 4:7], rotation_y=rest[:, 7],
        score=np.asarray(col[10], np.float64) if with_score else None,
    )


def _assert_equal(a: TrackingLabels, b: TrackingLabels) -> None:
    for name in a.__dataclass_fields__:
        left, right = getattr(a, name), getattr(b, name)
        if left is None or right is None:
            assert left is None and right is None, name
        else:
            np.testing.assert_array_equal(left, right, err_msg=name)
            assert left.dtype == right.dtype, name


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(labels=tracking_labels(with_score=False))
def test_labels_round_trip_exactly(tmp_path: Path, labels: TrackingLabels) -> None:
    write_tracking_labels(tmp_path / "l.txt", labels)
    _assert_equal(labels, read_tracking_labels(tmp_path / "l.txt"))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(labels=tracking_labels(with_score=True))
def test_results_round_trip_exactly(tmp_path: Path, labels: TrackingLabels) -> None:
    write_tracking_results(tmp_path / "r.txt", labels)
    _assert_equal(labels, read_tracking_results(tmp_path / "r.txt"))


_tokens = st.one_of(
    st.sampled_from(["0", "-1", "3", "1e3", "nan", "inf", "Car", "Person", "Person_sitting",
                     "DontCare", "2", "-0", "1.5", "99999999999999999999", "", "\t"]),
    st.text(max_size=6),
)


@st.composite
def mangled_text(draw) -> str:
    base = [GOOD.split(), DONT_CARE.split(), (GOOD + " 0.5").split()]
    lines = []
    for _ in range(draw(st.integers(0, 5))):
        tokens = list(draw(st.sampled_from(base)))
        for _ in range(draw(st.integers(0, 3))):
            action = draw(st.integers(0, 2))
            position = draw(st.integers(0, len(tokens)))
            if action == 0 and tokens:
                tokens[min(position, len(tokens) - 1)] = draw(_tokens)
            elif action == 1:
                tokens.insert(position, draw(_tokens))
            elif tokens:
                del tokens[min(position, len(tokens) - 1)]
        lines.append(" ".join(tokens))
    return "\n".join(lines)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(text=mangled_text(), n_frames=st.one_of(st.none(), st.integers(0, 3)))
def test_mangled_files_fail_only_with_format_error(tmp_path: Path, text: str,
                                                   n_frames: int | None) -> None:
    path = tmp_path / "f.txt"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    for reader in (read_tracking_labels, read_tracking_results):
        try:
            reader(path, n_frames=n_frames)
        except FormatError as error:
            assert error.path == str(path)
