"""An installed wheel carries the presets that `--config NAME` looks up."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import roadsight
from roadsight.detect import config as detect_config
from roadsight.video import config as video_config

REPO = Path(__file__).resolve().parents[2]


def test_preset_folders_live_inside_the_package() -> None:
    package = Path(roadsight.__file__).resolve().parent
    for folder in (detect_config.PRESET_DIR, video_config.PRESET_DIR):
        assert folder.is_relative_to(package) and any(folder.glob("*.yaml")), folder


def test_the_wheel_holds_every_preset(tmp_path) -> None:
    # Built from a clean copy: a stale *.egg-info in the tree would list files on its own.
    source = tmp_path / "source"
    shutil.copytree(REPO / "src", source / "src",
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, source / name)
    # --no-build-isolation: the dev extra's setuptools builds it offline.
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "--quiet", "--wheel-dir", str(tmp_path), str(source)], check=True,
                   cwd=tmp_path)
    (wheel,) = tmp_path.glob("roadsight-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    presets = sorted((REPO / "src").glob("roadsight/configs/*/*.yaml"))
    assert len(presets) >= 20
    missing = [p for p in presets if str(p.relative_to(REPO / "src")) not in names]
    assert not missing, missing
