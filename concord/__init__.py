"""The ``concord`` command: the top floor that wires mission, sitl and gcs together.

For notebooks: ``concord.open_run(path)`` and ``concord.open_sweep(path)`` read a run
folder or a sweep folder as pandas DataFrames (:mod:`concord.runs`; imported on first use,
so the command does not pay for pandas).
"""

from __future__ import annotations

from typing import Any

__all__ = ["open_run", "open_sweep"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from concord import runs

        return getattr(runs, name)
    raise AttributeError(f"module 'concord' has no attribute {name!r}")
