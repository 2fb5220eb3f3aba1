"""Reference laws written to reproduce cohort's Rust agents bit for bit.

IEEE-754 doubles give the same result for the same operations in the same order, so each
expression here is written in exactly the order (and grouping) of the Rust code in
``agents/src``; the transcendental functions are the C library's (``math.sin`` and
``math.cos`` call the same libm as Rust's ``f64::sin_cos`` on Linux), never numpy's own
vectorised ones. numpy is used where it cannot change a bit: as the container of a
vehicle's state.

* :func:`sign`, :func:`disagreement` and :class:`SlidingEstimator`: the consensus
  primitives (sliding-mode estimator (3.8), forward Euler).
* :class:`FirstOrderLaw`: Example 3.1, (3.8).
* :class:`NovelLaw`: the novel distributed law, Thm 4.8-4.10, on a kinematic unicycle.

A law has ``broadcast(own)`` (four floats, a function of the own state only), ``extras()``
(the recorded internal values at ``t_k``, before the step) and ``step(own, leader,
neighbours, dt)`` (the command; then its internal states advance by one control period).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

Broadcast = Tuple[float, float, float, float]


def sign(x: float) -> float:
    """The sign with ``sign(0) = 0`` (and ``sign(NaN) = 0``), not ``copysign``."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


def disagreement(
    own: float, neighbours: Iterable[Tuple[float, float]], leader: Optional[Tuple[float, float]]
) -> float:
    """``e_j = sum_i a_ji (s_j - s_i) + b_j (s_j - s0)``: from 0.0, each neighbour term in
    ascending sender id, the leader term last (floating-point addition is not
    associative: this order is part of the contract)."""
    e = 0.0
    for weight, value in neighbours:
        e += weight * (own - value)
    if leader is not None:
        weight, value = leader
        e += weight * (own - value)
    return e


class SlidingEstimator:
    """(3.8): ``ds/dt = -e - p sign(e)``, advanced by forward Euler; starts at 0."""

    def __init__(self, p: float) -> None:
        self.value = 0.0
        self.p = p

    def rate(self, e: float) -> float:
        return -e - self.p * sign(e)

    def advance(self, rate: float, dt: float) -> None:
        self.value += dt * rate


@dataclass(frozen=True)
class LeaderSample:
    """The leader at ``t_k``: ``pose [x, y, theta]``, ``vel [v, w]``, ``acc [dv, dw]`` (a
    scalar leader: ``s0``, ``ds0/dt``, ``d2 s0/dt2`` in the first slots)."""

    t: float
    pose: Tuple[float, float, float]
    vel: Tuple[float, float]
    acc: Tuple[float, float]


@dataclass(frozen=True)
class LeaderLink:
    """The leader link in force: ``b_j > 0`` and the sample it carries."""

    weight: float
    sample: LeaderSample


@dataclass(frozen=True)
class Neighbour:
    """A link in force: ``a_ji`` and ``i``'s broadcast of this tick."""

    weight: float
    values: Broadcast


def e_j(
    own: float,
    slot: int,
    neighbours: Sequence[Neighbour],
    leader: Optional[LeaderLink],
    leader_value: Optional[float],
) -> float:
    """``e_j`` of the quantity in broadcast slot ``slot``; the leader term is present iff
    the link is and its value is given."""
    lead = None
    if leader is not None and leader_value is not None:
        lead = (leader.weight, leader_value)
    return disagreement(own, ((n.weight, n.values[slot]) for n in neighbours), lead)


# The chained form of a unicycle, (4.12)-(4.14).


def to_chained(x: float, y: float, th: float, px: float, py: float) -> Tuple[float, float, float]:
    s, c = math.sin(th), math.cos(th)
    dx, dy = x - px, y - py
    return (th, dx * c + dy * s, dx * s - dy * c)


def to_chained_velocity(v: float, w: float, q3: float) -> Tuple[float, float]:
    return (w, v - q3 * w)


def from_chained_velocity(u1: float, u2: float, q3: float) -> Tuple[float, float]:
    return (q3 * u1 + u2, u1)


@dataclass(frozen=True)
class LeaderChained:
    """The leader in chained coordinates (zero offset): ``q0``, ``u10 = w0``,
    ``u20 = v0 - q30 w0``."""

    q: Tuple[float, float, float]
    u1: float
    u2: float

    @staticmethod
    def from_sample(s: LeaderSample) -> "LeaderChained":
        q = to_chained(s.pose[0], s.pose[1], s.pose[2], 0.0, 0.0)
        u1, u2 = to_chained_velocity(s.vel[0], s.vel[1], q[2])
        return LeaderChained(q, u1, u2)


