"""The decentralised collision-avoidance filter of ``[safety]`` (docs/safety.md), written to
reproduce ``agents/src/safety.rs`` bit for bit on a kinematic unicycle (4.1) and on a
car-like vehicle (4.2) with its steering actuator.

The law's command ``(v, w)`` goes through :meth:`SafetyFilter.filter` with the vehicles
the own sensor sample reports (``SensorSample.sensed``: each one's look-ahead point
relative to the own one, nearest first, as the plant computed it). The filter keeps the
nominal command if its exact one-step prediction (the plant's own RK4 step, the speed
limit applied as the plant will) keeps every pair's half of the barrier condition, else
projects it onto the half-planes of the linearised condition, enumerating the candidates
in the Rust code's order, tightening the half-planes that the exact check still fails by
twice the miss, for at most :data:`MAX_ROUNDS` rounds; then the vehicle stops.

On a car (the contract's ``safety.predicts`` is ``car_like``, its geometry and steering
actuator in ``safety.car``) the prediction is the car's own RK4 step, the wheel following
:func:`steering_command` through its rate-limited lag, and the look-ahead point's velocity
``v (e_th + (l tan(phi) / L) e_perp)`` has no ``w`` part: the projection changes ``v``
alone (the car brakes; ``w`` reaches its heading only through the wheel).

As in :mod:`cohort.laws`, every expression is evaluated in the order the Rust code
writes it (left to right, ``x.powi(2)`` as ``x * x``, no fused multiply-add), with the C
library's ``sin``, ``cos``, ``tan`` and ``atan``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

#: How many vehicles a sensor sample reports at most (the nearest ones).
MAX_SENSED = 16
#: Projection rounds with growing margins before the vehicle stops.
MAX_ROUNDS = 8

#: ``Command.filter``: the command is the law's (or the filter is off).
FILTER_IDLE = 0
#: ``Command.filter``: the filter changed the command.
FILTER_ACTIVE = 1
#: ``Command.filter``: no projection passed, the vehicle was stopped.
FILTER_STOPPED = 2

Vec2 = Tuple[float, float]


@dataclass(frozen=True)
class SpeedLimit:
    """The plant-side speed limit: ``|v| <= v_max``, ``|w| <= w_max``."""

    v_max: float
    w_max: float

    @staticmethod
    def from_contract(value) -> Optional["SpeedLimit"]:
        """From a contract's ``vehicle.speed_limit`` (``None``: no limit)."""
        if value is None:
            return None
        return SpeedLimit(float(value["v_max"]), float(value["w_max"]))


@dataclass(frozen=True)
class CarParams:
    """``[car]`` (``plant/src/model.rs``, ``CarParams``): ``wheelbase`` ``L`` (m),
    ``phi_max`` (rad), ``phi_rate_max`` (rad/s) and ``steer_lag`` (s, the time constant of
    the wheel's first-order lag)."""

    wheelbase: float
    phi_max: float
    phi_rate_max: float
    steer_lag: float

    @staticmethod
    def from_contract(value) -> "CarParams":
        """From a contract's ``vehicle.safety.car``."""
        return CarParams(
            float(value["wheelbase"]),
            float(value["phi_max"]),
            float(value["phi_rate_max"]),
            float(value["steer_lag"]),
        )


#: Below this speed (m/s) the car's steering command fades out (``STEER_FADE_SPEED``).
STEER_FADE_SPEED = 0.01


def _clamp(x: float, lo: float, hi: float) -> float:
    """``f64::clamp``: NaN passes."""
    if x < lo:
        x = lo
    if x > hi:
        x = hi
    return x


def steering_command(v: float, w: float, p: CarParams) -> float:
    """The steering angle the car's own controller asks for to realise ``(v, w)``:
    ``atan(w L v / (v^2 + v_f^2))`` clamped to ``[-phi_max, phi_max]``
    (``plant/src/model.rs``, ``steering_command``)."""
    f2 = STEER_FADE_SPEED * STEER_FADE_SPEED
    return _clamp(math.atan(w * p.wheelbase * v / (v * v + f2)), -p.phi_max, p.phi_max)


def clip_speed(u: Vec2, limit: SpeedLimit) -> Vec2:
    """Each component clamped to ``[-max, max]`` (NaN passes), as the plant does."""
    out = []
    for c, m in zip(u, (limit.v_max, limit.w_max)):
        if abs(c) > m:
            c = math.copysign(m, c)
        out.append(c)
    return (out[0], out[1])


def _dot(a: Vec2, b: Vec2) -> float:
    return a[0] * b[0] + a[1] * b[1]


def lookahead_point(x: Sequence[float], l: float) -> Vec2:
    """The point ``l`` ahead of a unicycle's axle."""
    return (x[0] + l * math.cos(x[2]), x[1] + l * math.sin(x[2]))


