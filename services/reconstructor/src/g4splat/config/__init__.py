"""One configuration tree for the whole pipeline, with named presets.

Each stage owns its section model (in its own package, as `config.py`); this package composes
them (`pipeline.PipelineConfig`) and holds the one registry of presets (`presets.py`).
"""

from g4splat.config.pipeline import PipelineConfig
from g4splat.config.presets import resolve_config

__all__ = ["PipelineConfig", "resolve_config"]
