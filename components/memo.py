"""What a component computes from the step size alone, kept per step size.

The master's clock is an integer count of nanoseconds (t_k = (t0 + k dt) ns / 1e9), so the step
sizes it hands, t_{k+1} - t_k, differ from dt and from each other in their last bits: at 1 ms
over a 30 s flight there are 14 distinct values, and the size changes at 2 steps of 3. A cache
of the last size alone recomputed at most steps (the controller's gains, the sensors' drift
factors, the trajectory's transition matrix, the wind's turbulence factor). The values are a
function of the exact step size, computed by the same expressions, so a cache of every size
seen gives the same doubles as computing them at every step.
"""
from __future__ import annotations

from typing import Any, Callable

__all__ = ["StepMemo"]


class StepMemo(dict):
    """``{step size: what compute(step size) gave}``; cleared when it holds :attr:`LIMIT`
    sizes (a master that varies its step freely)."""

    LIMIT = 64

    def of(self, dt: float, compute: Callable[[float], Any]) -> Any:
        """``compute(dt)``, computed once per distinct ``dt``."""
        value = self.get(dt)
        if value is None:
            if len(self) >= self.LIMIT:
                self.clear()
            value = self[dt] = compute(dt)
        return value
