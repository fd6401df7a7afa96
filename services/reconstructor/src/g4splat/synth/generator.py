"""One procedural benchmark scene, in memory: the furnished room, its cameras and splits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from g4splat_shared.camera import Camera, intrinsics_from_fov

from g4splat.synth.camera_path import has_clearance, plan_path
from g4splat.synth.config import RoomKind, SynthConfig
from g4splat.synth.floorplan import walkable_map
from g4splat.synth.layouts import Layout, build_layout
from g4splat.synth.render import SceneRaycaster, Shading
from g4splat.synth.splits import NestedSplits, nested_splits


@dataclass(frozen=True)
class SynthScene:
    """A generated scene.

    Attributes:
        kind, seed, config: what produced it (the same three always give the same scene).
        layout: room, furniture, mesh and materials (world frame: z up, metres).
        cameras: the views along the path, named 0000.png, 0001.png, ...
        splits: training views per size and the shared test views (indices into cameras).
        raycaster: the scene loaded for rendering.
    """

    kind: RoomKind
    seed: int
    config: SynthConfig
    layout: Layout
    cameras: tuple[Camera, ...]
    splits: NestedSplits
    raycaster: SceneRaycaster

    def names(self, indices: tuple[int, ...]) -> list[str]:
        return [self.cameras[i].name for i in indices]


def view_name(index: int) -> str:
    return f"{index:04d}.png"


def scene_intrinsics(rng: np.random.Generator, config: SynthConfig) -> np.ndarray:
    """[3, 3] K: a field of view drawn from the configured range, square pixels, the principal
    point a little off centre as calibrated lenses have it."""
    K = intrinsics_from_fov(config.width, config.height, float(rng.uniform(*config.fov_x_degrees)))
    jitter = config.principal_point_jitter
    K[0, 2] += rng.uniform(-jitter, jitter) * config.width
    K[1, 2] += rng.uniform(-jitter, jitter) * config.height
    return K


def generate_scene(
    kind: RoomKind | str, seed: int, config: SynthConfig | None = None
) -> SynthScene:
    """Build the scene of `kind` and `seed`: layout, lights, camera path and splits.

    Raises:
        ValueError: a negative seed.
        RuntimeError: when no camera path keeps its clearance within `config.path_attempts`.
    """
    kind = RoomKind(kind)
    if seed < 0:
        raise ValueError(f"the seed must be a non-negative integer, got {seed}")
    config = config or SynthConfig()
    layout_seed, camera_seed = np.random.SeedSequence([seed, list(RoomKind).index(kind)]).spawn(2)
    layout = build_layout(kind, np.random.default_rng(layout_seed), config)
    room = layout.room
    shading = Shading(room.lights, config.ambient, config.light_falloff_m, config.shadows)
    raycaster = SceneRaycaster(layout.mesh, layout.materials, shading)
    rng = np.random.default_rng(camera_seed)
    K = scene_intrinsics(rng, config)
    fov_x = 2.0 * np.arctan(config.width / (2.0 * K[0, 0]))
    walkable = walkable_map(
        room.floor, layout.obstacles, config.wall_margin_m, config.furniture_margin_m
    )
    furnishing = np.arange(layout.mesh.triangle_count) >= room.mesh.triangle_count
    for _ in range(config.path_attempts):
        plan = plan_path(walkable, config.views, rng, config, raycaster, fov_x, furnishing)
        if plan is None:
            continue
        cameras = tuple(
            Camera(K, config.width, config.height, pose, view_name(i))
            for i, pose in enumerate(plan.world_to_camera())
        )
        if has_clearance(list(cameras), raycaster, config.min_clearance_m):
            return SynthScene(
                kind=kind,
                seed=seed,
                config=config,
                layout=layout,
                cameras=cameras,
                splits=nested_splits(config.views, config.train_view_counts),
                raycaster=raycaster,
            )
    raise RuntimeError(
        f"no camera path of {config.views} views with {config.min_clearance_m} m clearance in "
        f"{config.path_attempts} attempts ({kind.value}, seed {seed}); try another seed"
    )
