from __future__ import annotations

import json
import subprocess
import sys

from PIL import Image

from g4splat.cli import main


def test_synth_refuses_a_non_empty_out(tmp_path, capsys):
    (tmp_path / "keep.txt").write_text("mine")
    assert main(["scene", "synth", "--out", str(tmp_path), "--views", "20"]) == 2
    err = capsys.readouterr().err
    assert "not empty" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_synth_refuses_too_few_views(tmp_path, capsys):
    assert main(["scene", "synth", "--out", str(tmp_path / "s"), "--views", "12"]) == 2
    assert "views" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_synth_refuses_a_negative_seed(tmp_path, capsys):
    assert main(["scene", "synth", "--out", str(tmp_path / "s"), "--seed", "-3"]) == 2
    assert "seed" in capsys.readouterr().err


def test_sheet_and_its_view_selection(tmp_path, capsys):
    root = tmp_path / "scene"
    argv = ["scene", "synth", "--out", str(root), "--seed", "4", "--kind", "bedroom"]
    assert main(argv + ["--views", "20", "--width", "64", "--height", "48"]) == 0
    summary = capsys.readouterr().out.strip()
    assert summary.startswith(f"wrote {root}: bedroom room, seed 4, 20 views 64x48")

    assert main(["scene", "sheet", str(root)]) == 0
    default = root / "contact_sheet.png"
    assert capsys.readouterr().out.strip() == str(default)
    all_views = Image.open(default)
    out = tmp_path / "train.png"
    assert main(["scene", "sheet", str(root), "--out", str(out), "--views", "train"]) == 0
    train = Image.open(out)
    assert train.height < all_views.height
    assert train.width < all_views.width, "5 training views fill fewer columns than 20 views"
    assert main(["scene", "sheet", str(tmp_path / "missing")]) == 2


def test_bench_scenes_prints_json(capsys):
    argv = ["bench", "scenes", "--kinds", "office", "--seed", "2", "--views", "20"]
    assert main(argv + ["--width", "48", "--height", "36"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["benchmark"] == "scenes"
    (result,) = doc["results"]
    assert result["kind"] == "office" and result["views"] == 20
    assert result["total_s"] >= result["render_and_write_s"] > 0
    assert result["cpu_s"] > 0
    assert main(["bench", "scenes", "--kinds", "kitchen"]) == 2


def test_scene_command_imports_no_heavy_module():
    code = (
        "import sys\n"
        "import g4splat.commands.scene, g4splat.bench.scenes\n"
        "print(sorted(m for m in ('open3d', 'torch', 'cv2') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