def _rk4(f, x0: Tuple[float, ...], dt: float) -> Tuple[float, ...]:
    """One RK4 step of ``dx/dt = f(x)`` in the order of ``plant/src/integrate.rs``."""
    n = len(x0)
    h2 = 0.5 * dt
    h6 = dt / 6.0
    k1 = f(x0)
    k2 = f(tuple(x0[i] + h2 * k1[i] for i in range(n)))
    k3 = f(tuple(x0[i] + h2 * k2[i] for i in range(n)))
    k4 = f(tuple(x0[i] + dt * k3[i] for i in range(n)))
    return tuple(x0[i] + h6 * (((k1[i] + 2.0 * k2[i]) + 2.0 * k3[i]) + k4[i]) for i in range(n))


def unicycle_rk4(x: Sequence[float], u: Vec2, dt: float) -> Tuple[float, float, float]:
    """``(x, y, th)`` after one RK4 step of the kinematic unicycle with ``u`` held
    (``plant/src/integrate.rs``, ``Model::Unicycle``; the other state slots have zero
    derivative and are left out)."""

    def f(s: Sequence[float]) -> Tuple[float, float, float]:
        v, w, th = u[0], u[1], s[2]
        return (v * math.cos(th), v * math.sin(th), w)

    out = _rk4(f, (x[0], x[1], x[2]), dt)
    return (out[0], out[1], out[2])


def car_rk4(
    x: Sequence[float], u: Vec2, dt: float, p: CarParams
) -> Tuple[float, float, float, float]:
    """``(x, y, th, phi)`` after one RK4 step of the car-like vehicle with ``u`` held
    (``Model::CarLike``): ``th' = v tan(phi) / L``, and the wheel follows
    :func:`steering_command` at ``clamp((phi_des - phi) / steer_lag, -phi_rate_max,
    phi_rate_max)``."""

    def f(s: Sequence[float]) -> Tuple[float, float, float, float]:
        v, w, th, phi = u[0], u[1], s[2], s[3]
        phi_des = steering_command(v, w, p)
        dphi = _clamp((phi_des - phi) / p.steer_lag, -p.phi_rate_max, p.phi_rate_max)
        return (v * math.cos(th), v * math.sin(th), v * math.tan(phi) / p.wheelbase, dphi)

    out = _rk4(f, (x[0], x[1], x[2], x[3]), dt)
    return (out[0], out[1], out[2], out[3])


class _Half:
    """A half-plane ``a . u >= b`` in ``(v, w)``."""

    __slots__ = ("a", "b")

    def __init__(self, a: Vec2, b: float) -> None:
        self.a = a
        self.b = b


def project(u0: Vec2, halves: Sequence[_Half]) -> Optional[Vec2]:
    """The Euclidean projection of ``u0`` onto the intersection of ``halves`` (``None``
    if empty): ``u0``, then each edge's foot, then each pair's vertex, the nearest
    feasible one winning (the first on a tie)."""

    def feasible(u: Vec2) -> bool:
        return all(_dot(h.a, u) >= h.b - 1e-12 * (1.0 + abs(h.b)) for h in halves)

    best: List[Optional[Tuple[Vec2, float]]] = [None]

    def consider(u: Vec2) -> None:
        dx, dy = u[0] - u0[0], u[1] - u0[1]
        d = dx * dx + dy * dy
        b = best[0]
        if math.isfinite(d) and (b is None or d < b[1]) and feasible(u):
            best[0] = (u, d)

    consider(u0)
    for h in halves:
        n2 = _dot(h.a, h.a)
        if n2 > 0.0:
            s = (h.b - _dot(h.a, u0)) / n2
            consider((u0[0] + s * h.a[0], u0[1] + s * h.a[1]))
    for m, g in enumerate(halves):
        for h in halves[m + 1 :]:
            det = g.a[0] * h.a[1] - g.a[1] * h.a[0]
            if det != 0.0:
                x = (g.b * h.a[1] - h.b * g.a[1]) / det
                y = (g.a[0] * h.b - h.a[0] * g.b) / det
                consider((x, y))
    return best[0][0] if best[0] is not None else None


