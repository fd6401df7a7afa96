"""The registry of presets: per section, the fields a preset changes from the paper defaults."""

from __future__ import annotations

from typing import Any

from g4splat_shared.enums import Preset

from g4splat.config.pipeline import PipelineConfig

PRESETS: dict[Preset, dict[str, Any]] = {
    Preset.PAPER: {},
    Preset.CPU: {},
    Preset.TEST: {},
}


def _merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def resolve_config(preset: Preset | str, overrides: dict[str, Any] | None = None) -> PipelineConfig:
    """The paper defaults, then the preset's changes, then the caller's `overrides`.

    Args:
        preset: a `Preset` or its value.
        overrides: nested {section: {field: value}} applied last.
    Raises:
        ValueError: unknown preset; pydantic.ValidationError: unknown or invalid field.
    """
    preset = Preset(preset)
    data = _merge(PRESETS[preset], overrides or {})
    return PipelineConfig.model_validate(data)
