"""Numbers in messages and tables: one formatter for a value that may be missing."""
from __future__ import annotations

import math

__all__ = ["fmt"]


def fmt(value, spec: str = ".3f", unit: str = "", missing: str = "-") -> str:
    """``value`` formatted with ``spec`` (and `` unit``), or ``missing`` for None or a
    non-finite number."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return missing
    return f"{value:{spec}}" + (f" {unit}" if unit else "")
