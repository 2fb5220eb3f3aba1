"""The receiving end of a link as cohort's agent sees it: the loss model's drop rule,
its delay line, and the realtime link timeout (``topology/src/faults.rs``,
``engine/src/freshness.rs``).

A drop is a pure function of ``(seed, tick, link)`` (a hash, not a random stream), so a
foreign agent that uses these functions drops exactly the samples cohort's agent drops.
"""

from __future__ import annotations

from collections import deque
from typing import Deque, Generic, Optional, Tuple, TypeVar

T = TypeVar("T")

_MASK = (1 << 64) - 1
#: Domain separation of the loss model's draws ("loss-dro").
DROPS = 0x6C6F_7373_2D64_726F


def mix(z: int) -> int:
    """SplitMix64's finaliser on 64-bit words."""
    z = (z + 0x9E37_79B9_7F4A_7C15) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58_476D_1CE4_E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D0_49BB_1331_11EB) & _MASK
    return z ^ (z >> 31)


def loss_uniform(seed: int, tick: int, receiver: int, sender: int) -> float:
    """A number in ``[0, 1)``: the top 53 bits of
    ``mix(mix(mix(seed ^ DROPS) ^ tick) ^ (receiver << 32 | sender))`` times ``2^-53``."""
    h = mix(mix(mix((seed ^ DROPS) & _MASK) ^ tick) ^ ((receiver << 32) | sender))
    return float(h >> 11) * (1.0 / float(1 << 53))


def dropped(seed: int, tick: int, receiver: int, sender: int, p: float) -> bool:
    """Whether the sample due at ``tick`` on ``receiver <- sender`` is dropped."""
    return p > 0.0 and loss_uniform(seed, tick, receiver, sender) < p


class LossyLink(Generic[T]):
    """The receiving end of one link: samples in flight and the one held.

    Per :meth:`step` at tick ``k``: a link in force carries the sender's newest sample,
    stamped with its tick ``s``, into the delay line; it is due at ``s + delay`` and
    arrives then unless :func:`dropped` (decided at ``s + delay``); the receiver uses the
    last sample that arrived and holds it through drops. A link not in force is absent:
    it forgets its held sample, and a sample falling due while it is absent is lost.
    """

    def __init__(self, receiver: int, sender: int, delay: int, drop: float) -> None:
        self.receiver = receiver
        self.sender = sender
        self.delay = delay
        self.drop = drop
        self.in_flight: Deque[Tuple[int, T]] = deque()
        self.last_sent: Optional[int] = None
        self.held: Optional[T] = None
        self.dropped = 0

    def step(self, seed: int, k: int, sent: Optional[Tuple[int, T]]) -> Optional[T]:
        present = sent is not None
        if sent is not None and (self.last_sent is None or sent[0] > self.last_sent):
            self.in_flight.append(sent)
            self.last_sent = sent[0]
        d = self.delay
        while self.in_flight and self.in_flight[0][0] + d <= k:
            tick, value = self.in_flight.popleft()
            if not present:
                continue
            if dropped(seed, tick + d, self.receiver, self.sender, self.drop):
                self.dropped += 1
            else:
                self.held = value
        if not present:
            self.held = None
        return self.held


def fresh(max_age_ticks: int, stamp: int, now: int) -> bool:
    """Whether a sample of tick ``stamp`` may be used at tick ``now`` (one from the
    future, its producer's clock ahead, is fresh)."""
    return max(now - stamp, 0) <= max_age_ticks
