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

3-D guidance (`step3d`, used for waypoint legs with `--guidance 3d`): the paper's point mass.
The air-relative velocity is airspeed x a unit vector u (airspeed tracked with the same
acceleration limit); u rotates toward a carrot on the 3-D waypoint polyline (pure pursuit:
rate 2 Vg^2 sin(eta) / (D V) in the plane spanned by the velocity and the line of sight, at
most the inclined-plane bound omega_max(theta) = V / r(theta),
r(theta) = V^2 / (g (sqrt(eta^2 + sin^2 theta - 1) - sin theta)), theta the inclination of
that plane). No roll, climb or sink limits; at every point of such a turn the load factor
stays <= eta (equality at the lowest point of the inclined circle).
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


def inclined_turn_radius(load_factor: float, airspeed: float, theta: float) -> float:
    """Smallest turn radius in a plane inclined theta (rad) to the horizontal:
    V^2 / (g (sqrt(eta^2 + sin^2 theta - 1) - sin theta)); theta = 0: the level turn."""
    st = math.sin(abs(theta))
    den = G * (math.sqrt(max(load_factor * load_factor + st * st - 1.0, 0.0)) - st)
    return math.inf if den <= 0 else airspeed * airspeed / den


def inclined_turn_rate(load_factor: float, airspeed: float, theta: float) -> float:
    """omega_max = V / r(theta): the largest rate of rotation of the velocity vector in a
    plane inclined theta."""
    st = math.sin(abs(theta))
    return max(G * (math.sqrt(max(load_factor * load_factor + st * st - 1.0, 0.0)) - st), 0.0) / max(airspeed, 1e-3)


def _rotate(v, k, ang):
    """Rodrigues: rotate v about unit axis k by ang."""
    c, s = math.cos(ang), math.sin(ang)
    kx, ky, kz = k
    vx, vy, vz = v
    cx, cy, cz = ky * vz - kz * vy, kz * vx - kx * vz, kx * vy - ky * vx
    d = (kx * vx + ky * vy + kz * vz) * (1 - c)
    return (vx * c + cx * s + kx * d, vy * c + cy * s + ky * d, vz * c + cz * s + kz * d)


def _norm(v):
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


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
    # 3-D guidance: carrot distance = lookahead3d_r x level turn radius + lookahead3d_s x airspeed
    lookahead3d_r: float = 0.3
    lookahead3d_s: float = 0.2
    lookahead3d_c: float = 1.0
    blend_angle3d: float = math.radians(60)
    # 3-D carrot path: each waypoint where the polyline turns by phi (< blend_angle3d) is moved
    # outwards by chord_shift x the shorter chord x phi / 24 (see carrot_polyline)
    chord_shift: float = 0.5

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
    # unit air-velocity vector (ENU); None: derived from heading and vz (2-D flight)
    u: tuple[float, float, float] | None = None
    omega: float = 0.0  # 3-D guidance: rotation rate of the velocity vector, rad/s
    theta: float = 0.0  # 3-D guidance: inclination of the turn plane, rad
    load: float = 1.0  # 3-D guidance: load factor (lift / weight)

    def direction(self) -> tuple[float, float, float]:
        if self.u is not None:
            return self.u
        v = max(self.airspeed, 1e-3)
        uz = clamp(self.vz / v, -1.0, 1.0)
        h = math.sqrt(max(1.0 - uz * uz, 0.0))
        return (h * math.sin(self.heading), h * math.cos(self.heading), uz)


