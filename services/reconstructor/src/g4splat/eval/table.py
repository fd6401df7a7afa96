"""A plain-text table of a `metrics.json` document, for the terminal."""

from __future__ import annotations

from typing import Any

_MESH_ROWS = (
    ("accuracy_cm", "Accuracy (cm)", 3),
    ("completeness_cm", "Completeness (cm)", 3),
    ("chamfer_cm", "Chamfer (cm)", 3),
    ("precision_pct", "Precision (%)", 2),
    ("recall_pct", "Recall (%)", 2),
    ("fscore_pct", "F-score (%)", 2),
    ("normal_accuracy", "Normal accuracy", 4),
    ("normal_completeness", "Normal completeness", 4),
    ("normal_consistency", "Normal consistency", 4),
    ("normal_accuracy_near", "Normal accuracy near (< F thr.)", 4),
    ("normal_completeness_near", "Normal completeness near", 4),
    ("area_outside_room_pct", "Area outside the room (%)", 2),
)
_RENDER_ROWS = (("psnr_db", "PSNR (dB)", 3), ("ssim", "SSIM", 4), ("lpips_vgg", "LPIPS-VGG", 4))
_DEPTH_ROWS = (
    ("abs_rel", "AbsRel", 4),
    ("rmse_m", "RMSE (m)", 4),
    ("delta_1_25_pct", "delta<1.25 (%)", 2),
    ("valid_fraction", "Valid fraction", 4),
)
_ABSENT = "-"


def _cell(value: Any, digits: int) -> str:
    return _ABSENT if value is None else f"{value:.{digits}f}"


def _rows(title: str, header: list[str], body: list[list[str]]) -> list[str]:
    widths = [max(len(row[i]) for row in [header, *body]) for i in range(len(header))]
    lines = [title]
    for row in [header, *body]:
        cells = [row[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(row[1:], widths[1:], strict=True)]
        lines.append("  " + "  ".join(cells).rstrip())
    return lines


def format_table(doc: dict[str, Any]) -> str:
    """The metrics of `doc` (as written to metrics.json) as aligned text, absent ones as '-'."""
    lines: list[str] = []
    mesh = doc.get("mesh") or {}
    protocols = list(mesh)
    if any(mesh[p] is not None for p in protocols):
        threshold = doc["thresholds"]["fscore_cm"]
        body = [
            [label.replace(" (%)", f" @{threshold:g}cm (%)") if key.endswith("_pct") else label]
            + [_cell((mesh[p] or {}).get(key), digits) for p in protocols]
            for key, label, digits in _MESH_ROWS
        ]
        lines += _rows("mesh", ["metric", *protocols], body)
    for section, rows in (("rendering", _RENDER_ROWS), ("depth", _DEPTH_ROWS)):
        part = doc.get(section)
        if part is None:
            continue
        body = [[label, _cell(part["mean"].get(key), digits)] for key, label, digits in rows]
        lines += _rows(
            f"{section} (mean of {part['num_views']} test views)", ["metric", "mean"], body
        )
    absent = doc.get("absent") or {}
    if absent:
        lines.append("absent")
        lines += [f"  {key}: {reason}" for key, reason in absent.items()]
    return "\n".join(lines)
