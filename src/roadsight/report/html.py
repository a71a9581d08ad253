"""A self-contained HTML report: tables, text and images embedded as data URIs.

Self-contained on purpose: the report is mailed around and opened on machines without the
run folder or a network, so it references nothing outside itself.
"""

from __future__ import annotations

import base64
import html
import platform
import sys
from dataclasses import dataclass, field
from pathlib import Path

from roadsight.core.atomic import atomic_write_text

_STYLE = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;color:#222}
h1{border-bottom:2px solid #444}h2{margin-top:2em;border-bottom:1px solid #bbb}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:4px 10px;
text-align:right}th{background:#f0f0f0}td:first-child,th:first-child{text-align:left}
p.note{color:#555;font-size:90%}img{max-width:100%;border:1px solid #ddd;margin:.5em 0}
"""


@dataclass
class Report:
    """Sections appended in order; ``write`` renders them into one HTML file."""

    title: str
    parts: list[str] = field(default_factory=list)

    def heading(self, text: str) -> None:
        self.parts.append(f"<h2>{html.escape(text)}</h2>")

    def text(self, text: str, note: bool = False) -> None:
        cls = ' class="note"' if note else ""
        self.parts.append(f"<p{cls}>{html.escape(text)}</p>")

    def table(self, header: list[str], rows: list[list[object]], caption: str = "") -> None:
        def cell(value: object, tag: str) -> str:
            shown = f"{value:.2f}" if isinstance(value, float) else str(value)
            return f"<{tag}>{html.escape(shown)}</{tag}>"

        head = "".join(cell(h, "th") for h in header)
        body = "".join("<tr>" + "".join(cell(v, "td") for v in row) + "</tr>" for row in rows)
        cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
        self.parts.append(f"<table>{cap}<tr>{head}</tr>{body}</table>")

    def image(self, path: str | Path, alt: str) -> None:
        path = Path(path)
        kind = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
                ".gif": "image/gif"}.get(path.suffix.lower(), "application/octet-stream")
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        self.parts.append(f'<img alt="{html.escape(alt)}" src="data:{kind};base64,{data}">')

    def render(self) -> str:
        body = "\n".join(self.parts)
        return (f"<!doctype html><html><head><meta charset='utf-8'><title>"
                f"{html.escape(self.title)}</title><style>{_STYLE}</style></head><body>"
                f"<h1>{html.escape(self.title)}</h1>\n{body}\n</body></html>\n")

    def write(self, path: str | Path) -> None:
        atomic_write_text(path, self.render())


def machine_description() -> list[list[str]]:
    """Rows describing where a run happened (for reports and benchmarks)."""
    import os

    rows = [["python", sys.version.split()[0]], ["platform", platform.platform()],
            ["processor", platform.processor() or platform.machine()],
            ["cpu cores", str(os.cpu_count())]]
    for name in ("numpy", "torch", "torchvision"):
        module = sys.modules.get(name)
        if module is not None:
            rows.append([name, getattr(module, "__version__", "?")])
    return rows
