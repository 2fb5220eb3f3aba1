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
* :class:`NovelLaw`: the novel distributed law, Thm 4.8-4.10, on a kinematic unicycle,
  with the boundary layer on both sign terms or without (``boundary_layer = 0``).
* :class:`LookAheadLaw`: the look-ahead-point law (docs/control-laws.md §14) of a unicycle
  or a car, with the car's turning-radius floor (L.4).

The collision-avoidance filter of ``[safety]`` is :mod:`cohort.safety` (the agent puts a
law's command through it when the contract turns it on).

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


def saturate(x: float, phi: float) -> float:
    """The boundary-layer sign: ``clamp(x / phi, -1, 1)``; ``phi <= 0`` (or not finite)
    is :func:`sign`."""
    if phi > 0.0 and math.isfinite(phi):
        r = x / phi
        if r < -1.0:
            return -1.0
        if r > 1.0:
            return 1.0
        return r
    return sign(x)


class SlidingEstimator:
    """(3.8): ``ds/dt = -e - p sign(e)``, advanced by forward Euler; starts at 0."""

    def __init__(self, p: float) -> None:
        self.value = 0.0
        self.p = p

    def rate(self, e: float) -> float:
        return -e - self.p * sign(e)

    def rate_layered(self, e: float, layer: float) -> float:
        """(3.8) with :func:`saturate` for the sign; ``layer = 0`` is :meth:`rate`."""
        return -e - self.p * saturate(e, layer)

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
    Broadcasts ``[zeta1, z2, 0, 0]``; records ``zeta1``. ``boundary_layer > 0`` replaces
    both sign terms by :func:`saturate` (docs/control-laws.md §7.1)."""

    def __init__(
        self,
        alpha1: float,
        ku: float,
        rho1: float,
        rho2: float,
        offset: Tuple[float, float],
        boundary_layer: float = 0.0,
    ) -> None:
        self.alpha1 = alpha1
        self.ku = ku
        self.zeta1 = SlidingEstimator(rho1)
        self.rho2 = rho2
        self.offset = offset
        self.boundary_layer = boundary_layer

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
        layer = self.boundary_layer
        dzeta1 = self.zeta1.rate_layered(e_zeta, layer)
        du1 = -alpha1 * u1 + dzeta1
        dz3 = -ku * u1 * u1 * z3 + u1 * z2
        e_z2 = e_j(
            z2,
            1,
            neighbours,
            leader,
            lead.q[1] + ku * lead.u1 * lead.q[2] if lead else None,
        )
        u2 = -e_z2 - self.rho2 * saturate(e_z2, layer) - ku * (du1 * z3 + u1 * dz3)
        command = from_chained_velocity(u1, u2, z3)
        self.zeta1.advance(dzeta1, dt)
        return command


class LookAheadLaw:
    """The look-ahead-point law (docs/control-laws.md §14, ``agents/src/lookahead.rs``):
    the point ``xi = p + L (cos th, sin th) - delta`` follows the first-order
    consensus-tracking velocity ``u`` (L.3), ``(v, w)`` from the inverse of (L.2), and with
    ``turn_radius = r_min > 0`` (a car) the floor ``v >= r_min |w|`` (L.4). Broadcasts
    ``[xi_x, xi_y, u_x, u_y]`` (``u`` of the previous tick); records nothing."""

    def __init__(
        self, distance: float, gain: float, turn_radius: float, offset: Tuple[float, float]
    ) -> None:
        self.distance = distance
        self.gain = gain
        self.turn_radius = turn_radius
        self.offset = offset
        self.rate = (0.0, 0.0)

    def point(self, own: np.ndarray) -> Tuple[float, float]:
        th = float(own[2])
        s, c = math.sin(th), math.cos(th)
        l = self.distance
        return (
            float(own[0]) + l * c - self.offset[0],
            float(own[1]) + l * s - self.offset[1],
        )

    def broadcast(self, own: np.ndarray) -> Broadcast:
        xi = self.point(own)
        return (xi[0], xi[1], self.rate[0], self.rate[1])

    def extras(self) -> List[float]:
        return []

    def step(
        self,
        own: np.ndarray,
        leader: Optional[LeaderLink],
        neighbours: Sequence[Neighbour],
        dt: float,
    ) -> Tuple[float, float]:
        xi = self.point(own)
        gamma = self.gain
        l = self.distance
        weight = 0.0
        sum0, sum1 = 0.0, 0.0

        def term(a: float, xj: Tuple[float, float], rate: Tuple[float, float]) -> None:
            nonlocal weight, sum0, sum1
            weight += a
            sum0 += a * (rate[0] - gamma * (xi[0] - xj[0]))
            sum1 += a * (rate[1] - gamma * (xi[1] - xj[1]))

        for n in neighbours:
            v = n.values
            term(n.weight, (v[0], v[1]), (v[2], v[3]))
        if leader is not None:
            x0, y0, th0 = leader.sample.pose
            v0, w0 = leader.sample.vel
            s0, c0 = math.sin(th0), math.cos(th0)
            # xi0 = p0 + L e(th0), dxi0 = v0 e(th0) + L w0 e_perp(th0).
            term(
                leader.weight,
                (x0 + l * c0, y0 + l * s0),
                (v0 * c0 - l * w0 * s0, v0 * s0 + l * w0 * c0),
            )
        # No link in force: no reference, stand still.
        u = (sum0 / weight, sum1 / weight) if weight > 0.0 else (0.0, 0.0)
        self.rate = u
        th = float(own[2])
        s, c = math.sin(th), math.cos(th)
        v = c * u[0] + s * u[1]
        w = (c * u[1] - s * u[0]) / l
        if self.turn_radius > 0.0:
            # f64::max: the larger, the other one when v is NaN.
            floor = self.turn_radius * abs(w)
            return (floor if (floor > v or v != v) else v, w)
        return (v, w)


def law_for(
    law: Dict[str, object], offset: Tuple[float, float], turn_radius: float = 0.0
):
    """The reference law of a contract's ``[law]`` table, or ``ValueError``;
    ``turn_radius`` is the contract's (the look-ahead law's floor)."""
    kind = law.get("kind")
    if kind == "first-order":
        return FirstOrderLaw(float(law["p"]))  # type: ignore[arg-type]
    if kind == "novel":
        if law.get("torque") is not None:
            raise ValueError("the reference novel law is the kinematic one (no [law.torque])")
        return NovelLaw(
            float(law["alpha1"]),  # type: ignore[arg-type]
            float(law["ku"]),  # type: ignore[arg-type]
            float(law["rho1"]),  # type: ignore[arg-type]
            float(law["rho2"]),  # type: ignore[arg-type]
            offset,
            float(law.get("boundary_layer", 0.0)),  # type: ignore[arg-type]
        )
    if kind == "look-ahead":
        return LookAheadLaw(
            float(law["distance"]),  # type: ignore[arg-type]
            float(law["gain"]),  # type: ignore[arg-type]
            turn_radius,
            offset,
        )
    raise ValueError(
        f"no reference law for kind {kind!r} (first-order, novel and look-ahead are provided)"
    )
