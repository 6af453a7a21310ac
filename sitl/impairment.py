"""Link impairments at the bridge: loss, delay, jitter, duplication, reordering, a cut.

They act on the controller link in both directions (state out, commands in), in
wall-clock time, so they belong to the real-time mode (in lockstep the bridge
would just wait). Seeded: the same seed drops the same datagrams.
"""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import dataclass
from typing import Any

KEYS = ("loss_pct", "delay_s", "jitter_s", "duplicate_pct", "reorder_pct", "cut_after_s",
        "seed")


@dataclass(frozen=True, slots=True)
class ImpairmentConfig:
    loss_pct: float = 0.0  # each datagram is dropped with this probability (%)
    delay_s: float = 0.0  # fixed one-way delay
    jitter_s: float = 0.0  # plus a uniform random delay in [0, jitter_s]
    duplicate_pct: float = 0.0  # delivered twice (each copy with its own delay)
    reorder_pct: float = 0.0  # held back by one more delay + jitter + 10 ms
    cut_after_s: float | None = None  # sim time from which nothing gets through
    seed: int = 0

    @property
    def active(self) -> bool:
        return any((self.loss_pct, self.delay_s, self.jitter_s, self.duplicate_pct,
                    self.reorder_pct)) or self.cut_after_s is not None

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str) -> ImpairmentConfig:
        unknown = sorted(set(d) - set(KEYS))
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {unknown}; expected any of {list(KEYS)}")
        values: dict[str, Any] = {}
        for k in KEYS:
            if k not in d or (k == "cut_after_s" and d[k] is None):
                continue
            v = d[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0:
                raise ValueError(f"{where}: key '{k}' must be a finite number >= 0, got {v!r}")
            if k.endswith("_pct") and v > 100:
                raise ValueError(f"{where}: key '{k}' is a percentage, got {v!r}")
            values[k] = int(v) if k == "seed" else float(v)
        return cls(**values)


class LinkImpairment:
    def __init__(self, config: ImpairmentConfig) -> None:
        self.config = config
        self._rng = random.Random(config.seed)
        self._queue: list[tuple[float, int, Any]] = []
        self._seq = 0
        self.counters = {"dropped": 0, "cut": 0, "duplicated": 0, "reordered": 0, "passed": 0}

    def _push(self, due: float, item: Any) -> None:
        heapq.heappush(self._queue, (due, self._seq, item))
        self._seq += 1

    def schedule(self, item: Any, now: float, sim_t_s: float) -> None:
        c, rng = self.config, self._rng
        if c.cut_after_s is not None and sim_t_s >= c.cut_after_s:
            self.counters["cut"] += 1
            return
        if rng.random() * 100 < c.loss_pct:
            self.counters["dropped"] += 1
            return
        copies = 2 if rng.random() * 100 < c.duplicate_pct else 1
        self.counters["duplicated"] += copies - 1
        for _ in range(copies):
            delay = c.delay_s + rng.uniform(0.0, c.jitter_s)
            if rng.random() * 100 < c.reorder_pct:
                delay += c.delay_s + c.jitter_s + 0.010
                self.counters["reordered"] += 1
            self._push(now + delay, item)

    def due(self, now: float) -> list[Any]:
        out = []
        while self._queue and self._queue[0][0] <= now:
            out.append(heapq.heappop(self._queue)[2])
        self.counters["passed"] += len(out)
        return out

    def next_due(self) -> float | None:
        return self._queue[0][0] if self._queue else None
