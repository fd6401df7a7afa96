"""Stage `loop{k}`: one round of G4Splat's generative loop (Ni et al., Sec. 3.3).

1. The training views' depth (plane-aware when the planes stage ran, else the charts', else
   the surfels' rendered median depth) gives the visibility grid (skipped with alpha masks).
2. Candidate cameras: one per large global plane (plane-aware, G4Splat), then the elliptical
   path; each is rendered from the current surfels and masked (visibility grid or alpha).
3. `select_views` keeps a few; one inpaint request completes them. The request id and the
   completions are kept under `work/loop{k}/` before anything else happens, so a resumed job
   never asks twice.
4. The new views get depth (rendered where seen, an aligned estimate elsewhere) and normals;
   with planes, every loop's generated views so far join the global planes and get
   plane-aware depth; their colours are made consistent across views.
5. The surfels train on the input views plus every generated view so far (RGB weight
   `generated_rgb_weight`), continuing from the last surfels (FINETUNE) or from the initial
   points (RETRAIN), and are saved to `work/loop{k}/surfels.pt`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json
from g4splat_shared.camera import Camera
from g4splat_shared.scene_io import read_rgb
from PIL import Image

from g4splat.generative import files
from g4splat.generative.config import CameraSource, GenerativeConfig, LoopTraining, MaskSource
from g4splat.generative.files import InpaintRecord, SelectedView
from g4splat.job import layout
from g4splat.job.context import JobContext
from g4splat.job.layout import TRAIN_CHECKPOINT_FILE, planes_published
from g4splat.poses.views import PosedViews, downscaled

if TYPE_CHECKING:
    from g4splat.generative.visibility_grid import VisibilityGrid
    from g4splat.job.inpaint import InpaintOutput
    from g4splat.planes.files import ViewPlaneDepth
    from g4splat.render.surfel_model import SurfelModel
    from g4splat.render.surfels import SurfelRender
    from g4splat.render.views import TrainView
    from g4splat.train.config import TrainConfig


class DepthSourceKind(str, Enum):
    """Where the training views' depth for the visibility grid came from."""

    PLANES = "plane-aware"
    CHARTS = "chart"
    RENDERED = "rendered median"


@dataclass(frozen=True)
class ReferenceViews:
    """The training photos with a depth map each, at the depth maps' size.

    Attributes:
        images: per view [H, W, 3] uint8; depths: [H, W] float32 z-depth, NaN = unknown;
        cameras: at [H, W]; sources: where each depth came from.
    """

    images: tuple[np.ndarray, ...]
    depths: tuple[np.ndarray, ...]
    cameras: tuple[Camera, ...]
    sources: tuple[DepthSourceKind, ...]

    def source_counts(self) -> dict[str, int]:
        """How many views took their depth from each source."""
        return {kind.value: self.sources.count(kind) for kind in DepthSourceKind if kind in self.sources}


@dataclass(frozen=True)
class GeneratedView:
    """A generated view ready for depth, planes and training.

    Attributes:
        loop: the loop that made it; camera: its camera (its name is the view's name);
        image: [H, W, 3] uint8 (completed, or after colour consistency); rendered_depth: [H, W]
        float32 (NaN where nothing was hit); seen: [H, W] bool; depth: [H, W] float32
        completed depth (NaN unknown).
    """

    loop: int
    camera: Camera
    image: np.ndarray
    rendered_depth: np.ndarray
    seen: np.ndarray
    depth: np.ndarray


