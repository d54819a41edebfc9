"""The detector's decision layer: moving averages (Table 3) and the judgement of Table 1.

* :class:`Window` -- a moving average over the last n samples, also the integrals over the
  window T of the adaptive bounds, eqs. (38)-(39);
* :func:`decide` -- Table 1 with its pull-back, and the isolation of a rotor.
"""
from __future__ import annotations

__all__ = ["Window", "decide"]


class Window:
    """Moving average over the last n samples (a ring buffer with a running sum)."""

    __slots__ = ("buf", "pos", "total", "n")

    def __init__(self, n: int, fill: float):
        self.n = n
        self.buf = [fill] * n
        self.pos = 0
        self.total = fill * n

    def push(self, v: float) -> float:
        """Add ``v``, drop the oldest sample; the mean of the last n."""
        old = self.buf[self.pos]
        self.buf[self.pos] = v
        self.pos = (self.pos + 1) % self.n
        self.total += v - old
        return self.total / self.n

    def state(self) -> list:
        return [self.n, list(self.buf), self.pos, self.total]

    @classmethod
    def from_state(cls, s) -> "Window":
        w = cls(int(s[0]), 0.0)
        w.buf = [float(v) for v in s[1]]
        w.pos = int(s[2])
        w.total = float(s[3])
        return w


def decide(fault: int, rotor: int, normal_time: float, flag1: int, flag2: int, alpha_hat,
           dt: float, pullback: float, isolation_threshold: float,
           isolation_margin: float = 0.0):
    """Table 1 and the isolation rule: the next (fault, rotor, normal_time, cleared).

    A flag at 0 sets the decision to fault; both flags at 1 for ``pullback`` seconds clear it
    (``cleared`` tells the caller to reset the flag history). While the decision says fault and
    no rotor is isolated yet, the rotor with the largest estimate is isolated once that estimate
    reaches ``isolation_threshold`` and leads every other estimate by at least
    ``isolation_margin`` (the paper: "take the biggest component of the estimated fault"; the
    margin tells one rotor's loss from a gust, which moves two or more estimates together); it
    stays isolated until the decision is cleared.
    """
    cleared = False
    if fault == 0:
        if flag1 == 0 or flag2 == 0:
            fault, normal_time = 1, 0.0
    elif flag1 == 1 and flag2 == 1:
        normal_time += dt
        if normal_time >= pullback - 1e-9 * dt:
            fault, rotor, normal_time, cleared = 0, 0, 0.0, True
    else:
        normal_time = 0.0
    if fault == 1 and rotor == 0:
        best = max(range(4), key=lambda i: alpha_hat[i])
        top = alpha_hat[best]
        if top >= isolation_threshold and all(
                top - alpha_hat[i] >= isolation_margin for i in range(4) if i != best):
            rotor = best + 1
    return fault, rotor, normal_time, cleared
