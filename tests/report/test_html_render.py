"""The HTML report renders in a real browser: headless Chromium finds its tables and draws its
embedded images, and the page asks for nothing outside itself.

Why a browser and not just an HTML parser: the report is read by people in a browser, so what
matters is what Chromium builds from it (implicit ``<tbody>``, decoded data URIs, escaped
text), not what our string templates look like.
"""

from __future__ import annotations

import base64
import io
import os
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from roadsight.report.html import Report

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
# Flags that keep a headless run quiet, offline and independent of the user's profile.
HEADLESS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--no-first-run",
            "--hide-scrollbars", "--force-device-scale-factor=1")
WINDOW = (1200, 900)
# Solid swatches: a rendered image is found in the screenshot by its colour.
SWATCHES = {"red.png": (230, 20, 20), "blue.jpg": (20, 40, 230), "green.gif": (20, 200, 40)}
SWATCH_SIZE = (200, 100)


@pytest.fixture(scope="module")
def chromium(require) -> str:
    """Path of a Chromium-family browser (Debian package ``chromium``, see .ci/apt-packages.txt)."""
    found = next((path for name in BROWSERS if (path := shutil.which(name))), None)
    require(found is not None, "no headless Chromium found (apt-get install chromium)")
    return found


class RenderedDom(HTMLParser):
    """Tables (rows of cell texts), images (attributes) and every URL-bearing attribute."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[list[list[str]]] = []
        self.captions: list[str] = []
        self.images: list[dict[str, str]] = []
        self.urls: list[str] = []
        self.tags: set[str] = set()
        self._cell: list[str] | None = None
        self._in_caption = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.add(tag)
        values = {name: value or "" for name, value in attrs}
        self.urls += [values[name] for name in ("src", "href", "srcset", "data") if name in values]
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self._cell = []
        elif tag == "caption":
            self._in_caption = True
            self.captions.append("")
        elif tag == "img":
            self.images.append(values)

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1][-1].append("".join(self._cell))
            self._cell = None
        elif tag == "caption":
            self._in_caption = False

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)
        elif self._in_caption:
            self.captions[-1] += data


def _swatch(folder: Path, name: str, colour: tuple[int, int, int]) -> Path:
    path = folder / name
    image = Image.new("RGB", SWATCH_SIZE, colour)
    buffer = io.BytesIO()
    image.save(buffer, format={"png": "PNG", "jpg": "JPEG", "gif": "GIF"}[name.rsplit(".")[-1]])
    path.write_bytes(buffer.getvalue())
    return path


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Path]]:
    """A small report like the demo's: text, a results table, three embedded images."""
    folder = tmp_path_factory.mktemp("report")
    images = {name: _swatch(folder, name, colour) for name, colour in SWATCHES.items()}
    page = Report("roadsight test report")
    page.heading("Samples")
    for name, path in images.items():
        page.image(path, alt=f"swatch {name}")
    page.heading("Detection")
    page.text("AP|R40 on the synthetic validation split.", note=True)
    page.table(["class", "easy", "moderate", "hard"],
               [["Car", 91.234, 80.5, 70.0], ["Pedestrian", 60.0, 50.125, 40.0],
                ["<b>Cyclist</b> & co", 1, "n/a", 0.0]],
               caption="Table 3.2 (ours)")
    page.heading("Machine")
    page.table(["key", "value"], [["cpu cores", "2"]])
    out = folder / "report.html"
    page.write(out)
    return out, images


def _run(chromium: str, tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    # HOME inside tmp_path: the browser writes its caches there, not into the user's home.
    env = {**os.environ, "HOME": str(tmp_path)}
    done = subprocess.run([chromium, *HEADLESS, f"--user-data-dir={tmp_path / 'profile'}", *args],
                          capture_output=True, text=True, timeout=60, env=env, check=False)
    assert done.returncode == 0, f"chromium failed ({done.returncode}): {done.stderr[-2000:]}"
    return done


@pytest.fixture(scope="module")
def dom(chromium: str, report: tuple[Path, dict[str, Path]],
        tmp_path_factory: pytest.TempPathFactory) -> RenderedDom:
    """The DOM Chromium built from the report (``--dump-dom``), parsed."""
    parsed = RenderedDom()
    parsed.feed(_run(chromium, tmp_path_factory.mktemp("dom"), "--dump-dom",
                     report[0].as_uri()).stdout)
    return parsed


def test_rendered_dom_holds_the_tables_with_escaped_cells(dom: RenderedDom) -> None:
    assert dom.tables == [
        [["class", "easy", "moderate", "hard"], ["Car", "91.23", "80.50", "70.00"],
         ["Pedestrian", "60.00", "50.12", "40.00"], ["<b>Cyclist</b> & co", "1", "n/a", "0.00"]],
        [["key", "value"], ["cpu cores", "2"]],
    ]
    assert dom.captions == ["Table 3.2 (ours)"]
    assert "b" not in dom.tags, "a table cell's markup was interpreted instead of escaped"
    assert "tbody" in dom.tags, "the DOM is Chromium's, not the file's text"


def test_rendered_dom_embeds_every_image_and_loads_nothing_from_outside(
        dom: RenderedDom, report: tuple[Path, dict[str, Path]]) -> None:
    _, images = report
    assert [img["alt"] for img in dom.images] == [f"swatch {name}" for name in images]
    for img, (name, source) in zip(dom.images, images.items(), strict=True):
        kind = {"png": "image/png", "jpg": "image/jpeg", "gif": "image/gif"}[name.split(".")[1]]
        prefix = f"data:{kind};base64,"
        assert img["src"].startswith(prefix)
        assert base64.b64decode(img["src"][len(prefix):]) == source.read_bytes()
    assert dom.urls, "no URL attributes found at all: the parser saw no images"
    outside = [url for url in dom.urls if not url.startswith(("data:", "#"))]
    assert outside == [], "the report must be self-contained"
    assert not {"script", "link", "iframe"} & dom.tags


def test_screenshot_shows_the_embedded_images(
        chromium: str, report: tuple[Path, dict[str, Path]], tmp_path: Path) -> None:
    path, _ = report
    shot = tmp_path / "shot.png"
    _run(chromium, tmp_path, f"--screenshot={shot}", f"--window-size={WINDOW[0]},{WINDOW[1]}",
         path.as_uri())
    pixels = np.asarray(Image.open(shot).convert("RGB"), dtype=np.int16)
    assert pixels.shape[:2] == (WINDOW[1], WINDOW[0])
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 10, "the screenshot is blank"
    swatch_area = SWATCH_SIZE[0] * SWATCH_SIZE[1]
    for name, colour in SWATCHES.items():
        # JPEG and colour management move colours a little; 40 levels tells the swatches apart.
        close = (np.abs(pixels - np.array(colour)) <= 40).all(axis=2)
        assert close.sum() >= 0.9 * swatch_area, f"image {name} was not drawn"