@dataclass
class Aircraft:
    state: State
    limits: Limits = field(default_factory=Limits)
    wind_e: float = 0.0
    wind_n: float = 0.0
    airspeed_cmd: float = 20.0
    turn_cmd: float = 0.0  # rad/s
    climb_cmd: float = 0.0  # m/s
    mode3d: bool = False  # this step: 3-D guidance (rot_cmd) instead of turn_cmd/climb_cmd
    rot_cmd: tuple | None = None  # (unit axis, rate rad/s, max angle rad)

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
        if self.mode3d:
            self.step3d(dt)
            return
        s, lim = self.state, self.limits
        s.u = None
        # airspeed
        cmd = clamp(self.airspeed_cmd, lim.min_airspeed, lim.max_airspeed)
        s.airspeed += clamp(cmd - s.airspeed, -lim.max_accel * dt, lim.max_accel * dt)
        # bank from the turn-rate command, rate- and angle-limited
        bmax = lim.bank_max
        bank_cmd = clamp(math.atan(self.turn_cmd * s.airspeed / G), -bmax, bmax)
        s.bank += clamp(bank_cmd - s.bank, -lim.roll_rate * dt, lim.roll_rate * dt)
        s.bank = clamp(s.bank, -bmax, bmax)
        s.turn_rate = G * math.tan(s.bank) / max(s.airspeed, 1e-3)
        s.omega, s.theta, s.load = abs(s.turn_rate), 0.0, 1.0 / math.cos(s.bank)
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

    def step3d(self, dt: float) -> None:
        """Point mass: the velocity vector rotates at most at the inclined-plane bound."""
        s, lim = self.state, self.limits
        u = s.direction()
        v0 = s.airspeed
        cmd = clamp(self.airspeed_cmd, lim.min_airspeed, lim.max_airspeed)
        s.airspeed += clamp(cmd - s.airspeed, -lim.max_accel * dt, lim.max_accel * dt)
        v = s.airspeed
        ang, axis, theta = 0.0, (0.0, 0.0, 1.0), 0.0
        if self.rot_cmd is not None:
            axis, rate, ang_max = self.rot_cmd
            theta = math.acos(clamp(abs(axis[2]), 0.0, 1.0))
            rate = min(rate, inclined_turn_rate(lim.load_factor, v, theta))
            ang = max(min(rate * dt, ang_max), 0.0)
        w = ang / dt
        u_mid = _rotate(u, axis, 0.5 * ang) if ang else u
        u_new = _rotate(u, axis, ang) if ang else u
        n = _norm(u_new)
        u_new = (u_new[0] / n, u_new[1] / n, u_new[2] / n)
        # exact for a circular arc within the step: chord = arc x sin(a/2)/(a/2), along u_mid
        f = 1.0 if ang < 1e-9 else math.sin(0.5 * ang) / (0.5 * ang)
        vm = 0.5 * (v0 + v) * f
        s.x += (vm * u_mid[0] + self.wind_e) * dt
        s.y += (vm * u_mid[1] + self.wind_n) * dt
        s.z += vm * u_mid[2] * dt
        s.u = u_new
        if math.hypot(u_new[0], u_new[1]) > 1e-9:
            s.heading = math.atan2(u_new[0], u_new[1]) % (2 * math.pi)
        s.vz = v * u_new[2]
        s.omega, s.theta = w, theta
        s.turn_rate = -w * axis[2]  # vertical component of the rotation, clockwise positive
        # attitude for telemetry: bank from the specific lift force a + g z (perpendicular to u)
        ax, ay, az = axis
        ux, uy, uz = u_new
        a = (v * w * (ay * uz - az * uy), v * w * (az * ux - ax * uz), v * w * (ax * uy - ay * ux))
        fx, fy, fz = a[0], a[1], a[2] + G
        fu = fx * ux + fy * uy + fz * uz
        fx, fy, fz = fx - fu * ux, fy - fu * uy, fz - fu * uz
        s.load = math.sqrt(fx * fx + fy * fy + fz * fz) / G
        hz = math.hypot(ux, uy)
        if hz > 1e-6:
            up = (-uz * ux / hz, -uz * uy / hz, hz)  # z minus its component along u, normalised
            right = (uy * up[2] - uz * up[1], uz * up[0] - ux * up[2], ux * up[1] - uy * up[0])
            s.bank = math.atan2(fx * right[0] + fy * right[1] + fz * right[2], fx * up[0] + fy * up[1] + fz * up[2])

    def pursue3d(self, cx: float, cy: float, cz: float) -> None:
        """Set the rotation command to chase the 3-D point (cx, cy, cz) (pure pursuit)."""
        s = self.state
        dx, dy, dz = cx - s.x, cy - s.y, cz - s.z
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        if dist < 1e-6:
            self.rot_cmd = None
            return
        u = s.direction()
        v = max(s.airspeed, 1e-3)
        g = (v * u[0] + self.wind_e, v * u[1] + self.wind_n, v * u[2])
        vg = max(_norm(g), 1.0)
        gh = (g[0] / vg, g[1] / vg, g[2] / vg)
        dh = (dx / dist, dy / dist, dz / dist)
        cos_e = clamp(gh[0] * dh[0] + gh[1] * dh[1] + gh[2] * dh[2], -1.0, 1.0)
        k = (gh[1] * dh[2] - gh[2] * dh[1], gh[2] * dh[0] - gh[0] * dh[2], gh[0] * dh[1] - gh[1] * dh[0])
        # the rotation axis, perpendicular to the air velocity
        ku = k[0] * u[0] + k[1] * u[1] + k[2] * u[2]
        k = (k[0] - ku * u[0], k[1] - ku * u[1], k[2] - ku * u[2])
        kn = _norm(k)
        if kn < 1e-9:
            if cos_e > 0:
                self.rot_cmd = None
                return
            # straight behind: turn in the horizontal (or, flying vertically, any) plane
            k = (-u[2] * u[0], -u[2] * u[1], 1.0 - u[2] * u[2])
            kn = _norm(k)
            if kn < 1e-9:
                k, kn = (u[1], -u[0], 0.0), math.hypot(u[0], u[1]) or 1.0
                if kn < 1e-9:
                    k, kn = (1.0, 0.0, 0.0), 1.0
        k = (k[0] / kn, k[1] / kn, k[2] / kn)
        eta = math.acos(cos_e)
        rate = math.inf if cos_e <= 0 else 2.0 * vg * vg * math.sin(eta) / (dist * v)
        self.rot_cmd = (k, rate, eta)

    def lookahead3d(self, chord: float = 0.0) -> float:
        """lookahead3d_r x level turn radius + lookahead3d_s x airspeed, at least
        lookahead3d_c x `chord` (the local waypoint spacing) but at most twice the former."""
        lim = self.limits
        v = max(self.state.airspeed, 1.0)
        base = lim.lookahead3d_r * inclined_turn_radius(lim.load_factor, v, 0.0) + lim.lookahead3d_s * v
        return max(base, min(lim.lookahead3d_c * chord, 2.0 * base))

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


