"""`g4splat bench ablation`: argument parsing, plane counts and the printed table."""

from __future__ import annotations

import json

import pytest
from g4splat_shared.enums import Method

from g4splat.bench.ablation import format_table, parse_methods, plane_count
from g4splat.cli import main
from g4splat.core.errors import UserError


def test_parse_methods():
    assert parse_methods("2dgs, matcha,pm") == [Method.TWO_DGS, Method.MATCHA, Method.PM]
    with pytest.raises(UserError, match="unknown method"):
        parse_methods("2dgs,nerf")
    with pytest.raises(UserError, match="no method"):
        parse_methods(" , ")


def test_plane_count(tmp_path):
    assert plane_count(tmp_path) is None
    (tmp_path / "planes.json").write_text(json.dumps({"planes": [{"id": 0}, {"id": 3}]}))
    assert plane_count(tmp_path) == 2


def test_table_has_a_row_per_method_and_dashes_for_missing_figures():
    table = format_table(
        [("2DGS (no prior)", {"samples.chamfer_cm": 14.6, "psnr_db": 17.0, "planes": None}),
         ("PM", {"samples.chamfer_cm": 8.7, "psnr_db": 18.25, "planes": 23.0})]
    )  # fmt: skip
    lines = table.splitlines()
    assert lines[0].split()[:3] == ["method", "CD", "cm"] and len(lines) == 4
    assert lines[2].startswith("2DGS (no prior)") and "14.60" in lines[2] and "-" in lines[2].split()[-1]
    assert lines[3].startswith("PM") and "8.70" in lines[3] and "18.25" in lines[3] and " 23" in lines[3]


def test_unknown_method_is_a_one_line_error(capsys, tmp_path):
    assert main(["bench", "ablation", "--methods", "2dgs,nerf", "--work", str(tmp_path)]) == 2
    assert "unknown method 'nerf'" in capsys.readouterr().err