@dataclass(frozen=True)
class SafetyFilter:
    """``[safety]``: ``distance`` ``D`` (m, axle to axle), ``gain`` ``gamma`` (1/s),
    ``radius`` (m, the sensor's) and ``lookahead`` ``l`` (m); ``limit`` is the plant's
    speed limit, which the prediction applies; ``car`` the car the filter protects
    (``None``: a kinematic unicycle)."""

    distance: float
    gain: float
    radius: float
    lookahead: float
    limit: Optional[SpeedLimit] = None
    car: Optional[CarParams] = None

    @staticmethod
    def from_contract(vehicle) -> Optional["SafetyFilter"]:
        """From a contract's vehicle part (``None`` when its ``safety`` is off: absent,
        null, or ``"filter": false``). ``ValueError`` for a plant it cannot predict, or a
        car without its parameters (``safety.car``)."""
        s = vehicle.get("safety")
        if s is None or not s.get("filter", True):
            return None
        predicts = s.get("predicts", "unicycle")
        car = None
        if predicts == "car_like":
            if s.get("car") is None:
                raise ValueError(
                    "the contract's safety filter predicts a car but gives no safety.car "
                    "(wheelbase, phi_max, phi_rate_max, steer_lag): a cohort too old for it"
                )
            car = CarParams.from_contract(s["car"])
        elif predicts != "unicycle":
            raise ValueError(f"no safety filter for a {predicts!r} plant (unicycle, car_like)")
        return SafetyFilter(
            float(s["distance"]),
            float(s["gain"]),
            float(s["radius"]),
            float(s["lookahead"]),
            SpeedLimit.from_contract(vehicle.get("speed_limit")),
            car,
        )

    def predict(self, own: Sequence[float], u: Vec2, dt: float) -> Tuple[float, ...]:
        """The state after holding ``u`` for ``dt`` as the plant computes it: the speed
        limit clips ``u``, then one RK4 step of the unicycle or the car
        (``Vehicle::predict``)."""
        limit = self.limit
        applied = clip_speed(u, limit) if limit is not None else u
        if self.car is None:
            return unicycle_rk4(own, applied, dt)
        return car_rk4(own, applied, dt, self.car)

    def point_velocity_along(self, own: Sequence[float], l: float, delta: Vec2) -> Vec2:
        """``(Delta . dp'/dv, Delta . dp'/dw)`` for the point ``l`` ahead of the axle
        (``Vehicle::point_velocity_along``): ``(Delta . e_th, l (Delta . e_perp))`` for the
        unicycle, ``(Delta . (e_th + (l tan(phi) / L) e_perp), 0)`` for the car."""
        s, c = math.sin(own[2]), math.cos(own[2])
        if self.car is None:
            return (_dot(delta, (c, s)), l * _dot(delta, (-s, c)))
        k = l * math.tan(own[3]) / self.car.wheelbase
        return (_dot(delta, (c - k * s, s + k * c)), 0.0)

    def filter(
        self, own: Sequence[float], nominal: Vec2, sensed: Sequence[Vec2], dt: float
    ) -> Tuple[Vec2, int]:
        """The command to apply and what the filter did (:data:`FILTER_IDLE`,
        :data:`FILTER_ACTIVE`, :data:`FILTER_STOPPED`). ``sensed`` holds the relative
        look-ahead points ``p_j - p_i`` of the sensor sample, in its order; ``dt`` is how
        long the command is held (the control period)."""
        own = tuple(float(x) for x in own[: 3 if self.car is None else 4])
        g = self.gain * dt
        gamma_dt = g if g < 1.0 else 1.0
        l = self.lookahead
        dsl = self.distance + 2.0 * l
        ds2 = dsl * dsl
        p0 = lookahead_point(own, l)
        pairs = []
        for rel in sensed:
            delta = (-rel[0], -rel[1])
            h = _dot(delta, delta) - ds2
            pairs.append((delta, -gamma_dt / 4.0 * h))

        def shortfall(u: Vec2) -> List[float]:
            nxt = self.predict(own, u, dt)
            p1 = lookahead_point(nxt, l)
            d = (p1[0] - p0[0], p1[1] - p0[1])
            return [need - _dot(delta, d) for delta, need in pairs]

        def keeps(s: Sequence[float]) -> bool:
            return all(x <= 0.0 for x in s)

        nominal = (float(nominal[0]), float(nominal[1]))
        if keeps(shortfall(nominal)):
            return nominal, FILTER_IDLE
        halves = [
            _Half(self.point_velocity_along(own, l, delta), need / dt) for delta, need in pairs
        ]
        for _ in range(MAX_ROUNDS):
            u = project(nominal, halves)
            if u is None:
                break
            short = shortfall(u)
            if keeps(short):
                return u, FILTER_ACTIVE
            # The linear model was too optimistic where the point turns: tighten those
            # half-planes by twice the miss and project again.
            for h, x in zip(halves, short):
                if x > 0.0:
                    h.b += 2.0 * x / dt + 1e-12
        return (0.0, 0.0), FILTER_STOPPED


def sensed_of(sample) -> List[Vec2]:
    """The relative look-ahead points a ``SensorSample`` reports, in its order."""
    n = min(int(sample.sensed), MAX_SENSED)
    return [(float(sample.sensed_rel[k][0]), float(sample.sensed_rel[k][1])) for k in range(n)]
