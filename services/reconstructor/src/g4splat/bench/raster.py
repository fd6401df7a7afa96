"""`g4splat bench raster`: forward+backward time and peak memory of the rasterizer backends.

Each (size, count, backend) case runs in its own Python process, so that its peak resident
memory (getrusage maxrss, minus the process's resident size before the first render) is its
own. The scene is `g4splat.render.room_scene.room_surfels`: a furnished room seen from
inside, surfels a few pixels wide. The loss touches every output, so every backward runs.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

from g4splat.bench._output import emit
from g4splat.core.errors import UserError

if TYPE_CHECKING:
    from torch import Tensor

    from g4splat.render.output import RasterOutput

_WORKER_FLAG = "--worker-case"


@dataclass(frozen=True)
class Case:
    width: int
    height: int
    count: int
    backend: str
    repeats: int
    warmup: int
    threads: int
    seed: int


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("raster", help="2DGS rasterizer forward+backward per backend")
    parser.add_argument("--sizes", default="256x192", help="comma-separated WxH (default 256x192)")
    parser.add_argument("--counts", default="20000", help="comma-separated surfel counts (default 20000)")
    parser.add_argument("--backends", default="cpu,torch", help="comma-separated: cpu, torch, gsplat")
    parser.add_argument("--repeats", type=int, default=5, help="timed iterations per case (median)")
    parser.add_argument("--warmup", type=int, default=1, help="untimed iterations first")
    parser.add_argument("--threads", type=int, default=0, help="torch/OpenMP threads (0: all cores)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed")
    parser.set_defaults(func=run)


def _parse_sizes(text: str) -> list[tuple[int, int]]:
    sizes = []
    for item in filter(None, (part.strip() for part in text.split(","))):
        try:
            w, h = (int(v) for v in item.lower().split("x"))
        except ValueError:
            raise UserError(f"--sizes: '{item}' is not WxH (e.g. 256x192)", "bad_bench_args") from None
        if w <= 0 or h <= 0:
            raise UserError(f"--sizes: '{item}' must be positive", "bad_bench_args")
        sizes.append((w, h))
    return sizes


def _parse_counts(text: str) -> list[int]:
    try:
        counts = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise UserError(f"--counts: '{text}' is not a list of integers", "bad_bench_args") from None
    if not counts or min(counts) <= 0:
        raise UserError("--counts must list positive integers", "bad_bench_args")
    return counts


def _parse_backends(text: str) -> list[str]:
    from g4splat.render.raster_config import RasterBackend

    names = [part.strip() for part in text.split(",") if part.strip()]
    valid = {b.value for b in RasterBackend}
    unknown = [n for n in names if n not in valid]
    if unknown or not names:
        raise UserError(f"--backends: unknown {unknown}; choose from {sorted(valid)}", "bad_bench_args")
    return names


def run(args: argparse.Namespace) -> int:
    sizes = _parse_sizes(args.sizes)
    counts = _parse_counts(args.counts)
    backends = _parse_backends(args.backends)
    if args.repeats < 1 or args.warmup < 0:
        raise UserError("--repeats must be >= 1 and --warmup >= 0", "bad_bench_args")
    results: list[dict[str, Any]] = []
    ratios: list[dict[str, Any]] = []
    for width, height in sizes:
        for count in counts:
            per_backend: dict[str, dict[str, Any]] = {}
            for backend in backends:
                case = Case(width, height, count, backend, args.repeats, args.warmup, args.threads, args.seed)
                print(f"bench raster: {backend} {width}x{height} {count} surfels", file=sys.stderr)
                result = _run_case_in_subprocess(case)
                results.append(result)
                per_backend[backend] = result
            ratios.extend(_ratios(width, height, count, per_backend))
    emit("raster", results, ratios=ratios)
    return 0


def _ratios(width: int, height: int, count: int, per_backend: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """torch time / other backend's time, for every backend that ran next to torch."""
    reference = per_backend.get("torch")
    if reference is None or "ms_median" not in reference:
        return []
    out = []
    for name, result in per_backend.items():
        if name == "torch" or "ms_median" not in result:
            continue
        out.append(
            {
                "size": f"{width}x{height}",
                "count": count,
                "backend": name,
                "speedup_vs_torch": round(reference["ms_median"] / result["ms_median"], 2),
            }
        )
    return out


