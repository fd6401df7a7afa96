"""Enumerations used across the CLI, the API, the workers and the manifest."""

from enum import Enum


class Method(str, Enum):
    """Which pipeline runs: the paper's baseline and ablation rows."""

    TWO_DGS = "2dgs"
    MATCHA = "matcha"
    PM = "pm"
    GP = "gp"
    PM_GP = "pm_gp"
    G4SPLAT = "g4splat"


class Preset(str, Enum):
    """Compute budget (iterations, resolutions, grid sizes), independent of the method."""

    PAPER = "paper"
    CPU = "cpu"
    TEST = "test"


class InpainterBackend(str, Enum):
    """Which model completes the unseen parts of novel views."""

    OPENCV = "opencv"
    MOCK = "mock"
    SEE3D = "see3d"
    VIEWCRAFTER = "viewcrafter"
    SEVA = "seva"
    DIFFUSERS = "diffusers"


class StageStatus(str, Enum):
    PENDING = "pending"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    SKIPPED = "skipped"
