"""A realtime agent's timing report: what its loop and its inputs did, in the format of
cohort's own processes (one entry of ``latency.json``'s ``processes``), so that the run's
latency table and ``summary.json`` list a foreign agent next to cohort's.

The launcher names the file in the contract (``timing_report``) and merges it into
``latency.json`` at the end of the run; a report that is missing is listed as such
(``missing_reports``). Figures are in microseconds, as cohort's: lateness of each wake-up
past its deadline (the jitter), time between wake-ups, deadline misses, stalls, and per
link the age of each sample when it was used.
"""

from __future__ import annotations

import json
import math
import os
from typing import Dict, List, Optional

# A gap between wake-ups this long (and longer than three periods) is a stall, as cohort's.
STALL_NS = 10_000_000
# How many stalls a report lists at most (the longest ones).
MAX_STALLS = 200


def figures(values_us: List[int]) -> Dict[str, object]:
    """count, p50, p99, p99.9, max (the value at or below which that share of the
    samples lies) and mean, as cohort's histograms give them."""
    if not values_us:
        return {"count": 0, "p50_us": 0, "p99_us": 0, "p999_us": 0, "max_us": 0, "mean_us": 0.0}
    v = sorted(values_us)

    def q(p: float) -> int:
        return v[max(0, math.ceil(p * len(v)) - 1)]

    return {
        "count": len(v),
        "p50_us": q(0.5),
        "p99_us": q(0.99),
        "p999_us": q(0.999),
        "max_us": v[-1],
        "mean_us": sum(v) / len(v),
    }


class LoopTimer:
    """Measures one periodic loop and the samples it uses; :meth:`write` the report."""

    def __init__(self, role: str, rate_hz: float, origin_ns: int) -> None:
        self.role = role
        self.rate_hz = rate_hz
        self.origin_ns = origin_ns
        self.period_ns = 1e9 / rate_hz
        self.lateness: List[int] = []
        self.periods: List[int] = []
        self.stalls: List[Dict[str, float]] = []
        self.longest_ns = 0
        self.last_wake: Optional[int] = None
        self.ages: Dict[str, List[int]] = {}
        self.lost: Dict[str, int] = {}

    def wake(self, now_ns: int, deadline_ns: int) -> None:
        """A wake-up at ``now_ns`` for ``deadline_ns``."""
        self.lateness.append(max(0, now_ns - deadline_ns) // 1000)
        if self.last_wake is not None:
            gap = now_ns - self.last_wake
            self.periods.append(gap // 1000)
            self.longest_ns = max(self.longest_ns, gap)
            if gap > STALL_NS and gap > 3 * self.period_ns:
                t = (self.last_wake - self.origin_ns) / 1e9
                self.stalls.append({"t": t, "length_ms": gap / 1e6})
        self.last_wake = now_ns

    def link(self, name: str, age_ns: Optional[int], used: bool) -> None:
        """A sample of link ``name`` (``sender -> receiver``) at use: its age (``None``:
        none yet) and whether it was used or left out as too old."""
        if age_ns is not None:
            self.ages.setdefault(name, []).append(max(0, age_ns) // 1000)
        if not used:
            self.lost[name] = self.lost.get(name, 0) + 1
        else:
            self.lost.setdefault(name, 0)

    def report(self, misses: int, sched: Dict[str, object], notes: Dict[str, int]) -> dict:
        stalls = sorted(self.stalls, key=lambda s: -s["length_ms"])[:MAX_STALLS]
        return {
            "role": self.role,
            "rate_hz": self.rate_hz,
            "loops": len(self.lateness),
            "deadline_misses": misses,
            "longest_stall_us": self.longest_ns // 1000,
            "jitter": figures(self.lateness),
            "period": figures(self.periods),
            "sched": sched,
            "stalls": sorted(stalls, key=lambda s: s["t"]),
            "links": {
                name: {"age": figures(self.ages.get(name, [])), "lost": lost}
                for name, lost in self.lost.items()
            },
            "end_to_end": None,
            "notes": notes,
        }

    def write(self, path: str, misses: int, sched: Dict[str, object], notes: Dict[str, int]) -> None:
        """Writes the report to ``path``, whole or not at all (a rename)."""
        tmp = f"{path}.tmp{os.getpid()}"
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(self.report(misses, sched, notes), f, indent=2)
        os.replace(tmp, path)
