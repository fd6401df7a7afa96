"""Which stages each method runs, and the config changes a method makes.

Every `Method` has its stages here; the CLI and the service offer exactly these.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from g4splat_shared.enums import Method

from g4splat.core.errors import UserError
from g4splat.generative.config import CameraSource, GenerativeConfig, MaskSource
from g4splat.job.stage import Stage


def _two_dgs_stages() -> list[Stage]:
    from g4splat.eval.stage import EvalStage
    from g4splat.export.stage import ExportStage
    from g4splat.ingest.stage import IngestStage
    from g4splat.mesh.stage import MeshStage
    from g4splat.poses.points_stage import SparsePointsStage
    from g4splat.poses.stage import PosesStage
    from g4splat.render_test.stage import RenderTestStage
    from g4splat.train.stage import TrainStage

    return [
        IngestStage(),
        PosesStage(),
        SparsePointsStage(),
        TrainStage(),
        RenderTestStage(),
        MeshStage(),
        ExportStage(),
        EvalStage(),
    ]


def _matcha_stages() -> list[Stage]:
    """2DGS with MAtCha's geometry front-end: initial depth, aligned charts as supervision."""
    from g4splat.charts.stage import ChartsStage
    from g4splat.depth_init.stage import DepthInitStage
    from g4splat.train.stage import TrainStage

    stages = _two_dgs_stages()
    at = next(i for i, s in enumerate(stages) if isinstance(s, TrainStage))
    return [*stages[:at], DepthInitStage(), ChartsStage(), *stages[at:]]


def _pm_stages() -> list[Stage]:
    """MAtCha plus G4Splat's plane modelling (the paper's "PM" ablation row): plane-aware depth
    supervises training instead of the chart depth."""
    from g4splat.charts.stage import ChartsStage
    from g4splat.planes.stage import PlanesStage

    stages = _matcha_stages()
    at = next(i for i, s in enumerate(stages) if isinstance(s, ChartsStage)) + 1
    return [*stages[:at], PlanesStage(), *stages[at:]]


def _with_loops(stages: list[Stage], loops: int) -> list[Stage]:
    """`stages` with one generative loop stage per loop after `train`, before `render_test`."""
    from g4splat.generative.stage import GenerativeLoopStage
    from g4splat.train.stage import TrainStage

    at = next(i for i, s in enumerate(stages) if isinstance(s, TrainStage)) + 1
    return [*stages[:at], *(GenerativeLoopStage(k) for k in range(1, loops + 1)), *stages[at:]]


def _gp_stages(loops: int) -> list[Stage]:
    """MAtCha plus the generative loop (the paper's "GP" row)."""
    return _with_loops(_matcha_stages(), loops)


def _pm_gp_stages(loops: int) -> list[Stage]:
    """Plane modelling plus the generative loop ("PM + GP" and, with plane-aware cameras,
    visibility masks and colour consistency, G4Splat itself: "PM + GP + PP")."""
    return _with_loops(_pm_stages(), loops)


METHOD_STAGES: dict[Method, Callable[[int], list[Stage]]] = {
    Method.TWO_DGS: lambda loops: _two_dgs_stages(),
    Method.MATCHA: lambda loops: _matcha_stages(),
    Method.PM: lambda loops: _pm_stages(),
    Method.GP: _gp_stages,
    Method.PM_GP: _pm_gp_stages,
    Method.G4SPLAT: _pm_gp_stages,
}
"""Every method's stages for a number of generative loops (ignored by the methods without)."""

# The methods with the generative loop (the paper's GP rows): they take an inpainter.
INPAINTING_METHODS = frozenset({Method.GP, Method.PM_GP, Method.G4SPLAT})


@dataclass(frozen=True)
class GenerativeVariant:
    """How a generative method's loop differs from G4Splat's: the ablation rows without plane
    priors mask by alpha alone, take the elliptical cameras only and keep the inpainted colours."""

    mask_source: MaskSource
    camera_source: CameraSource
    colour_consistency: bool

    def overrides(self) -> dict[str, Any]:
        """The `generative` section changes, as `resolve_config` overrides."""
        return {
            "generative": {
                "mask_source": self.mask_source.value,
                "camera_source": self.camera_source.value,
                "colour_consistency": self.colour_consistency,
            }
        }


_ALPHA_ONLY = GenerativeVariant(MaskSource.ALPHA, CameraSource.ELLIPSE, colour_consistency=False)
GENERATIVE_VARIANTS: dict[Method, GenerativeVariant] = {
    Method.GP: _ALPHA_ONLY,
    Method.PM_GP: _ALPHA_ONLY,
    Method.G4SPLAT: GenerativeVariant(MaskSource.VISIBILITY, CameraSource.PLANES_AND_ELLIPSE, colour_consistency=True),
}


def method_overrides(method: Method | str) -> dict[str, Any]:
    """Config changes the method makes (applied after the preset, before the caller's)."""
    variant = GENERATIVE_VARIANTS.get(Method(method))
    return variant.overrides() if variant is not None else {}


# Most complete first: the default method is the first of these that exists.
_PREFERENCE = (Method.G4SPLAT, Method.PM_GP, Method.GP, Method.PM, Method.MATCHA, Method.TWO_DGS)


def available_methods() -> list[Method]:
    """The methods that run end to end, most complete first."""
    return [m for m in _PREFERENCE if m in METHOD_STAGES]


def default_method() -> Method:
    return available_methods()[0]


def stages_for(method: Method | str, *, loops: int | None = None) -> list[Stage]:
    """The stages of `method`, in order.

    Args:
        loops: generative loops of the methods that have them (default: `GenerativeConfig`'s).
    Raises:
        UserError: the method does not exist.
    """
    method = parse_method(method)
    return METHOD_STAGES[method](GenerativeConfig().loops if loops is None else loops)


def parse_method(method: Method | str) -> Method:
    """`method` as a `Method`.

    Raises:
        UserError: no such method.
    """
    try:
        return Method(method)
    except ValueError:
        raise UserError(
            f"unknown method {method!r}; choose one of: {_names(available_methods())}",
            code="unknown_method",
        ) from None


def _names(methods: list[Method]) -> str:
    return ", ".join(m.value for m in methods)