def _uint8(rgb: np.ndarray) -> np.ndarray:
    return (np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def _nan_where_empty(depth: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(depth) & (depth > 0), depth, np.nan).astype(np.float32)


def _resized(image: np.ndarray, width: int, height: int) -> np.ndarray:
    if image.shape[:2] == (height, width):
        return image
    return np.asarray(Image.fromarray(image).resize((width, height), Image.BILINEAR))


def loop_train_config(train: TrainConfig, g: GenerativeConfig) -> TrainConfig:
    """The train section of one loop's training (`loop_iterations` >= 1 iterations).

    A finetune continues after the first training's densification window: it neither densifies
    nor resets opacities, which on surfels fitted by a short first training would prune them
    all (their opacities are below `opacity_cull` right after a reset). A retrain runs the
    whole schedule on the new surfels.
    """
    from g4splat.train.config import TrainConfig

    update: dict[str, Any] = {"iterations": g.loop_iterations}
    if g.loop_training is LoopTraining.FINETUNE:
        update |= {"densify_from": 0, "densify_until": 0}
    return TrainConfig.model_validate({**train.model_dump(), **update})


def surfels_before(out_dir: Path, loop: int) -> Path:
    """The checkpoint loop `loop` starts from: the previous loop's, else the train stage's."""
    for earlier in range(loop - 1, 0, -1):
        path = layout.loop_checkpoint(out_dir, earlier)
        if path.exists():
            return path
    return Path(out_dir) / TRAIN_CHECKPOINT_FILE


class GenerativeLoopStage:
    """Loop `index` (1-based) of the generative loop; its stage name is `loop{index}`."""

    def __init__(self, index: int) -> None:
        if index < 1:
            raise ValueError(f"loop index must be >= 1, got {index}")
        self.index = index
        self.name = f"loop{index}"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        from g4splat.generative.report import write_report
        from g4splat.render.checkpoint import load_checkpoint

        k = self.index
        g = ctx.config.generative
        seconds: dict[str, float] = {}
        start = time.perf_counter()
        model, _ = load_checkpoint(surfels_before(ctx.out_dir, k))
        references = self._references(ctx, model)
        counts = ", ".join(f"{kind} for {n}" for kind, n in references.source_counts().items())
        ctx.note(f"loop {k}: training-view depth: {counts}")
        record = files.load_inpaint_record(ctx.out_dir, k)
        if record is None:
            record = self._inpaint(ctx, model, references)
        else:
            ctx.note(f"loop {k}: completions of inpaint request {record.request_id or '(none)'} reused")
        seconds["inpaint_phase"] = time.perf_counter() - start
        ctx.report(0.4, f"{len(record.views)} views generated")

        phase = time.perf_counter()
        current = self._generated_views(ctx, record, references)
        earlier = [view for j in range(1, k) for view in self._earlier_views(ctx, j)]
        supervision: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        if planes_published(ctx.out_dir) and (current or earlier):
            planes = self._planes(ctx, [*earlier, *current])
            supervision = {name: (p.depth, p.normals) for name, p in planes.items()}
            # The training views' plane-aware depth was refreshed with the new planes.
            references = self._references(ctx, model)
        if g.colour_consistency and current:
            current = self._consistent(ctx, current, supervision, references)
        for view in current:
            files.save_png(files.view_file(ctx.out_dir, k, view.camera.name, "image.png"), view.image)
            files.save_npy(files.view_file(ctx.out_dir, k, view.camera.name, "completed_depth.npy"), view.depth)
        seconds["views_phase"] = time.perf_counter() - phase
        ctx.report(0.5, "training")

        phase = time.perf_counter()
        summary = self._train(ctx, model, [*earlier, *current], supervision)
        seconds["training"] = time.perf_counter() - phase
        seconds["total"] = time.perf_counter() - start

        doc = {
            "loop": k,
            "inpaint": record.to_json(),
            "depth_sources": references.source_counts(),
            "generated_views_trained": len(earlier) + len(current),
            "plane_supervised_views": len(supervision),
            "colour_consistency": bool(g.colour_consistency and current),
            "training": summary,
            "seconds": seconds,
        }
        files.save_loop_record(ctx.out_dir, k, doc)
        write_report(ctx.out_dir)
        return {
            "views": len(record.views),
            "candidates": record.candidates,
            "request_id": record.request_id,
            "inpainter": record.backend,
            "depth_sources": references.source_counts(),
            "generated_views_trained": doc["generated_views_trained"],
            **{f"train_{key}": value for key, value in summary.items()},
        }

    # ---- 1. training views' depth ------------------------------------------------------------

    def _references(self, ctx: JobContext, model: SurfelModel) -> ReferenceViews:
        """Each training view with the best depth it has: plane-aware, else its chart's, else
        the surfels' rendered median depth (the planes and charts stages may skip a view)."""
        from g4splat.charts.chart_set import ChartSet
        from g4splat.planes.files import load_plane_depths

        planes = load_plane_depths(ctx.out_dir) if planes_published(ctx.out_dir) else {}
        charts = {c.name: c for c in ChartSet.load(ctx.out_dir).charts} if ChartSet.exists(ctx.out_dir) else {}
        images, depths, cameras, sources = [], [], [], []
        for view in PosedViews.load(ctx.out_dir).train:
            if view.name in planes:
                depth = planes[view.name].depth
                camera = view.camera.resized(depth.shape[1], depth.shape[0])
                sources.append(DepthSourceKind.PLANES)
            elif view.name in charts:
                depth, camera = charts[view.name].depth, charts[view.name].camera
                sources.append(DepthSourceKind.CHARTS)
            else:
                camera = downscaled(view.camera, ctx.config.train.downscale)
                depth = self._render(ctx, model, camera).depth_median
                sources.append(DepthSourceKind.RENDERED)
            cameras.append(camera)
            depths.append(_nan_where_empty(depth))
            images.append(_resized(read_rgb(view.image_path), camera.width, camera.height))
        return ReferenceViews(tuple(images), tuple(depths), tuple(cameras), tuple(sources))

    def _render(self, ctx: JobContext, model: SurfelModel, camera: Camera) -> SurfelRender:
        from g4splat.render.backend_choice import resolve_raster
        from g4splat.render.surfels import render_surfels

        raster, notes = resolve_raster(ctx.config.raster)
        for text in notes:
            ctx.note(text)
        return render_surfels(
            model,
            camera,
            backend=raster.backend.value,
            raster=raster,
            background=ctx.config.train.background,
            device=ctx.config.device,
        )

    # ---- 2-3. candidates, masks, selection, inpainting ---------------------------------------

    def _inpaint(self, ctx: JobContext, model: SurfelModel, references: ReferenceViews) -> InpaintRecord:
        from g4splat.generative.novel_cameras import elliptical_cameras
        from g4splat.generative.view_selection import Candidate, invisible_fraction, select_views
        from g4splat.generative.visibility_grid import build_visibility_grid, scene_bounds
        from g4splat.generative.visibility_mask import alpha_mask, visibility_mask
        from g4splat.mesh.extract import depth_view
        from g4splat.poses.up_and_scale import SceneFrame

        k, g = self.index, ctx.config.generative
        seconds: dict[str, float] = {}
        clock = time.perf_counter()
        depths, cameras = list(references.depths), list(references.cameras)
        lo, hi = scene_bounds(depths, cameras, g.grid_margin)
        plane_cams = g.camera_source is CameraSource.PLANES_AND_ELLIPSE and planes_published(ctx.out_dir)
        grid = None
        if g.mask_source is MaskSource.VISIBILITY or plane_cams:
            grid = build_visibility_grid(depths, cameras, g, device=ctx.config.device)
            grid.save(layout.loop_dir(ctx.out_dir, k) / "visibility_grid.npz")
        seconds["grid"] = time.perf_counter() - clock
        ctx.report(0.05, "candidate cameras")

        up = SceneFrame.load(ctx.out_dir).up
        fov = g.fov_for_loop(k - 1)
        candidates: list[tuple[Camera, str]] = []
        if plane_cams and grid is not None:
            candidates += [(c, "plane") for c in self._plane_cameras(ctx, references, grid, up, fov, lo, hi)]
        ellipse = elliptical_cameras(
            (lo + hi) / 2.0, (hi - lo) / 2.0, up, count=g.ellipse_views, width=g.width, height=g.height,
            fov_degrees=fov, config=g,
        )  # fmt: skip
        candidates += [(c, "ellipse") for c in ellipse]

        clock = time.perf_counter()
        renders, scored = [], []
        for i, (camera, _) in enumerate(candidates):
            ctx.report(0.05 + 0.25 * i / max(len(candidates), 1), f"rendering candidate {i + 1}/{len(candidates)}")
            render = self._render(ctx, model, camera)
            depth = _nan_where_empty(depth_view(render, camera, ctx.config.mesh).depth)
            if g.mask_source is MaskSource.VISIBILITY and grid is not None:
                seen = visibility_mask(grid, camera, depth, render.alpha, g, device=ctx.config.device)
            else:
                seen = alpha_mask(render.alpha, g) & np.isfinite(depth)
            renders.append(render)
            scored.append(Candidate(camera=camera, depth=depth, seen=seen))
        picked = select_views(scored, g, seed=ctx.seed + k)
        seconds["render_and_select"] = time.perf_counter() - clock

        selected = []
        for index, at in enumerate(picked):
            camera, origin = candidates[at]
            named = replace(camera, name=files.generated_name(k, index))
            selected.append((named, origin, renders[at], scored[at]))
        clock = time.perf_counter()
        request_id = ""
        completed: list[np.ndarray] = []
        if selected:
            ctx.report(0.3, f"inpainting {len(selected)} views ({ctx.inpainter.value})")
            output = self._ask_inpainter(ctx, [(c, _uint8(r.rgb), s.seen) for c, _, r, s in selected])
            request_id, completed = output.request_id, list(output.images)
            seconds["inpainter_load"] = output.timings.load_s
            seconds["inpainter_inpaint"] = output.timings.inpaint_s
        else:
            ctx.note(f"loop {k}: no candidate view passed the selection; nothing inpainted")
        seconds["inpaint"] = time.perf_counter() - clock

        views = []
        for (camera, origin, render, candidate), image in zip(selected, completed):
            name = camera.name
            files.save_png(files.view_file(ctx.out_dir, k, name, "render.png"), _uint8(render.rgb))
            files.save_png(files.view_file(ctx.out_dir, k, name, "mask.png"), candidate.seen)
            files.save_npy(files.view_file(ctx.out_dir, k, name, "depth.npy"), candidate.depth)
            # Backends that generate whole views from the cameras (SEVA) return the seen pixels
            # repainted too: the render is kept there, as every backend's contract says.
            kept = np.where(candidate.seen[..., None], _uint8(render.rgb), np.asarray(image, dtype=np.uint8))
            files.save_png(files.view_file(ctx.out_dir, k, name, "completed.png"), kept)
            views.append(SelectedView(camera, origin, invisible_fraction(candidate)))
        counts = {"plane": 0, "ellipse": 0}
        for _, origin in candidates:
            counts[origin] += 1
        record = InpaintRecord(
            loop=k,
            backend=ctx.inpainter.value,
            request_id=request_id,
            candidates=counts,
            views=tuple(views),
            seconds=seconds,
        )
        files.save_inpaint_record(ctx.out_dir, record)
        return record

    def _plane_cameras(
        self,
        ctx: JobContext,
        references: ReferenceViews,
        grid: VisibilityGrid,
        up: np.ndarray,
        fov: float,
        lo: np.ndarray,
        hi: np.ndarray,
    ) -> list[Camera]:
        """One camera per large plane; distances are normalised by the bounds' diagonal."""
        from g4splat.generative.novel_cameras import plane_cameras
        from g4splat.generative.plane_targets import plane_targets
        from g4splat.planes.files import load_plane_depths

        g = ctx.config.generative
        cameras = {c.name: c for c in references.cameras}
        targets = plane_targets(
            ctx.out_dir, load_plane_depths(ctx.out_dir), cameras, max_points=g.position_candidates, seed=ctx.seed
        )
        return plane_cameras(
            targets, grid, up, width=g.width, height=g.height, fov_degrees=fov, config=g,
            scene_scale=float(np.linalg.norm(hi - lo)), seed=ctx.seed + self.index,
        )  # fmt: skip

    def _ask_inpainter(
        self, ctx: JobContext, targets: Sequence[tuple[Camera, np.ndarray, np.ndarray]]
    ) -> InpaintOutput:
        """One request for all `targets` (camera, render, seen), the training photos (at
        training resolution) as references."""
        from g4splat_shared.inpaint_protocol import InpaintParameters

        from g4splat.job.inpaint import InpaintTarget, InpaintView

        if ctx.inpaint_client is None:
            raise RuntimeError(
                f"stage {self.name} inpaints, but the job has no inpaint client: the caller that builds the "
                "JobContext passes one (g4splat.inpaint.client.in_process_client for this process)"
            )
        downscale = ctx.config.train.downscale
        references = []
        for view in PosedViews.load(ctx.out_dir).train:
            camera = downscaled(view.camera, downscale)
            references.append(InpaintView(_resized(read_rgb(view.image_path), camera.width, camera.height), camera))
        return ctx.inpaint_client.inpaint(
            ctx.inpainter,
            ctx.seed + self.index,
            [InpaintTarget(image=image, seen=seen, camera=camera) for camera, image, seen in targets],
            references,
            InpaintParameters(num_inference_steps=ctx.config.generative.inpaint_steps),
        )

    # ---- 4. depth, planes, colours of the generated views ------------------------------------

    def _generated_views(
        self, ctx: JobContext, record: InpaintRecord, references: ReferenceViews
    ) -> list[GeneratedView]:
        from g4splat.generative.new_view_depth import completed_depth, estimate_generated_depth

        k = self.index
        if not record.views:
            return []
        out = ctx.out_dir
        cameras = [v.camera for v in record.views]
        images = [files.read_png(files.view_file(out, k, c.name, "completed.png"))[..., :3] for c in cameras]
        rendered = [files.load_npy(files.view_file(out, k, c.name, "depth.npy")) for c in cameras]
        seen = [files.read_mask(files.view_file(out, k, c.name, "mask.png")) for c in cameras]
        if any((mask & np.isfinite(depth)).any() for mask, depth in zip(seen, rendered)):
            estimates = estimate_generated_depth(
                images, cameras, rendered, seen, ctx.config.depth_init, device=ctx.config.device,
                reference_images=references.images, reference_cameras=references.cameras, note=ctx.note,
            )  # fmt: skip
        else:
            # Nothing seen to align an estimate to (nor to bound a sweep).
            ctx.note(f"loop {k}: no generated view has a seen pixel; their depth stays unknown")
            estimates = [None] * len(cameras)
        return [
            GeneratedView(k, cam, img, dep, mask, completed_depth(dep, mask, est))
            for cam, img, dep, mask, est in zip(cameras, images, rendered, seen, estimates)
        ]

    def _earlier_views(self, ctx: JobContext, loop: int) -> list[GeneratedView]:
        record = files.load_inpaint_record(ctx.out_dir, loop)
        if record is None:
            return []
        out = []
        for view in record.views:
            name = view.camera.name
            out.append(
                GeneratedView(
                    loop=loop,
                    camera=view.camera,
                    image=files.read_png(files.view_file(ctx.out_dir, loop, name, "image.png"))[..., :3],
                    rendered_depth=files.load_npy(files.view_file(ctx.out_dir, loop, name, "depth.npy")),
                    seen=files.read_mask(files.view_file(ctx.out_dir, loop, name, "mask.png")),
                    depth=files.load_npy(files.view_file(ctx.out_dir, loop, name, "completed_depth.npy")),
                )
            )
        return out

    def _planes(self, ctx: JobContext, views: Sequence[GeneratedView]) -> dict[str, ViewPlaneDepth]:
        from g4splat.generative.generated_planes import generated_plane_view, planes_with_generated
        from g4splat.generative.new_view_depth import depth_normals

        plane_views = [
            generated_plane_view(v.camera.name, v.camera, v.image, v.depth, depth_normals(v.depth, v.camera))
            for v in views
        ]
        planes = planes_with_generated(
            ctx.out_dir, plane_views, ctx.config.planes, device=ctx.config.device, seed=ctx.seed + self.index
        )
        ctx.note(f"loop {self.index}: {len(planes)} generated views joined the global planes")
        return planes

    def _consistent(
        self,
        ctx: JobContext,
        views: Sequence[GeneratedView],
        supervision: dict[str, tuple[np.ndarray, np.ndarray]],
        references: ReferenceViews,
    ) -> list[GeneratedView]:
        """`views` with colours carried over from the view that sees each plane most completely;
        with planes, the generated views' and the photos' global plane labels say which."""
        from g4splat.generative.colour_consistency import consistent_colours
        from g4splat.generative.generated_planes import saved_global_labels

        names = [v.camera.name for v in views]
        if supervision:
            labels = [saved_global_labels(ctx.out_dir, n) for n in names]
            reference_labels = [
                saved_global_labels(ctx.out_dir, c.name)
                if kind is DepthSourceKind.PLANES
                else np.full((c.height, c.width), -1, dtype=np.int32)
                for c, kind in zip(references.cameras, references.sources)
            ]
        else:
            labels = [np.full(v.seen.shape, -1, dtype=np.int32) for v in views]
            reference_labels = None
        images = consistent_colours(
            [v.image for v in views],
            [supervision[n][0] if n in supervision else v.depth for n, v in zip(names, views)],
            [v.camera for v in views],
            labels,
            [v.seen for v in views],
            reference_images=references.images,
            reference_depths=references.depths,
            reference_cameras=references.cameras,
            reference_labels=reference_labels,
        )
        return [replace(v, image=np.asarray(img, dtype=np.uint8)) for v, img in zip(views, images)]

    # ---- 5. training --------------------------------------------------------------------------

    def _train(
        self,
        ctx: JobContext,
        model: SurfelModel,
        generated: Sequence[GeneratedView],
        supervision: dict[str, tuple[np.ndarray, np.ndarray]],
    ) -> dict[str, Any]:
        from g4splat.render.checkpoint import save_checkpoint
        from g4splat.render.surfels import torch_device
        from g4splat.train.initial import initial_surfels, training_views
        from g4splat.train.trainer import train_surfels

        g = ctx.config.generative
        k = self.index
        views = [*training_views(ctx), *(self._train_view(v, supervision, g) for v in generated)]
        if g.loop_training is LoopTraining.RETRAIN:
            model = initial_surfels(ctx, views)
        else:
            model = model.to(torch_device(ctx.config.raster.backend.value, ctx.config.device))
        if g.loop_iterations == 0:
            ctx.note(f"loop {k}: loop_iterations is 0; the surfels are kept as they were")
            save_checkpoint(model, layout.loop_checkpoint(ctx.out_dir, k), metadata={"iterations": 0, "loop": k})
            return {"mode": g.loop_training.value, "iterations": 0, "views": len(views), "surfels": model.num_surfels}
        config = loop_train_config(ctx.config.train, g)
        result = train_surfels(
            model,
            views,
            config,
            seed=ctx.seed + k,
            raster=ctx.config.raster,
            progress=lambda fraction, message: ctx.report(0.5 + 0.5 * fraction, message),
            should_stop=ctx.is_canceled,
        )
        ctx.check()
        for text in result.notes:
            ctx.note(text)
        metadata = {"iterations": result.iterations, "seed": ctx.seed + k, "extent": result.extent, "loop": k}
        save_checkpoint(result.model, layout.loop_checkpoint(ctx.out_dir, k), metadata=metadata)
        atomic_write_json(
            layout.loop_dir(ctx.out_dir, k) / "history.json",
            [{"iteration": h.iteration, "surfels": h.num_surfels, **asdict(h.losses)} for h in result.history],
        )
        return {
            "mode": g.loop_training.value,
            "iterations": result.iterations,
            "views": len(views),
            "surfels": result.model.num_surfels,
            "final_loss": result.final_losses.total,
            "final_rgb_loss": result.final_losses.rgb,
        }

    @staticmethod
    def _train_view(
        view: GeneratedView, supervision: dict[str, tuple[np.ndarray, np.ndarray]], g: GenerativeConfig
    ) -> TrainView:
        import torch

        from g4splat.generative.new_view_depth import depth_normals
        from g4splat.render.views import TrainView

        name = view.camera.name
        depth, normals = supervision.get(name, (view.depth, None))
        if normals is None:
            normals = depth_normals(depth, view.camera)
        return TrainView(
            camera=view.camera,
            image=torch.from_numpy(view.image.astype(np.float32) / 255.0),
            depth=torch.from_numpy(np.asarray(depth, dtype=np.float32)),
            normals=torch.from_numpy(np.asarray(normals, dtype=np.float32)),
            weight=g.generated_rgb_weight,
            name=name,
        )
