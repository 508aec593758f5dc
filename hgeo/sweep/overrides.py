"""Dotted-key overrides of a parsed TOML table (`{"traffic.vehicles": 40}` into `[traffic] vehicles`).

The sweep applies each factor value to the base scene's table with `apply`, writes the result as a
scene file and lets simdata's scene reader validate it; this module knows nothing of the schema.
"""

from __future__ import annotations

import copy


def apply(table: dict, overrides: dict) -> dict:
    """A deep copy of `table` with every `{"a.b.c": value}` of `overrides` set (sub-tables created).

    Raises:
        ValueError: a key runs through a value that is not a table (`"road.lanes.x"` with `lanes = 2`).
    """
    out = copy.deepcopy(table)
    for key, value in overrides.items():
        *parents, leaf = key.split('.')
        node = out
        for i, part in enumerate(parents):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f'{key}: {".".join(parents[:i + 1])} is a value, not a table')  # noqa: TRY004 - bad input
        node[leaf] = copy.deepcopy(value)
    return out
