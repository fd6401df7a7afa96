"""`OUT/report.html`: the generative loops at a glance.

One section per finished loop: its record (candidates, request id, inpainter, depth source,
training figures, timings) and a grid with one row per generated view: render | mask |
completion | trained colours, with the view's unseen share. The pictures are PNG thumbnails in
`OUT/report/loop{k}/`, referenced by relative path, so the folder can be copied as a whole.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_text
from PIL import Image

from g4splat.generative import files
from g4splat.job import layout
from g4splat.job.layout import MANIFEST_FILE, REPORT_FILE

REPORT_DIR = "report"
THUMBNAIL_SIZE = 192
"""Longer side of a thumbnail, pixels."""
COLUMNS = (("render", "render.png"), ("mask", "mask.png"), ("completion", "completed.png"), ("trained on", "image.png"))


def thumbnail(image: np.ndarray, size: int = THUMBNAIL_SIZE) -> np.ndarray:
    """`image` ([H, W, 3] or [H, W]) shrunk so that its longer side is at most `size`."""
    h, w = image.shape[:2]
    scale = min(1.0, size / max(h, w))
    if scale == 1.0:
        return image
    picture = Image.fromarray(image).resize((max(1, round(w * scale)), max(1, round(h * scale))), Image.BILINEAR)
    return np.asarray(picture)


def _figures(doc: dict[str, Any]) -> str:
    inpaint = doc["inpaint"]
    rows = {
        "inpainter": inpaint["backend"],
        "request id": inpaint["request_id"] or "(no request)",
        "candidates": ", ".join(f"{n} {origin}" for origin, n in inpaint["candidates"].items()),
        "generated views": len(inpaint["views"]),
        "training-view depth": ", ".join(f"{kind} ({n})" for kind, n in doc["depth_sources"].items()),
        "generated views trained on": doc["generated_views_trained"],
        "plane-supervised generated views": doc["plane_supervised_views"],
        "colour consistency": "yes" if doc["colour_consistency"] else "no",
        **{f"training {key}": value for key, value in doc["training"].items()},
        **{f"seconds: {key}": f"{value:.2f}" for key, value in {**inpaint["seconds"], **doc["seconds"]}.items()},
    }
    cells = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows.items())
    return f"<table class='figures'>{cells}</table>"


def _grid(out_dir: Path, loop: int, doc: dict[str, Any]) -> str:
    folder = Path(out_dir) / REPORT_DIR / f"loop{loop}"
    head = "".join(f"<th>{html.escape(label)}</th>" for label, _ in COLUMNS)
    lines = [f"<table class='grid'><tr><th>view</th>{head}</tr>"]
    for view in doc["inpaint"]["views"]:
        name = view["camera"]["name"]
        stem = Path(name).stem
        cells = []
        for label, kind in COLUMNS:
            source = files.view_file(out_dir, loop, name, kind)
            if not source.exists():
                cells.append("<td>-</td>")
                continue
            target = folder / f"{stem}.{kind}"
            files.save_png(target, thumbnail(files.read_png(source)))
            rel = target.relative_to(out_dir).as_posix()
            cells.append(f"<td><img src='{html.escape(rel)}' alt='{html.escape(f'{name} {label}')}'></td>")
        caption = f"{name}<br>{view['origin']}, unseen {100 * view['invisible_fraction']:.1f}%"
        lines.append(f"<tr><td>{caption}</td>{''.join(cells)}</tr>")
    lines.append("</table>")
    return "\n".join(lines)


def write_report(out_dir: Path) -> Path:
    """Write `OUT/report.html` (and its thumbnails) for every finished loop; returns its path."""
    out_dir = Path(out_dir)
    sections = []
    for loop in layout.finished_loops(out_dir):
        doc = files.load_loop_record(out_dir, loop)
        if doc is None:
            continue
        sections.append(f"<h2>Loop {loop}</h2>\n{_figures(doc)}\n{_grid(out_dir, loop, doc)}")
    manifest = out_dir / MANIFEST_FILE
    title = "G4Splat run"
    if manifest.exists():
        meta = json.loads(manifest.read_text())
        title = f"G4Splat run: {meta.get('method')} ({meta.get('preset')}), seed {meta.get('seed')}"
    body = "\n".join(sections) or "<p>No generative loop has finished.</p>"
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; margin: 2em; }}
table {{ border-collapse: collapse; margin-bottom: 1.5em; }}
th, td {{ border: 1px solid #ccc; padding: 4px 8px; text-align: left; vertical-align: top; }}
.grid img {{ display: block; image-rendering: pixelated; }}
</style></head>
<body><h1>{html.escape(title)}</h1>
{body}
</body></html>
"""
    return atomic_write_text(out_dir / REPORT_FILE, page)