def _run_case_in_subprocess(case: Case) -> dict[str, Any]:
    env = dict(os.environ)
    if case.threads > 0:
        env["OMP_NUM_THREADS"] = str(case.threads)
    proc = subprocess.run(
        [sys.executable, "-m", "g4splat.bench.raster", _WORKER_FLAG, json.dumps(asdict(case))],
        capture_output=True,
        text=True,
        env=env,
    )
    if proc.returncode != 0:
        reason = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        return {**asdict(case), "error": reason}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _maxrss_bytes() -> int:
    # Linux reports kilobytes, macOS bytes.
    scale = 1 if sys.platform == "darwin" else 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale


def _current_rss_bytes() -> int:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return _maxrss_bytes()


def touch_outputs(out: RasterOutput, weights: list[float]) -> Tensor:
    """A scalar that depends on every image the rasterizer outputs, so its backward runs in full.

    Args:
        out: a render; weights: six positive weights (rgb, expected and median depth,
            distortion, world normals, alpha), random so that no gradient cancels.
    """
    return (
        weights[0] * out.rgb.mean()
        + weights[1] * out.depth_expected.mean()
        + weights[2] * out.depth_median.mean()
        + weights[3] * out.distortion.mean()
        + weights[4] * out.normals_world.mean()
        + weights[5] * out.alpha.mean()
    )


def measure_case(case: Case) -> dict[str, Any]:
    """Time `case` in this process; returns a JSON-able record."""
    import torch

    from g4splat.render import RasterConfig, rasterize_surfels
    from g4splat.render.room_scene import room_surfels

    if case.threads > 0:
        torch.set_num_threads(case.threads)
    device = "cuda" if case.backend == "gsplat" else "cpu"
    scene = room_surfels(case.count, case.width, case.height, seed=case.seed)
    params = [
        t.to(device).clone().requires_grad_()
        for t in (scene.means, scene.quats, scene.scales, scene.opacities, scene.colors)
    ]
    w2c, K = scene.world_to_camera.to(device), scene.K.to(device)
    generator = torch.Generator().manual_seed(case.seed)
    weights = (torch.rand(6, generator=generator) + 0.5).tolist()
    config = RasterConfig()

    def sync() -> None:
        if device == "cuda":
            torch.cuda.synchronize()

    def iteration() -> Any:
        out = rasterize_surfels(*params, w2c, K, case.width, case.height, backend=case.backend, config=config)
        touch_outputs(out, weights).backward()
        for p in params:
            p.grad = None
        sync()
        return out

    out = iteration()  # first call also builds or loads the extension
    for _ in range(case.warmup):
        iteration()
    rss_before = _current_rss_bytes()
    wall, cpu = [], []
    for _ in range(case.repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        out = iteration()
        wall.append(1e3 * (time.perf_counter() - w0))
        cpu.append(1e3 * (time.process_time() - c0))
    peak = max(0, _maxrss_bytes() - rss_before)
    return {
        **asdict(case),
        "ms_median": round(statistics.median(wall), 2),
        "ms_min": round(min(wall), 2),
        "cpu_ms_median": round(statistics.median(cpu), 2),
        "peak_rss_delta_mb": round(peak / 2**20, 1),
        "visible_surfels": int((out.radii > 0).sum()),
        "mean_alpha": round(float(out.alpha.mean()), 3),
        "torch_threads": torch.get_num_threads(),
    }


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == _WORKER_FLAG:
        print(json.dumps(measure_case(Case(**json.loads(sys.argv[2])))))
        raise SystemExit(0)
    raise SystemExit(f"usage: g4splat bench raster (this module's own entry point is internal: {_WORKER_FLAG})")
