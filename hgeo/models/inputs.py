"""What the model, the matcher and the criterion read of a batch: a ``hgeo.data.Batch`` or a dict of its fields."""

from __future__ import annotations

from typing import Any


def batch_field(batch: Any, name: str):
    """``batch[name]`` of a dict, ``batch.name`` of a ``Batch``."""
    return batch[name] if isinstance(batch, dict) else getattr(batch, name)


__all__ = ["batch_field"]
