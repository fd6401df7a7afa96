"""Native CPU rasterizer: `csrc/*.cpp` (projection and compositing), built on first use.

The build is cached per machine and torch version under `$G4SPLAT_EXTENSIONS_DIR`, else
`$TORCH_EXTENSIONS_DIR/g4splat`, else `~/.cache/g4splat/torch_extensions`. A failed build fails
once: later calls re-raise the first error without compiling again.

    python -m g4splat.render.cpu_backend --build    # build ahead (scripts/setup.sh does)
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import threading
import time
from pathlib import Path
from types import ModuleType

import torch
from torch import Tensor

from g4splat.render.compositing import Composited
from g4splat.render.projection import ProjectedSurfels, lowpass_inv_sq
from g4splat.render.raster_config import RasterConfig

_CSRC = Path(__file__).resolve().parent / "csrc"
_SOURCES = [_CSRC / "bindings.cpp", _CSRC / "composite_cpu.cpp", _CSRC / "project_cpu.cpp"]
_NAME = "g4splat_raster_cpu"
_STALE_LOCK_SECONDS = 15 * 60

_lock = threading.Lock()
_extension: ModuleType | None = None
_build_error: str | None = None


class CpuBackendUnavailable(RuntimeError):
    """The native extension could not be built or loaded; the message names the cause."""


def extension_root() -> Path:
    """Folder under which the compiled extension is cached."""
    override = os.environ.get("G4SPLAT_EXTENSIONS_DIR")
    if override:
        return Path(override)
    torch_dir = os.environ.get("TORCH_EXTENSIONS_DIR")
    if torch_dir:
        return Path(torch_dir) / "g4splat"
    return Path.home() / ".cache" / "g4splat" / "torch_extensions"


def _build_dir() -> Path:
    tag = f"py{sys.version_info.major}{sys.version_info.minor}_torch{torch.__version__}".replace("+", "_")
    return extension_root() / tag / _extension_name()


def _cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def _isa_flags() -> list[str]:
    """AVX2/FMA when this CPU has them (x86-64 Linux); the build folder is named after them.

    -march=native would tie a cached build to one CPU model; naming the two extensions keeps
    one build per instruction set, valid on every CPU that has them.
    """
    return ["-mavx2", "-mfma"] if {"avx2", "fma"} <= _cpu_flags() else []


def _compile_flags() -> list[str]:
    # -fno-trapping-math lets GCC if-convert the per-pixel comparisons and vectorise the row
    # loop; nothing here reads floating-point exception flags.
    return ["-O3", "-fopenmp", "-fno-math-errno", "-fno-trapping-math", *_isa_flags()]


def _extension_name() -> str:
    """Module name: the ISA and a digest of the sources and flags.

    Every version of the sources builds in its own folder, so processes holding different
    versions (a long test run during an edit) never rebuild over each other.
    """
    digest = hashlib.sha256()
    for path in _SOURCES + sorted(_CSRC.glob("*.h")):
        digest.update(path.read_bytes())
    digest.update(" ".join(_compile_flags()).encode())
    return f"{_NAME}{'_avx2' if _isa_flags() else ''}_{digest.hexdigest()[:12]}"


def load_extension(verbose: bool = False) -> ModuleType:
    """The compiled extension, building it on first use.

    Raises:
        CpuBackendUnavailable: the build or the import failed (now or on an earlier call).
    """
    global _extension, _build_error
    with _lock:
        if _extension is not None:
            return _extension
        if _build_error is not None:
            raise CpuBackendUnavailable(_build_error)
        try:
            from torch.utils.cpp_extension import load

            build_dir = _build_dir()
            build_dir.mkdir(parents=True, exist_ok=True)
            _remove_stale_lock(build_dir)
            _extension = load(
                name=_extension_name(),
                sources=[str(path) for path in _SOURCES],
                extra_include_paths=[str(_CSRC)],
                extra_cflags=_compile_flags(),
                extra_ldflags=["-fopenmp"],
                build_directory=str(build_dir),
                verbose=verbose,
            )
        except Exception as exc:  # the compiler's message is the useful part
            lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
            # The compiler's "file:line: error: ..." says more than torch's wrapper message.
            first_line = next((line for line in lines if "error:" in line), lines[0] if lines else "")
            _build_error = (
                f"the native CPU rasterizer could not be built ({type(exc).__name__}: {first_line}); "
                "it needs a C++17 compiler with OpenMP and ninja (pip install ninja); "
                "use backend='torch' meanwhile"
            )
            raise CpuBackendUnavailable(_build_error) from exc
        return _extension


def _remove_stale_lock(build_dir: Path) -> None:
    # torch's build lock has no owner check: a build killed midway leaves it behind and every
    # later process would wait on it forever. A build takes a few minutes at most.
    lock = build_dir / "lock"
    try:
        age = time.time() - lock.stat().st_mtime
    except FileNotFoundError:
        return
    if age > _STALE_LOCK_SECONDS:
        lock.unlink(missing_ok=True)


def has_cpu_backend() -> bool:
    """Whether the native compositor is usable here (builds it on the first call)."""
    try:
        load_extension()
    except CpuBackendUnavailable:
        return False
    return True


class _CompositeCpu(torch.autograd.Function):
    @staticmethod
    def forward(  # type: ignore[override]
        ctx,
        means2d: Tensor,
        transforms: Tensor,
        opacities: Tensor,
        channels: Tensor,
        rects: Tensor,
        depths: Tensor,
        width: int,
        height: int,
        config: RasterConfig,
        near: float,
        poison: bool,
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        ext = load_extension()
        order, offsets, isect = ext.bin_surfels(rects, depths, width, height, config.tile_size)
        constants = _constants(config, near)
        image, alpha, depth_sum, median, distortion, state, index = ext.forward(
            means2d, transforms, opacities, channels, rects, order, offsets, isect,
            width, height, config.tile_size, *constants, config.num_threads, poison,
        )  # fmt: skip
        ctx.save_for_backward(means2d, transforms, opacities, channels, rects, order, offsets, isect, state, index)
        ctx.image_size = (width, height)
        ctx.config = config
        ctx.near = near
        ctx.poison = poison
        return image, alpha, depth_sum, median, distortion

    @staticmethod
    def backward(ctx, g_image, g_alpha, g_depth_sum, g_median, g_distortion):  # type: ignore[override]
        ext = load_extension()
        width, height = ctx.image_size
        config: RasterConfig = ctx.config
        d_means2d, d_transforms, d_opacities, d_channels = ext.backward(
            *ctx.saved_tensors, g_image, g_alpha, g_depth_sum, g_median, g_distortion,
            width, height, config.tile_size, *_constants(config, ctx.near), config.num_threads, ctx.poison,
        )  # fmt: skip
        return d_means2d, d_transforms, d_opacities, d_channels, None, None, None, None, None, None, None


class _ProjectCpu(torch.autograd.Function):
    @staticmethod
    def forward(  # type: ignore[override]
        ctx,
        means: Tensor,
        quats: Tensor,
        scales: Tensor,
        screen_offset: Tensor,
        opacities: Tensor,
        world_to_camera: Tensor,
        K: Tensor,
        width: int,
        height: int,
        near: float,
        far: float,
        config: RasterConfig,
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]:
        ext = load_extension()
        outputs = ext.project_forward(
            means, quats, scales, opacities, world_to_camera, K, screen_offset,
            width, height, near, far, config.alpha_min, config.lowpass_radius_px, config.num_threads,
        )  # fmt: skip
        ctx.save_for_backward(means, quats, scales, world_to_camera, K, screen_offset)
        ctx.num_threads = config.num_threads
        ctx.mark_non_differentiable(outputs[4], outputs[5])
        return tuple(outputs)

    @staticmethod
    def backward(ctx, g_transforms, g_means2d, g_depths, g_normals, _g_rects, _g_radii):  # type: ignore[override]
        ext = load_extension()
        d_means, d_quats, d_scales, d_offset = ext.project_backward(
            *ctx.saved_tensors, g_transforms, g_means2d, g_depths, g_normals, ctx.num_threads
        )
        return d_means, d_quats, d_scales, d_offset, None, None, None, None, None, None, None, None


def project_surfels_cpu(
    means: Tensor,
    quats: Tensor,
    scales: Tensor,
    opacities: Tensor,
    world_to_camera: Tensor,
    K: Tensor,
    width: int,
    height: int,
    *,
    near: float,
    far: float,
    config: RasterConfig,
    screen_offset: Tensor | None = None,
) -> ProjectedSurfels:
    """`g4splat.render.projection.project_surfels` as one native kernel with analytic backward.

    Arguments and result as `project_surfels` (float32 or float64 CPU tensors); `config`
    supplies alpha_min, lowpass_radius_px and num_threads.
    """
    dtype = means.dtype
    offset = screen_offset if screen_offset is not None else torch.zeros_like(means[:, :2])
    transforms, means2d, depths, normals, rects, radii = _ProjectCpu.apply(
        means.contiguous(),
        quats.to(dtype).contiguous(),
        scales.to(dtype).contiguous(),
        offset.to(dtype).contiguous(),
        opacities.detach(),
        world_to_camera.detach().double(),
        K.detach().double(),
        int(width),
        int(height),
        float(near),
        float(far),
        config,
    )
    return ProjectedSurfels(transforms, means2d, depths, normals, rects, radii)


def _constants(config: RasterConfig, near: float) -> tuple[float, float, float, float, float, float]:
    return (
        config.alpha_min,
        config.alpha_max,
        config.transmittance_min,
        config.median_transmittance,
        lowpass_inv_sq(config.lowpass_radius_px),
        near,
    )


def composite_cpu(
    means2d: Tensor,
    transforms: Tensor,
    opacities: Tensor,
    channels: Tensor,
    rects: Tensor,
    depths: Tensor,
    width: int,
    height: int,
    config: RasterConfig,
    near: float,
    *,
    poison: bool = False,
) -> Composited:
    """Composite projected surfels with the native kernel; same contract as `composite_torch`.

    Args:
        means2d, transforms, opacities, channels, rects, depths, width, height, config, near: as
            for `g4splat.render.torch_backend.composite_torch` (float32 or float64, CPU).
        poison: fill every output and gradient buffer with NaN before the kernels write it
            (tests use it to prove that every pixel and every slot is written).
    Returns:
        Composited; gradients come from the analytic backward in C++.
    """
    outputs = _CompositeCpu.apply(
        means2d.contiguous(),
        transforms.contiguous(),
        opacities.contiguous(),
        channels.contiguous(),
        rects.to(torch.int32).contiguous(),
        depths.detach().contiguous(),
        int(width),
        int(height),
        config,
        float(near),
        bool(poison),
    )
    image, alpha, depth_sum, median, distortion = outputs
    return Composited(
        channels=image,
        alpha=alpha[..., None],
        depth_sum=depth_sum[..., None],
        depth_median=median[..., None],
        distortion=distortion[..., None],
    )


def _main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m g4splat.render.cpu_backend", description=__doc__)
    parser.add_argument("--build", action="store_true", help="compile the extension now (cached)")
    args = parser.parse_args(argv)
    if not args.build:
        parser.print_help()
        return 0
    started = time.perf_counter()
    try:
        ext = load_extension(verbose=False)
    except CpuBackendUnavailable as exc:
        print(f"g4splat.render.cpu_backend: {exc}", file=sys.stderr)
        return 1
    seconds = time.perf_counter() - started
    print(f"native CPU rasterizer ready in {_build_dir()} ({seconds:.1f} s, {ext.max_threads()} OpenMP threads)")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
