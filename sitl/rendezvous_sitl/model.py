"""Point-mass fixed-wing model and its guidance, in local ENU metres (x east, y north, z up).

Dynamics per step: airspeed tracks its command with an acceleration limit; the bank angle
moves toward its command at a roll-rate limit and never exceeds the bank limit
bank_max = acos(1/eta) (load factor eta), so the turn rate is omega = g tan(bank) / V <=
g tan(bank_max) / V; climb and sink rates are limited and reached with a vertical
acceleration limit; an optional constant wind is added to the air-relative velocity.

Guidance is pure pursuit of a "carrot" a short look-ahead distance ahead along the path
(L1-like: lateral acceleration 2 V^2 sin(eta) / L). The carrot walks on across following
waypoints while the turn at each is gentle, so densely spaced waypoints on an arc are
followed closely (on a circle, pure pursuit with a carrot on the circle commands exactly
its curvature); at a sharp corner the carrot stops at the waypoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

G = 9.80665


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def bank_limit(load_factor: float) -> float:
    """Largest bank angle (rad) for a level turn at load factor eta: acos(1/eta)."""
    return math.acos(1.0 / max(load_factor, 1.0 + 1e-9))


def max_turn_rate(load_factor: float, airspeed: float) -> float:
    return G * math.tan(bank_limit(load_factor)) / max(airspeed, 1e-3)


@dataclass
class Limits:
    load_factor: float = 1.414
    max_accel: float = 1.5  # m/s^2 along the flight path
    max_climb: float = 5.0  # m/s
    max_sink: float = 5.0  # m/s
    vert_accel: float = 3.0  # m/s^2
    roll_rate: float = math.radians(90)  # rad/s
    min_airspeed: float = 5.0
    max_airspeed: float = 60.0
    lookahead_s: float = 0.75  # carrot distance = max(lookahead_min, lookahead_s * ground speed)
    lookahead_min: float = 8.0
    blend_angle: float = math.radians(45)  # carrot walks past a waypoint turning less than this
    alt_gain: float = 0.5  # 1/s

    @property
    def bank_max(self) -> float:
        return bank_limit(self.load_factor)


@dataclass
class State:
    x: float
    y: float
    z: float
    heading: float  # rad from north, clockwise (air-relative)
    airspeed: float
    bank: float = 0.0
    vz: float = 0.0
    turn_rate: float = 0.0  # rad/s, positive clockwise


@dataclass
class Aircraft:
    state: State
    limits: Limits = field(default_factory=Limits)
    wind_e: float = 0.0
    wind_n: float = 0.0
    airspeed_cmd: float = 20.0
    turn_cmd: float = 0.0  # rad/s
    climb_cmd: float = 0.0  # m/s

    def ground_velocity(self) -> tuple[float, float, float]:
        s = self.state
        vh = math.sqrt(max(s.airspeed ** 2 - s.vz ** 2, 0.0))
        return vh * math.sin(s.heading) + self.wind_e, vh * math.cos(s.heading) + self.wind_n, s.vz

    def ground_speed(self) -> float:
        ve, vn, _ = self.ground_velocity()
        return math.hypot(ve, vn)

    def course(self) -> float:
        ve, vn, _ = self.ground_velocity()
        if abs(ve) + abs(vn) < 1e-6:
            return self.state.heading
        return math.atan2(ve, vn)

    def step(self, dt: float) -> None:
        s, lim = self.state, self.limits
        # airspeed
        cmd = clamp(self.airspeed_cmd, lim.min_airspeed, lim.max_airspeed)
        s.airspeed += clamp(cmd - s.airspeed, -lim.max_accel * dt, lim.max_accel * dt)
        # bank from the turn-rate command, rate- and angle-limited
        bmax = lim.bank_max
        bank_cmd = clamp(math.atan(self.turn_cmd * s.airspeed / G), -bmax, bmax)
        s.bank += clamp(bank_cmd - s.bank, -lim.roll_rate * dt, lim.roll_rate * dt)
        s.bank = clamp(s.bank, -bmax, bmax)
        s.turn_rate = G * math.tan(s.bank) / max(s.airspeed, 1e-3)
        # vertical
        vz_cmd = clamp(self.climb_cmd, -lim.max_sink, lim.max_climb)
        vz_cmd = clamp(vz_cmd, -0.9 * s.airspeed, 0.9 * s.airspeed)
        s.vz += clamp(vz_cmd - s.vz, -lim.vert_accel * dt, lim.vert_accel * dt)
        # integrate (heading at mid-step for accuracy on turns)
        h_mid = s.heading + 0.5 * s.turn_rate * dt
        vh = math.sqrt(max(s.airspeed ** 2 - s.vz ** 2, 0.0))
        s.x += (vh * math.sin(h_mid) + self.wind_e) * dt
        s.y += (vh * math.cos(h_mid) + self.wind_n) * dt
        s.z += s.vz * dt
        s.heading = (s.heading + s.turn_rate * dt) % (2 * math.pi)

    # -- guidance ------------------------------------------------------------------------
    def lookahead(self) -> float:
        return max(self.limits.lookahead_min, self.limits.lookahead_s * self.ground_speed())

    def pursue(self, cx: float, cy: float) -> None:
        """Set the turn-rate command to chase the horizontal point (cx, cy)."""
        s = self.state
        dx, dy = cx - s.x, cy - s.y
        dist = math.hypot(dx, dy)
        vg = max(self.ground_speed(), 1.0)
        if dist < 1e-6:
            self.turn_cmd = 0.0
            return
        eta = wrap_pi(math.atan2(dx, dy) - self.course())
        if abs(eta) > math.pi / 2:
            self.turn_cmd = math.copysign(max_turn_rate(self.limits.load_factor, s.airspeed), eta)
        else:
            self.turn_cmd = 2.0 * vg * math.sin(eta) / dist

    def hold_heading(self, heading: float) -> None:
        err = wrap_pi(heading - self.state.heading)
        self.turn_cmd = 0.5 * err

    def hold_altitude(self, z_target: float, slope_rate: float = 0.0) -> None:
        self.climb_cmd = self.limits.alt_gain * (z_target - self.state.z) + slope_rate


def carrot_on_path(px: float, py: float, points: list[tuple[float, float]], dist: float,
                   blend_angle: float) -> tuple[float, float, float]:
    """Carrot for position p on the polyline points[0] (previous waypoint) -> points[1]
    (current) -> points[2:] (following waypoints).

    Returns (cx, cy, along) where `along` is the along-track fraction on the first leg.
    The carrot is `dist` beyond p's projection on the first leg, walking on across the
    following points while the turn at each is below `blend_angle`.
    """
    ax, ay = points[0]
    bx, by = points[1]
    lx, ly = bx - ax, by - ay
    seg = math.hypot(lx, ly)
    if seg < 1e-6:
        return bx, by, 1.0
    ux, uy = lx / seg, ly / seg
    t = (px - ax) * ux + (py - ay) * uy
    frac = t / seg
    t = clamp(t, 0.0, seg)
    remaining = dist
    cx, cy = ax + ux * t, ay + uy * t
    leg_left = seg - t
    i = 1
    while True:
        if remaining <= leg_left:
            return cx + ux * remaining, cy + uy * remaining, frac
        remaining -= leg_left
        cx, cy = points[i]
        if i + 1 >= len(points):
            return cx, cy, frac
        nx, ny = points[i + 1][0] - cx, points[i + 1][1] - cy
        nseg = math.hypot(nx, ny)
        if nseg < 1e-6:
            return cx, cy, frac
        vx, vy = nx / nseg, ny / nseg
        turn = math.acos(clamp(ux * vx + uy * vy, -1.0, 1.0))
        if turn > blend_angle:
            return cx, cy, frac
        ux, uy, leg_left = vx, vy, nseg
        i += 1


def carrot_on_circle(px: float, py: float, cx: float, cy: float, radius: float,
                     clockwise: bool, dist: float) -> tuple[float, float]:
    """Carrot on a circle: `dist` of arc ahead of p's radial projection onto it."""
    dx, dy = px - cx, py - cy
    if math.hypot(dx, dy) < 1e-6:
        dx, dy = 0.0, 1.0
    bearing = math.atan2(dx, dy)
    bearing += (1.0 if clockwise else -1.0) * min(dist / radius, math.pi / 2)
    return cx + radius * math.sin(bearing), cy + radius * math.cos(bearing)
