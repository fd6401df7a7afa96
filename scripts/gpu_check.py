#!/usr/bin/env python
"""Check the `gsplat` rasterizer backend against the native `cpu` one, and time it on CUDA.

Runs unattended and installs nothing; prints one JSON document on stdout (progress on
stderr). Without CUDA or without gsplat the gsplat parts are skipped with the reason, and the
`cpu` backend is still compared with the `torch` reference.

    .venv/bin/python scripts/gpu_check.py            # full check (a few minutes on an H100)
    .venv/bin/python scripts/gpu_check.py --quick    # small sizes

Checks (on a furnished-room scene, `g4splat.render.room_scene`):
- gsplat vs cpu: rgb, alpha, normals (world) and expected depth per pixel, gradients of every
  input (cosine similarity and norm ratio) and the densification signal. Known semantic
  differences (render/semantics.md) make depth, median depth and distortion approximate, so
  their tolerances are looser and the median and distortion are reported, not judged.
- cpu vs torch: the same images and gradients, with the parity tolerances of the tests.
- timing: forward+backward of a paper-sized scene (200k surfels at 1000x700) with gsplat.
- inpainters: every diffusion backend (See3D, SEVA, ViewCrafter, diffusers) built at full size
  with random weights (fp16 on CUDA) and timed on one request at the paper's sizes (See3D 5
  references + 10 targets at 512x512, 50 steps; SEVA 21 frames at 576x576; ViewCrafter 25 at
  320x512): load seconds, seconds per request, peak GPU memory. `--inpainters tiny` runs the
  same path with tiny models and a small request (on the CPU too); `--inpainters skip` leaves it.
Exit status 0 when every check that ran passed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from typing import Any

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import torch  # noqa: E402

from g4splat.render import RasterConfig, has_cpu_backend, rasterize_surfels  # noqa: E402
from g4splat.render.gsplat_backend import has_gsplat  # noqa: E402
from g4splat.render.room_scene import room_surfels  # noqa: E402

INPUTS = ("means", "quats", "scales", "opacities", "colors")


def log(message: str) -> None:
    print(f"gpu_check: {message}", file=sys.stderr, flush=True)


def environment() -> dict[str, Any]:
    env: dict[str, Any] = {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "cuda_available": torch.cuda.is_available(),
        "cpu_backend": has_cpu_backend(),
    }
    if torch.cuda.is_available():
        env["device"] = torch.cuda.get_device_name(0)
        env["torch_cuda"] = torch.version.cuda
    try:
        import gsplat

        env["gsplat"] = getattr(gsplat, "__version__", "unknown")
    except ImportError as exc:
        env["gsplat"] = f"not importable: {exc}"
    return env


def render_with_grads(scene, backend: str, device: str, weights: list[float]):
    """Render `scene` with `backend`, back-propagate a loss over every output, return both."""
    params = [
        getattr(scene, name).to(device).clone().requires_grad_() for name in ("means", "quats", "scales", "opacities")
    ]
    colors = scene.sh.to(device).clone().requires_grad_()
    out = rasterize_surfels(
        *params, colors, scene.world_to_camera.to(device), scene.K.to(device), scene.width, scene.height,
        sh_degree=3, backend=backend, config=RasterConfig(),
    )  # fmt: skip
    loss = (
        weights[0] * out.rgb.mean()
        + weights[1] * out.alpha.mean()
        + weights[2] * out.normals_world.mean()
        + weights[3] * out.depth_expected.mean()
    )
    loss.backward()
    grads = [p.grad.detach().cpu() for p in params] + [colors.grad.detach().cpu()]
    images = {
        name: getattr(out, name).detach().cpu()
        for name in ("rgb", "alpha", "normals_world", "depth_expected", "depth_median", "distortion")
    }
    return images, grads, out.densification_signal().detach().cpu()


def image_stats(ref: torch.Tensor, got: torch.Tensor, mask: torch.Tensor | None = None) -> dict[str, float]:
    diff = (ref - got).abs()
    if mask is not None:
        diff = diff[mask.expand_as(diff)]
    if diff.numel() == 0:
        return {"max_abs": 0.0, "mean_abs": 0.0, "p99_abs": 0.0}
    flat = diff.flatten().double()
    return {
        "max_abs": float(flat.max()),
        "mean_abs": float(flat.mean()),
        "p99_abs": float(torch.quantile(flat[:: max(1, flat.numel() // 100_000)], 0.99)),
    }


def grad_stats(ref: torch.Tensor, got: torch.Tensor) -> dict[str, float]:
    a, b = ref.flatten().double(), got.flatten().double()
    denom = float(a.norm() * b.norm())
    return {
        "cosine": float(a @ b) / denom if denom > 0 else math.nan,
        "norm_ratio": float(b.norm() / a.norm()) if float(a.norm()) > 0 else math.nan,
        "max_abs_rel": float((a - b).abs().max() / a.abs().max()) if float(a.abs().max()) > 0 else math.nan,
    }


def judge(checks: dict[str, Any], name: str, value: float, bound: float, higher_is_better: bool = False) -> None:
    ok = value >= bound if higher_is_better else value <= bound
    checks[name] = {"value": value, "bound": bound, "passed": bool(ok)}


def compare(ref, got, *, strict: bool) -> dict[str, Any]:
    """Checks of `got` against `ref`; strict: the cpu/torch parity tolerances."""
    ref_images, ref_grads, ref_signal = ref
    got_images, got_grads, got_signal = got
    covered = ref_images["alpha"] > 0.5
    stats = {
        "rgb": image_stats(ref_images["rgb"], got_images["rgb"]),
        "alpha": image_stats(ref_images["alpha"], got_images["alpha"]),
        "normals_world": image_stats(ref_images["normals_world"], got_images["normals_world"]),
        "depth_expected_rel": image_stats(
            ref_images["depth_expected"] / ref_images["depth_expected"].clamp_min(1e-6),
            got_images["depth_expected"] / ref_images["depth_expected"].clamp_min(1e-6),
            covered,
        ),
        "depth_median": image_stats(ref_images["depth_median"], got_images["depth_median"], covered),
        "distortion": image_stats(ref_images["distortion"], got_images["distortion"]),
        "gradients": {name: grad_stats(a, b) for name, a, b in zip(INPUTS, ref_grads, got_grads, strict=True)},
        "densification_signal": grad_stats(ref_signal, got_signal),
    }
    checks: dict[str, Any] = {}
    if strict:
        for name in ("rgb", "alpha", "normals_world"):
            judge(checks, f"{name}.max_abs", stats[name]["max_abs"], 1e-4)
        judge(checks, "depth_expected_rel.max_abs", stats["depth_expected_rel"]["max_abs"], 1e-4)
        for name in INPUTS:
            judge(checks, f"grad.{name}.max_abs_rel", stats["gradients"][name]["max_abs_rel"], 1e-3)
    else:
        for name in ("rgb", "alpha", "normals_world"):
            judge(checks, f"{name}.mean_abs", stats[name]["mean_abs"], 2e-3)
            judge(checks, f"{name}.p99_abs", stats[name]["p99_abs"], 5e-2)
        # Centre depths (gsplat) against ray-plane intersection depths (ours).
        judge(checks, "depth_expected_rel.mean_abs", stats["depth_expected_rel"]["mean_abs"], 2e-2)
        for name in INPUTS:
            judge(checks, f"grad.{name}.cosine", stats["gradients"][name]["cosine"], 0.9, higher_is_better=True)
        judge(checks, "densification_signal.cosine", stats["densification_signal"]["cosine"], 0.8, higher_is_better=True)
    return {"stats": stats, "checks": checks, "passed": all(c["passed"] for c in checks.values())}


def time_gsplat(count: int, width: int, height: int, repeats: int) -> dict[str, Any]:
    scene = room_surfels(count, width, height, seed=1)
    device = "cuda"
    params = [
        getattr(scene, name).to(device).clone().requires_grad_() for name in ("means", "quats", "scales", "opacities")
    ]
    colors = scene.sh.to(device).clone().requires_grad_()
    w2c, K = scene.world_to_camera.to(device), scene.K.to(device)

    def iteration() -> None:
        out = rasterize_surfels(*params, colors, w2c, K, width, height, sh_degree=3, backend="gsplat")
        (out.rgb.mean() + out.depth_expected.mean() + out.normals_world.mean() + out.distortion.mean()).backward()
        for p in (*params, colors):
            p.grad = None

    for _ in range(3):
        iteration()
    torch.cuda.synchronize()
    torch.cuda.reset_peak_memory_stats()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        iteration()
        torch.cuda.synchronize()
        times.append(1e3 * (time.perf_counter() - start))
    return {
        "count": count,
        "size": f"{width}x{height}",
        "ms_median": round(statistics.median(times), 3),
        "ms_min": round(min(times), 3),
        "peak_cuda_memory_mb": round(torch.cuda.max_memory_allocated() / 2**20, 1),
        "repeats": repeats,
    }


def check_inpainters(mode: str, steps: int | None, seed: int) -> dict[str, Any]:
    """Timings of the diffusion inpainters (`g4splat_inpainter.gpu_timing`), or why none ran."""
    if mode == "skip":
        return {"skipped": "--inpainters skip"}
    if mode == "auto" and not torch.cuda.is_available():
        return {"skipped": "no CUDA device (run with --inpainters tiny to check the path on this machine)"}
    try:
        from g4splat_inpainter.gpu_timing import time_all
        from g4splat_inpainter.runtime import RuntimeOptions
    except ImportError as exc:
        return {"skipped": f"the inpainter package is not importable: {exc}"}
    size = "tiny" if mode == "tiny" else "full"
    device = "cuda" if torch.cuda.is_available() else "cpu"
    log(f"timing the diffusion inpainters ({size}) on {device}")
    rows = time_all(size, RuntimeOptions(device=device, seed=seed), steps=steps)
    for row in rows:
        log(f"  {row['backend']}: " + ", ".join(f"{k}={row[k]}" for k in row if k not in ("backend", "request")))
    return {"size": size, "device": device, "rows": rows}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="small scene and timing sizes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--inpainters",
        choices=["auto", "full", "tiny", "skip"],
        default="auto",
        help="time the diffusion inpainters: full size (auto with CUDA), tiny models (any device), or not",
    )
    parser.add_argument("--inpainter-steps", type=int, help="denoising steps of the timed requests (default: each backend's)")
    args = parser.parse_args(argv)

    count, width, height = (600, 48, 36) if args.quick else (6000, 200, 150)
    paper = (20_000, 320, 240, 5) if args.quick else (200_000, 1000, 700, 20)
    report: dict[str, Any] = {"check": "gpu_check", "environment": environment()}
    generator = torch.Generator().manual_seed(args.seed)
    weights = (torch.rand(4, generator=generator) + 0.5).tolist()
    scene = room_surfels(count, width, height, seed=args.seed)
    report["scene"] = {"count": count, "size": f"{width}x{height}", "sh_degree": 3}

    reference_backend = "cpu" if report["environment"]["cpu_backend"] else "torch"
    log(f"rendering the reference ({reference_backend}) at {width}x{height} with {count} surfels")
    reference = render_with_grads(scene, reference_backend, "cpu", weights)
    report["reference_backend"] = reference_backend

    if reference_backend == "cpu":
        log("cpu against the torch reference")
        report["cpu_vs_torch"] = compare(render_with_grads(scene, "torch", "cpu", weights), reference, strict=True)
    else:
        report["cpu_vs_torch"] = {"skipped": "the native cpu backend is not available here"}

    if not has_gsplat():
        reason = "no CUDA device" if not torch.cuda.is_available() else "gsplat is not importable"
        log(f"skipping the gsplat checks: {reason}")
        report["gsplat_vs_reference"] = {"skipped": reason}
        report["gsplat_timing"] = {"skipped": reason}
    else:
        log("gsplat against the reference")
        try:
            report["gsplat_vs_reference"] = compare(reference, render_with_grads(scene, "gsplat", "cuda", weights), strict=False)
        except Exception as exc:  # a diagnostic: report the failure in the JSON and go on
            report["gsplat_vs_reference"] = {"error": f"{type(exc).__name__}: {exc}", "passed": False}
        log(f"timing gsplat at {paper[1]}x{paper[2]} with {paper[0]} surfels")
        try:
            report["gsplat_timing"] = time_gsplat(*paper)
        except Exception as exc:  # likewise
            report["gsplat_timing"] = {"error": f"{type(exc).__name__}: {exc}", "passed": False}

    report["inpainters"] = check_inpainters(args.inpainters, args.inpainter_steps, args.seed)
    parts = [report[k] for k in ("cpu_vs_torch", "gsplat_vs_reference", "gsplat_timing")]
    inpainters_ok = all("error" not in row and row.get("outputs_ok", True) for row in report["inpainters"].get("rows", []))
    report["passed"] = all(part.get("passed", True) for part in parts) and inpainters_ok
    json.dump(report, sys.stdout, indent=2, default=str)
    sys.stdout.write("\n")
    return 0 if report["passed"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