class FirstOrderLaw:
    """Example 3.1: ``u_j = -e_j(s) - p sign(e_j(s))`` (3.8); broadcasts ``[s, 0, 0, 0]``."""

    def __init__(self, p: float) -> None:
        self.p = p

    def broadcast(self, own: np.ndarray) -> Broadcast:
        return (float(own[0]), 0.0, 0.0, 0.0)

    def extras(self) -> List[float]:
        return []

    def step(
        self,
        own: np.ndarray,
        leader: Optional[LeaderLink],
        neighbours: Sequence[Neighbour],
        dt: float,
    ) -> Tuple[float, float]:
        s = float(own[0])
        e = e_j(s, 0, neighbours, leader, leader.sample.pose[0] if leader else None)
        return (-e - self.p * sign(e), 0.0)


class NovelLaw:
    """The novel law (Thm 4.8-4.10) on a kinematic unicycle: an estimator ``zeta1`` of
    ``zeta10 = u10 + alpha1 z10`` (4.55), ``u1 = -alpha1 z1 + zeta1`` (4.53-4.54),
    ``z2 = q2 + ku u1 z3`` (4.42) and the ``z2`` consensus (4.56)-(4.57).
    Broadcasts ``[zeta1, z2, 0, 0]``; records ``zeta1``."""

    def __init__(
        self, alpha1: float, ku: float, rho1: float, rho2: float, offset: Tuple[float, float]
    ) -> None:
        self.alpha1 = alpha1
        self.ku = ku
        self.zeta1 = SlidingEstimator(rho1)
        self.rho2 = rho2
        self.offset = offset

    def _own(self, own: np.ndarray) -> Tuple[Tuple[float, float, float], float, float]:
        q = to_chained(float(own[0]), float(own[1]), float(own[2]), self.offset[0], self.offset[1])
        u1 = -self.alpha1 * q[0] + self.zeta1.value
        z2 = q[1] + self.ku * u1 * q[2]
        return q, u1, z2

    def broadcast(self, own: np.ndarray) -> Broadcast:
        _, _, z2 = self._own(own)
        return (self.zeta1.value, z2, 0.0, 0.0)

    def extras(self) -> List[float]:
        return [self.zeta1.value]

    def step(
        self,
        own: np.ndarray,
        leader: Optional[LeaderLink],
        neighbours: Sequence[Neighbour],
        dt: float,
    ) -> Tuple[float, float]:
        alpha1, ku = self.alpha1, self.ku
        q, u1, z2 = self._own(own)
        z3 = q[2]
        lead = LeaderChained.from_sample(leader.sample) if leader else None
        e_zeta = e_j(
            self.zeta1.value,
            0,
            neighbours,
            leader,
            lead.u1 + alpha1 * lead.q[0] if lead else None,
        )
        dzeta1 = self.zeta1.rate(e_zeta)
        du1 = -alpha1 * u1 + dzeta1
        dz3 = -ku * u1 * u1 * z3 + u1 * z2
        e_z2 = e_j(
            z2,
            1,
            neighbours,
            leader,
            lead.q[1] + ku * lead.u1 * lead.q[2] if lead else None,
        )
        u2 = -e_z2 - self.rho2 * sign(e_z2) - ku * (du1 * z3 + u1 * dz3)
        command = from_chained_velocity(u1, u2, z3)
        self.zeta1.advance(dzeta1, dt)
        return command


def law_for(law: Dict[str, object], offset: Tuple[float, float]):
    """The reference law of a contract's ``[law]`` table, or ``ValueError``."""
    kind = law.get("kind")
    if kind == "first-order":
        return FirstOrderLaw(float(law["p"]))  # type: ignore[arg-type]
    if kind == "novel":
        if law.get("torque") is not None:
            raise ValueError("the reference novel law is the kinematic one (no [law.torque])")
        if float(law.get("boundary_layer", 0.0)) != 0.0:  # type: ignore[arg-type]
            raise ValueError("the reference novel law is the pure-sign one (boundary_layer = 0)")
        return NovelLaw(
            float(law["alpha1"]),  # type: ignore[arg-type]
            float(law["ku"]),  # type: ignore[arg-type]
            float(law["rho1"]),  # type: ignore[arg-type]
            float(law["rho2"]),  # type: ignore[arg-type]
            offset,
        )
    raise ValueError(f"no reference law for kind {kind!r} (first-order and novel are provided)")
