"""The job folder's layout: every path a stage publishes and every path a later stage reads.

A stage asks this module where another stage's output lives, never that stage's package, so
that stages depend on the layout (below them) and not on each other. Paths are relative to the
job folder (`OUT`) unless a function takes `out_dir`.

    OUT/
      manifest.json  mesh.ply  mesh.glb  mesh.obj  splats.ply  splats_3dgs.ply
      cameras/  planes.json  renders/test/<stem>.png  depth/test/<stem>.npy
      renders/mesh_preview.png  metrics.json  report.html         (the published contract)
      work/
        done/<stage>.json            the runner's done marker of each finished stage
        <stage>/                     a stage's private working folder (`stage_dir`)
        ingest/scene/                the ingested scene folder (contract layout)
        poses/scene/                 the posed scene; poses/views.json, poses/scene_frame.json
        points/points3D.ply          the sparse points
        depth_init/                  initial depth per training view (depth_init.json index)
        charts/                      aligned charts (charts.json index), history.json
        planes/                      plane-aware depth per view (planes_index.json),
                                     global_planes.json (membership)
        train/surfels.pt             the trained surfels; train/history.json
        loop{k}/                     one generative loop (see `g4splat.generative.files`):
                                     inpaint.json, views/, loop.json, surfels.pt,
                                     planes_before/ (work/planes as the loop found it)
"""

from __future__ import annotations

from pathlib import Path

WORK_DIR = Path("work")

MANIFEST_FILE = "manifest.json"
METRICS_FILE = "metrics.json"
REPORT_FILE = "report.html"
PLANES_JSON = "planes.json"
SPLATS_FILE = "splats.ply"
SPLATS_3DGS_FILE = "splats_3dgs.ply"
CAMERAS_DIR = "cameras"
TEST_RENDERS_DIR = "renders/test"
TEST_DEPTH_DIR = "depth/test"
MESH_PREVIEW_FILE = "renders/mesh_preview.png"

INGESTED_SCENE_DIR = WORK_DIR / "ingest" / "scene"
POSED_SCENE_DIR = WORK_DIR / "poses" / "scene"
VIEWS_FILE = WORK_DIR / "poses" / "views.json"
SCENE_FRAME_FILE = WORK_DIR / "poses" / "scene_frame.json"
POINTS_FILE = WORK_DIR / "points" / "points3D.ply"
DEPTH_INIT_DIR = WORK_DIR / "depth_init"
CHARTS_DIR = WORK_DIR / "charts"
PLANES_DIR = WORK_DIR / "planes"
PLANES_INDEX_FILE = "planes_index.json"
PLANES_MEMBERSHIP_FILE = "global_planes.json"
TRAIN_CHECKPOINT_FILE = WORK_DIR / "train" / "surfels.pt"
TRAIN_HISTORY_FILE = WORK_DIR / "train" / "history.json"
# The training state while the stage runs (g4splat.train.snapshot); removed once it finishes.
TRAIN_SNAPSHOT_FILE = WORK_DIR / "train" / "snapshot.pt"
LOOP_CHECKPOINT = "surfels.pt"
LOOP_RECORD = "loop.json"


def stage_dir(out_dir: Path, name: str) -> Path:
    """A stage's private working folder `work/<name>/` (not created)."""
    return Path(out_dir) / WORK_DIR / name


def done_marker(out_dir: Path, stage_name: str) -> Path:
    """The runner's marker of a finished stage: `work/done/<stage>.json`."""
    return Path(out_dir) / WORK_DIR / "done" / f"{stage_name}.json"


def ingested_scene_dir(out_dir: Path, scene_dir: Path) -> Path:
    """The scene the poses stage reads: the ingested one once ingest ran, else `scene_dir`
    (a scene folder handed to the later stages directly, as stage tests do)."""
    published = Path(out_dir) / INGESTED_SCENE_DIR
    return published if published.is_dir() else scene_dir


def planes_published(out_dir: Path) -> bool:
    """Whether the planes stage published its plane-aware depth (its index is written last)."""
    return (Path(out_dir) / PLANES_DIR / PLANES_INDEX_FILE).is_file()


def loop_dir(out_dir: Path, loop: int) -> Path:
    """`work/loop{k}/`, the folder of generative loop `loop` (1-based)."""
    return Path(out_dir) / WORK_DIR / f"loop{loop}"


def loop_snapshot(out_dir: Path, loop: int) -> Path:
    """Loop `loop`'s training state while it trains (g4splat.train.snapshot)."""
    return loop_dir(out_dir, loop) / "snapshot.pt"


def loop_planes_before(out_dir: Path, loop: int) -> Path:
    """`work/planes/` as loop `loop` first found it (g4splat.generative.planes_before)."""
    return loop_dir(out_dir, loop) / "planes_before"


def loop_checkpoint(out_dir: Path, loop: int) -> Path:
    """The surfels after loop `loop` (1-based)."""
    return loop_dir(out_dir, loop) / LOOP_CHECKPOINT


def finished_loops(out_dir: Path) -> list[int]:
    """The loops, in order, that saved their surfels and record."""
    found = []
    for folder in (Path(out_dir) / WORK_DIR).glob("loop*"):
        suffix = folder.name.removeprefix("loop")
        if suffix.isdigit() and (folder / LOOP_CHECKPOINT).exists() and (folder / LOOP_RECORD).exists():
            found.append(int(suffix))
    return sorted(found)


def current_surfels_path(out_dir: Path) -> Path:
    """The newest surfels of a job: the last finished generative loop's, else the train stage's."""
    loops = finished_loops(out_dir)
    return loop_checkpoint(out_dir, loops[-1]) if loops else Path(out_dir) / TRAIN_CHECKPOINT_FILE
