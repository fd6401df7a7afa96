"""Training snapshots: everything `train_surfels` needs to go on from an iteration as if it had
never stopped (surfels, Adam's moments, densification statistics, both random generators, the
view stack, the history so far).

A worker killed mid-training (an OOM kill, a redeploy, the soak's SIGKILLs) loses at most one
snapshot interval of work instead of the whole stage; resumed training is bit-identical to an
uninterrupted run with the native rasterizer (tests/reconstructor/train/test_train_snapshot.py).
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from g4splat_shared.atomic import atomic_write_with
from torch import Tensor

from g4splat.train.densify import DensifyReport

SNAPSHOT_FORMAT = "g4splat-train-snapshot/1"


@dataclass(frozen=True)
class TrainSnapshot:
    """The training state after iteration `iteration`.

    Attributes:
        fingerprint: what the run was (config, seed, views); a snapshot of another run is ignored.
        iteration: the last iteration completed.
        model: `SurfelModel.to_state()`.
        adam: the optimiser's `state_dict()`.
        stats: densification statistics (`grad_sum`, `seen`, `max_radii`, each [N]).
        order_state: `random.Random.getstate()` of the view order.
        generator_state: `torch.Generator.get_state()` of the losses' and splits' generator.
        stack: views left in this pass, in pop order.
        history: `HistoryRecord`s as dicts (iteration, losses, num_surfels).
        reports: `DensifyReport`s so far.
        extent: the scene extent the run started with (learning rates and thresholds).
    """

    fingerprint: str
    iteration: int
    model: dict[str, Any]
    adam: dict[str, Any]
    stats: dict[str, Tensor]
    order_state: tuple[Any, ...]
    generator_state: Tensor
    stack: tuple[int, ...]
    history: tuple[dict[str, Any], ...]
    reports: tuple[DensifyReport, ...]
    extent: float


def save_snapshot(snapshot: TrainSnapshot, path: str | os.PathLike[str]) -> Path:
    """Write `snapshot` atomically: a reader sees the previous snapshot or this one, whole."""
    payload = {**asdict(snapshot), "reports": [asdict(r) for r in snapshot.reports], "format": SNAPSHOT_FORMAT}
    return atomic_write_with(path, lambda tmp: torch.save(payload, tmp))


def load_snapshot(path: str | os.PathLike[str], fingerprint: str) -> TrainSnapshot | None:
    """The snapshot at `path` if there is one of this run (`fingerprint`), else None."""
    path = Path(path)
    if not path.is_file():
        return None
    payload = torch.load(path, map_location="cpu", weights_only=True)
    if payload.get("format") != SNAPSHOT_FORMAT or payload.get("fingerprint") != fingerprint:
        return None
    payload.pop("format")
    payload["reports"] = tuple(DensifyReport(**r) for r in payload["reports"])
    payload["order_state"] = _as_tuples(payload["order_state"])
    payload["stack"] = tuple(payload["stack"])
    payload["history"] = tuple(payload["history"])
    return TrainSnapshot(**payload)


def _as_tuples(value: Any) -> Any:
    """random.setstate wants the nested tuples getstate gave; a round trip may return lists."""
    return tuple(_as_tuples(v) for v in value) if isinstance(value, list | tuple) else value
