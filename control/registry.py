"""Building a registered component (controller, predictor) by name, in one place."""

from __future__ import annotations

from typing import Any, Mapping

from amc.control.validate import ControlConfigError

__all__ = ["build_registered"]


def build_registered(kind: str, registry: Mapping[str, Any], name: str, params: Mapping[str, Any], ctx: Any) -> Any:
    """`registry[name].build(registry[name].config_type(**params), ctx)`, with ControlConfigError
    naming `kind` for an unknown name and `kind.name` for parameters the config type rejects."""
    if name not in registry:
        raise ControlConfigError(kind, name, f"must be one of {', '.join(registry)}")
    info = registry[name]
    try:
        cfg = info.config_type(**dict(params))
    except TypeError as exc:
        raise ControlConfigError(f"{kind}.{name}", dict(params), f"unknown or missing parameter ({exc})") from exc
    return info.build(cfg, ctx)
