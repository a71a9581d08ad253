from __future__ import annotations

import pytest

from roadsight.core.atomic import atomic_open, atomic_write_text


def test_failed_write_leaves_old_file_and_no_temp(tmp_path):
    target = tmp_path / "out.txt"
    atomic_write_text(target, "old")
    with pytest.raises(RuntimeError), atomic_open(target) as handle:
        handle.write("half of the new")
        raise RuntimeError("crash mid-write")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_write_creates_parent_folders(tmp_path):
    target = tmp_path / "a" / "b" / "out.txt"
    atomic_write_text(target, "hello")
    assert target.read_text() == "hello"


def test_written_files_get_the_usual_mode_not_a_private_temp_mode(tmp_path):
    import os

    umask = os.umask(0o022)
    try:
        target = tmp_path / "report.html"
        atomic_write_text(target, "<html></html>")
        assert target.stat().st_mode & 0o777 == 0o644
    finally:
        os.umask(umask)
