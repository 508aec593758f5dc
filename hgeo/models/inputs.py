"""What the model, the matcher and the criterion read of a batch: a ``hgeo.data.Batch`` or a dict of its fields."""

from __future__ import annotations

from typing import Any


def batch_field(batch: Any, name: str):
    """``batch[name]`` of a dict, ``batch.name`` of a ``Batch``."""
    return batch[name] if isinstance(batch, dict) else getattr(batch, name)


def optional_batch_field(batch: Any, name: str):
    """``batch_field``, or None where the batch does not carry ``name`` (e.g. ``Batch.lane_groups``)."""
    return batch.get(name) if isinstance(batch, dict) else getattr(batch, name, None)


__all__ = ["batch_field", "optional_batch_field"]
