"""`g4splat bench ablation`: the paper's five rows by default, the inpainting rows with OpenCV."""

from __future__ import annotations

import argparse

import numpy as np
from g4splat_shared.camera import Camera, intrinsics_from_fov
from g4splat_shared.enums import InpainterBackend, Method

from g4splat.bench import ablation
from g4splat.generative import files
from g4splat.job import layout
from g4splat.methods.registry import INPAINTING_METHODS


def test_default_rows_are_the_papers_five():
    methods = ablation.parse_methods(ablation.DEFAULT_METHODS)
    assert methods == [Method.MATCHA, Method.GP, Method.PM, Method.PM_GP, Method.G4SPLAT]
    labels = [ablation.ROW_LABELS[m] for m in methods]
    assert labels == ["none (MAtCha)", "GP", "PM", "PM + GP", "PM + GP + PP"]
    assert {m for m in methods if m in INPAINTING_METHODS} == {Method.GP, Method.PM_GP, Method.G4SPLAT}


def test_inpainting_rows_default_to_opencv():
    parser = argparse.ArgumentParser()
    ablation.register(parser.add_subparsers())
    args = parser.parse_args(["ablation"])
    assert InpainterBackend(args.inpainter) is InpainterBackend.OPENCV
    assert args.methods == ablation.DEFAULT_METHODS


def test_generated_views_are_counted_over_finished_loops(tmp_path):
    assert ablation.generated_view_count(tmp_path) == 0
    cam = Camera(intrinsics_from_fov(4, 4, 60.0), 4, 4, np.eye(4))
    for loop, count in ((1, 2), (2, 1)):
        views = tuple(files.SelectedView(Camera(cam.K, 4, 4, np.eye(4), name=files.generated_name(loop, i)), "ellipse", 0.5)
                      for i in range(count))  # fmt: skip
        for view in views:
            for kind in ("render.png", "completed.png", "mask.png"):
                files.save_png(files.view_file(tmp_path, loop, view.name, kind), np.zeros((4, 4, 3), np.uint8))
            files.save_npy(files.view_file(tmp_path, loop, view.name, "depth.npy"), np.ones((4, 4)))
        files.save_inpaint_record(tmp_path, files.InpaintRecord(loop, "opencv", f"rq-{loop}", {"ellipse": 4}, views))
        layout.loop_checkpoint(tmp_path, loop).write_bytes(b"x")
        files.save_loop_record(tmp_path, loop, {"loop": loop})
    assert ablation.generated_view_count(tmp_path) == 3
