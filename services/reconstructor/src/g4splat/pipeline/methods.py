"""Which stages each method runs.

A method is listed here only once all of its stages exist; the CLI and the service offer
exactly the methods of `METHOD_STAGES` and reject the others with a message that says so.
"""

from __future__ import annotations

from collections.abc import Callable

from g4splat_shared.enums import Method

from g4splat.errors import UserError
from g4splat.pipeline.stage import Stage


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


METHOD_STAGES: dict[Method, Callable[[], list[Stage]]] = {
    Method.TWO_DGS: _two_dgs_stages,
    Method.MATCHA: _matcha_stages,
    Method.PM: _pm_stages,
}

# The methods with the generative loop (the paper's GP rows): they take an inpainter.
INPAINTING_METHODS = frozenset({Method.GP, Method.PM_GP, Method.G4SPLAT})

# Most complete first: the default method is the first of these that exists.
_PREFERENCE = (Method.G4SPLAT, Method.PM_GP, Method.GP, Method.PM, Method.MATCHA, Method.TWO_DGS)


def available_methods() -> list[Method]:
    """The methods that run end to end, most complete first."""
    return [m for m in _PREFERENCE if m in METHOD_STAGES]


def default_method() -> Method:
    return available_methods()[0]


def stages_for(method: Method | str) -> list[Stage]:
    """The stages of `method`, in order.

    Raises:
        UserError: the method does not exist, or its stages have not landed yet.
    """
    try:
        method = Method(method)
    except ValueError:
        raise UserError(
            f"unknown method {method!r}; choose one of: {_names(available_methods())}",
            code="unknown_method",
        ) from None
    if method not in METHOD_STAGES:
        raise UserError(
            f"method {method.value!r} is not available yet; available: {_names(available_methods())}",
            code="method_unavailable",
        )
    return METHOD_STAGES[method]()


def _names(methods: list[Method]) -> str:
    return ", ".join(m.value for m in methods)