def carrot_on_path3d(p, points, dist: float, blend_angle: float):
    """3-D `carrot_on_path`: points[0] (previous waypoint) -> points[1] (current) -> following;
    returns ((cx, cy, cz), along-track fraction on the first leg)."""
    a, b = points[0], points[1]
    l = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    seg = _norm(l)
    if seg < 1e-6:
        return b, 1.0
    u = (l[0] / seg, l[1] / seg, l[2] / seg)
    t = (p[0] - a[0]) * u[0] + (p[1] - a[1]) * u[1] + (p[2] - a[2]) * u[2]
    frac = t / seg
    t = clamp(t, 0.0, seg)
    remaining = dist
    c = (a[0] + u[0] * t, a[1] + u[1] * t, a[2] + u[2] * t)
    leg_left = seg - t
    i = 1
    while True:
        if remaining <= leg_left:
            return (c[0] + u[0] * remaining, c[1] + u[1] * remaining, c[2] + u[2] * remaining), frac
        remaining -= leg_left
        c = points[i]
        if i + 1 >= len(points):
            return c, frac
        nxt = points[i + 1]
        nv = (nxt[0] - c[0], nxt[1] - c[1], nxt[2] - c[2])
        nseg = _norm(nv)
        if nseg < 1e-6:
            return c, frac
        w = (nv[0] / nseg, nv[1] / nseg, nv[2] / nseg)
        turn = math.acos(clamp(u[0] * w[0] + u[1] * w[1] + u[2] * w[2], -1.0, 1.0))
        if turn > blend_angle:
            return c, frac
        u, leg_left = w, nseg
        i += 1


def carrot_polyline(points, blend_angle: float, k: float, first_fixed: bool = True):
    """The polyline the 3-D carrot runs on: `points` with every interior vertex that turns by
    phi < blend_angle moved outwards (along the bisector, away from the turn centre) by
    k x min(c_in, c_out) x phi / 24 (the shorter chord: a long line ending in an arc adds nothing).

    Why: pure pursuit of a carrot on a polyline flies near the carrot's mean distance from
    the centre of an arc, i.e. inside the vertices by ~2/3 of the chord's sagitta
    s = c^2 / (8 R); the circle as long as the chords (c / phi = R (1 - phi^2 / 24)) is inside by
    only 1/3 of it. Moving the vertices out by s / 3 = c phi / 24 makes the flown length match
    the polyline length (the planner's timing) instead of being ~phi^2 / 24 short.
    `points[0]` may be a point before the previous waypoint (only used for the turn there);
    with first_fixed it is returned unchanged."""
    if k <= 0 or len(points) < 3:
        return points
    out = [points[0]]
    for i in range(1, len(points) - 1):
        a, b, c = points[i - 1], points[i], points[i + 1]
        d1 = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
        d2 = (c[0] - b[0], c[1] - b[1], c[2] - b[2])
        l1, l2 = _norm(d1), _norm(d2)
        if l1 < 1e-6 or l2 < 1e-6:
            out.append(b)
            continue
        u1 = (d1[0] / l1, d1[1] / l1, d1[2] / l1)
        u2 = (d2[0] / l2, d2[1] / l2, d2[2] / l2)
        phi = math.acos(clamp(u1[0] * u2[0] + u1[1] * u2[1] + u1[2] * u2[2], -1.0, 1.0))
        o = (u1[0] - u2[0], u1[1] - u2[1], u1[2] - u2[2])
        on = _norm(o)
        if phi >= blend_angle or on < 1e-9:
            out.append(b)
            continue
        dlt = k * min(l1, l2) * phi / 24.0
        out.append((b[0] + o[0] / on * dlt, b[1] + o[1] / on * dlt, b[2] + o[2] / on * dlt))
    out.append(points[-1])
    return out
