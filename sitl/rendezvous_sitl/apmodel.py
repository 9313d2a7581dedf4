"""ArduPlane-like AUTO flight on a point mass: L1 navigation, roll response, TECS.

What a real ArduPlane 4.5 (and its SITL airframe) does, described in our own terms and
implemented from that description (no ArduPilot code is used here):

Navigation (10 Hz, like ArduPlane's `navigate` task)
  * L1 waypoint law: the aircraft tracks the straight line from the previous waypoint A to
    the current one B. With ground velocity v (speed Vg) the L1 distance is
    L1 = damping x period x Vg / pi. The angle Nu is the sum of the velocity's angle to the
    line (Nu2) and asin(crosstrack / L1) (Nu1, capped at +-45 deg, plus a small crosstrack
    integrator when within 5 deg); far behind A (> L1 and outside a +-135 deg cone) it flies
    to A, more than 3 s past B it flies to B. Lateral acceleration demand
    a = 4 damping^2 Vg^2 / L1 x sin(Nu), Nu capped at +-90 deg.
  * L1 loiter law: PD on the radial error (omega = 2 pi / period, gains omega^2 and
    2 damping omega) plus the centripetal term Vt^2 / max(r/2, r + error); outside the circle a
    capture law (L1 towards the centre) is used while it asks for less turn. The commanded
    radius is scaled by EAS2TAS^2 (how a 150 m loiter is flown at ~168 m at 700 m AMSL).
  * Waypoint completion, checked at each navigation tick after the L1 update: within the
    acceptance distance (param2 when > 0, else the turn distance min(WP_RADIUS x EAS2TAS^2,
    L1) x min(|turn angle|, 90) / 90 where the turn angle is between this leg and the next;
    0 with a pass-by distance) -> "Reached waypoint #N dist Dm"; else once past the line
    through the waypoint perpendicular to the leg -> "Passed waypoint #N dist Dm". param3 > 0
    moves the point tracked (and tested) that far beyond the waypoint along the leg.
  * A leg starts from the previous waypoint (crosstrack) except the first leg after a mode
    change, a set-current or a takeoff, which starts from where the aircraft is.
  * Altitude target: the next waypoint's altitude, or, when the climb/descent to it is at
    least GLIDE_SLOPE_MIN, a straight slope from the previous waypoint's altitude by the
    along-track proportion (re-based on the aircraft when it is more than GLIDE_SLOPE_THR
    above a climbing slope).

Control (50 Hz)
  * Bank demand atan(a / (g cos pitch)) within ROLL_LIMIT_DEG (and, with stall prevention,
    within acos((AIRSPEED_MIN / airspeed)^2), at least 25 deg); roll rate demand = error /
    RLL2SRV_TCONST within RLL2SRV_RMAX, reached with a first-order lag.
  * TECS: the height demand is rate limited to TECS_CLMB_MAX / TECS_SINK_MAX and lagged by
    TECS_HDEM_TCONST; the true-airspeed demand (EAS x EAS2TAS) is rate limited (up
    0.5 g CLMB_MAX / V, down 0.9 g SINK_MIN / V_cruise .. 0.9 g SINK_MAX / V_max). Throttle
    controls total specific energy (PD + integrator, time constant TECS_TIME_CONST, feed
    forward of the demanded energy rate and of TECS_RLL2THR x (1/cos^2 bank - 1) in turns),
    pitch controls the balance between height and speed energy (SPDWEIGHT 1), limited to
    TECS_PITCH_MAX / PTCH_LIM_MIN_DEG. Speed and height are coupled: a turn's throttle feed
    forward raises both for a few seconds, and at full throttle a climb costs airspeed.

Airframe (ArduPilot SITL's default `plane`): 2 kg, wing 0.45 m^2, span 1.88 m, lift
CL = 0.56 + 6.9 alpha, drag 0.1 + CL^2 / (pi 0.9 AR) at sea-level density, thrust
throttle x m g / 0.7. Its airspeed sensor reads EAS = TAS / EAS2TAS (25 C ISA-lapse
atmosphere), so it flies TAS = AIRSPEED_CRUISE x EAS2TAS (22 m/s -> 23.15 m/s at 684 m
AMSL). The measured lateral acceleration of that airframe at a given bank is only
TURN_EFFICIENCY x g tan(bank) (it sideslips), which is what makes its loiters and arcs wide.

Wind: steady (east, north) plus optional gusts, a first-order Gauss-Markov process per axis
(east, north, up) with standard deviation `gust_std` and correlation time `gust_tau`, seeded.
ArduPilot's SIM_WIND_TURB = T is std T with a correlation time of 50 physics steps.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field, fields

G = 9.80665
RHO0 = 1.225
GAS_R = 287.26
LAPSE = 0.0065
EARTH_R = 6371000.0
NAV_PERIOD = 0.1  # s: ArduPlane's navigation (L1, mission, altitude target) rate, 10 Hz


def clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def isa_pressure(alt_amsl: float) -> float:
    h = clamp(alt_amsl, -500.0, 10000.0)
    return 101325.0 * (1.0 - LAPSE * h / 288.15) ** 5.25588


def eas2tas(alt_amsl: float) -> float:
    """True / equivalent airspeed at `alt_amsl` m: ISA pressure, temperature 25 C at sea
    level minus the ISA lapse. ArduPilot SITL's airspeed sensor converts this way, so it is
    what the aircraft really flies: TAS = EAS x eas2tas (22 m/s at 684 m AMSL: 23.15 m/s)."""
    return math.sqrt(RHO0 * GAS_R * (298.15 - LAPSE * alt_amsl) / isa_pressure(alt_amsl))


def autopilot_eas2tas(alt_amsl: float, ground_alt: float, ground_temp_c: float = 28.7) -> float:
    """ArduPlane's own estimate of it (pressure and the ground temperature it calibrated
    with, lapsing from the ground): what scales its loiter radius and WP_RADIUS. The ground
    temperature was measured on the SITL (a 150 m loiter at 100 m is flown at 177 m with a
    6.8 m radial error: EAS2TAS^2 = 1.135 at 684 m AMSL)."""
    t = ground_temp_c + 273.15 - LAPSE * (alt_amsl - ground_alt)
    return math.sqrt(RHO0 * GAS_R * t / isa_pressure(alt_amsl))


@dataclass
class ApParams:
    """The ArduPlane 4.5 parameters the model reads, by their names, with the values of
    ArduPilot's SITL `plane.parm` (firmware defaults where that file has none)."""
    AIRSPEED_CRUISE: float = 22.0
    AIRSPEED_MIN: float = 10.0
    AIRSPEED_MAX: float = 30.0
    ROLL_LIMIT_DEG: float = 65.0
    PTCH_LIM_MAX_DEG: float = 25.0
    PTCH_LIM_MIN_DEG: float = -20.0
    TECS_CLMB_MAX: float = 5.0
    TECS_SINK_MAX: float = 5.0
    TECS_SINK_MIN: float = 2.0
    TECS_TIME_CONST: float = 5.0
    TECS_HDEM_TCONST: float = 3.0
    TECS_THR_DAMP: float = 0.5
    TECS_INTEG_GAIN: float = 0.3
    TECS_PTCH_DAMP: float = 0.3
    TECS_RLL2THR: float = 10.0
    TECS_SPDWEIGHT: float = 1.0
    TECS_PITCH_MAX: float = 15.0
    TECS_PITCH_MIN: float = 0.0
    TECS_VERT_ACC: float = 7.0
    NAVL1_PERIOD: float = 15.0
    NAVL1_DAMPING: float = 0.75
    NAVL1_XTRACK_I: float = 0.02
    WP_RADIUS: float = 50.0
    WP_LOITER_RAD: float = 80.0
    RTL_RADIUS: float = 0.0
    RTL_ALTITUDE: float = 100.0
    GLIDE_SLOPE_MIN: float = 15.0
    GLIDE_SLOPE_THR: float = 5.0
    TRIM_THROTTLE: float = 50.0
    THR_MAX: float = 100.0
    THR_MIN: float = 0.0
    THR_SLEWRATE: float = 100.0
    RLL2SRV_TCONST: float = 0.25
    RLL2SRV_RMAX: float = 90.0
    PTCH2SRV_TCONST: float = 0.25
    PTCH2SRV_RMAX_UP: float = 90.0
    PTCH2SRV_RMAX_DN: float = 90.0
    PTCH2SRV_RLL: float = 1.0
    STALL_PREVENTION: float = 1.0

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    def set(self, name: str, value: float) -> bool:
        """PARAM_SET: True if `name` is one of ours (the value is stored as given)."""
        if name not in self.names():
            return False
        setattr(self, name, float(value))
        return True


@dataclass
class Airframe:
    """ArduPilot SITL's default fixed-wing airframe, and what was measured on it."""
    mass: float = 2.0
    wing_area: float = 0.45
    span: float = 1.88
    cd0: float = 0.1
    oswald: float = 0.9
    cl0: float = 0.56
    cl_alpha: float = 6.9
    thrust_per_g: float = 1.0 / 0.7  # full-throttle thrust / weight
    # measured on the SITL airframe (see sitl/tools/compare_flight.py)
    turn_efficiency: float = 0.725  # lateral acceleration / (g tan bank) in a steady turn
    ground_temp_c: float = 28.7  # the autopilot's calibration temperature (its EAS2TAS)
    # the SITL airspeed sensor's zero-offset error (its noise is rectified at zero airspeed
    # when the offset is calibrated): it reads sqrt(EAS^2 - this), so the aircraft flies a
    # little faster than its airspeed demand (+0.39 % at 16 m/s, +0.15 % at 22, +0.08 % at 28)
    pitot_offset_sq: float = 0.0  # m^2/s^2
    roll_lag: float = 0.08  # s: roll rate reaching its demand
    pitch_rate_lag: float = 0.1  # s: body pitch rate reaching its demand
    throttle_lag: float = 0.05  # s
    sideslip_lag: float = 0.5  # s: the sideslip (the turn_efficiency loss) building up after a roll-in

    @property
    def aspect(self) -> float:
        return self.span * self.span / self.wing_area


class Wind:
    """Steady wind (m/s the air moves towards, east/north) plus seeded gusts."""

    def __init__(self, east: float = 0.0, north: float = 0.0, gust_std: float = 0.0, gust_tau: float = 2.0,
                 seed: int | None = None, up: float = 0.0):
        self.east, self.north, self.up = east, north, up
        self.gust_std, self.gust_tau = gust_std, max(gust_tau, 1e-3)
        self.rng = random.Random(seed)
        self.g = [0.0, 0.0, 0.0]
        if gust_std > 0:  # start in the stationary distribution
            self.g = [self.rng.gauss(0.0, gust_std) for _ in range(3)]

    def step(self, dt: float):
        if self.gust_std <= 0:
            return
        a = math.exp(-dt / self.gust_tau)
        s = self.gust_std * math.sqrt(1.0 - a * a)
        self.g = [a * v + s * self.rng.gauss(0.0, 1.0) for v in self.g]

    def velocity(self) -> tuple[float, float, float]:
        return self.east + self.g[0], self.north + self.g[1], self.up + self.g[2]


@dataclass
class ApState:
    """Point-mass state in local ENU (x east, y north) with height `h` above the origin's
    ellipsoid height (what the autopilot holds); `z` is the tangent-plane ENU up."""
    x: float
    y: float
    h: float
    heading: float  # rad from north, clockwise, of the air velocity
    tas: float  # true airspeed m/s
    gamma: float = 0.0  # flight path angle (air-relative), rad
    bank: float = 0.0
    roll_rate: float = 0.0
    pitch: float = 0.0
    throttle: float = 0.5
    turn_rate: float = 0.0  # heading rate, rad/s clockwise
    # the vehicle's telemetry reads these names
    z: float = 0.0
    vz: float = 0.0
    airspeed: float = 0.0
    omega: float = 0.0
    theta: float = 0.0
    load: float = 1.0
    u: tuple | None = None


class Tecs:
    """Total energy speed/height control in our own terms (see the module doc)."""

    def __init__(self, p: ApParams):
        self.p = p
        self.reset = True

    def init(self, h: float, tas: float, climb: float, pitch: float, throttle: float):
        self.h_in_prev = h
        self.h_rate_ltd = h
        self.h_lpf = h
        self.h_dem = h
        self.h_dem_prev = h
        self.h_rate_dem = climb
        self.climb_scaler = 1.0
        self.sink_scaler = 1.0
        self.tas_dem_adj = tas
        self.tas_rate_dem = 0.0
        self.tas_rate_lpf = 0.0
        self.vdot_lpf = 0.0
        self.ste_dot_err_last = 0.0
        self.integ_thr = 0.0
        self.integ_seb = 0.0
        self.integ_ke = 0.0
        self.last_pitch_dem = pitch
        self.pitch_dem_unc = pitch
        self.pitch_dem = pitch
        self.thr_dem = throttle
        self.last_thr = throttle
        self.thr_clip = 0
        self.seb_clip = 0
        self.tas_max = None
        self.h_in = h
        self.reset = False

    def update(self, dt: float, hgt_dem_raw: float, eas_dem: float, h: float, climb: float, tas: float,
               vdot: float, e2t: float, bank: float, cos_phi_sq_for_ff: float) -> tuple[float, float]:
        """One 50 Hz step; returns (throttle 0..1, pitch demand rad). `bank`: the demanded
        bank (its load factor raises the minimum airspeed, with stall prevention)."""
        p = self.p
        tc = max(p.TECS_TIME_CONST, 0.1)
        thr_max, thr_min = p.THR_MAX / 100.0, p.THR_MIN / 100.0
        pitch_max = math.radians(min(p.TECS_PITCH_MAX, p.PTCH_LIM_MAX_DEG) if p.TECS_PITCH_MAX > 0 else p.PTCH_LIM_MAX_DEG)
        pitch_min = math.radians(p.PTCH_LIM_MIN_DEG if p.TECS_PITCH_MIN >= 0 else max(p.TECS_PITCH_MIN, p.PTCH_LIM_MIN_DEG))
        # height demand: hold when the aircraft cannot follow (at a limit)
        max_climb_cond = self.pitch_dem_unc > pitch_max or self.thr_clip > 0
        max_desc_cond = self.pitch_dem_unc < pitch_min or self.thr_clip < 0
        if (max_climb_cond and hgt_dem_raw > self.h_in_prev) or (max_desc_cond and hgt_dem_raw < self.h_in_prev):
            h_in = self.h_in_prev
        else:
            h_in = hgt_dem_raw
        # energy rate limits
        climb_lim = p.TECS_CLMB_MAX * self.climb_scaler
        sink_lim = p.TECS_SINK_MAX * self.sink_scaler
        ste_dot_max = climb_lim * G
        ste_dot_min = -p.TECS_SINK_MIN * G
        ste_dot_neg_max = -p.TECS_SINK_MAX * G
        # speed limits and demand
        tas_min = p.AIRSPEED_MIN * e2t
        if self.tas_max is None:
            self.tas_max = p.AIRSPEED_MAX * e2t
        if self.thr_clip > 0:
            self.tas_max += dt * 0.5 * ste_dot_min / max(tas, tas_min)
            self.tas_max = max(self.tas_max, p.AIRSPEED_CRUISE * e2t)
        else:
            self.tas_max += dt * 0.5 * ste_dot_max / max(tas, tas_min)
        self.tas_max = min(self.tas_max, p.AIRSPEED_MAX * e2t)
        if p.STALL_PREVENTION:
            tas_min /= math.sqrt(max(math.cos(min(abs(bank), math.radians(85))), 1e-3))
        tas_max = max(self.tas_max, tas_min)
        tas_dem = clamp(eas_dem * e2t, tas_min, tas_max)
        tas_cruise = p.AIRSPEED_CRUISE * e2t
        up = 0.5 * ste_dot_max / max(tas, 3.0)
        dn_max = 0.9 * ste_dot_neg_max / tas_max
        dn_cruise = 0.9 * ste_dot_min / tas_cruise
        if tas_max - tas_cruise > 1e-6:
            f = clamp((tas - tas_cruise) / (tas_max - tas_cruise), 0.0, 1.0)
            dn = dn_cruise + f * (dn_max - dn_cruise)
        else:
            dn = dn_cruise
        prev = self.tas_dem_adj
        if tas_dem - prev > up * dt:
            self.tas_dem_adj, self.tas_rate_dem = prev + up * dt, up
        elif tas_dem - prev < dn * dt:
            self.tas_dem_adj, self.tas_rate_dem = prev + dn * dt, dn
        else:
            self.tas_rate_dem, self.tas_dem_adj = (tas_dem - prev) / dt, tas_dem
        a = dt / (dt + tc)
        self.tas_rate_lpf += a * (self.tas_rate_dem - self.tas_rate_lpf)
        self.tas_dem_adj = clamp(self.tas_dem_adj, tas_min, tas_max)
        # height demand shaping: 2-point average, rate limit, first-order lag
        hd = 0.5 * (h_in + self.h_in_prev)
        self.h_in_prev = h_in
        if hd - self.h_rate_ltd > climb_lim * dt:
            self.h_rate_ltd += climb_lim * dt
        elif hd - self.h_rate_ltd < -sink_lim * dt:
            self.h_rate_ltd -= sink_lim * dt
        else:
            self.h_rate_ltd = hd
        htc = p.TECS_HDEM_TCONST
        coef = min(dt / (dt + max(htc, dt)), 1.0)
        self.h_rate_dem = (self.h_rate_ltd - self.h_lpf) / max(htc, dt)
        self.h_lpf = self.h_rate_ltd * coef + (1.0 - coef) * self.h_lpf
        self.h_dem = self.h_lpf
        alpha_h = dt / max(dt + htc, dt)
        if (max_climb_cond or self.seb_clip > 0) and self.h_dem > self.h_dem_prev:
            self.climb_scaler *= 1.0 - alpha_h
        elif (max_desc_cond or self.seb_clip < 0) and self.h_dem < self.h_dem_prev:
            self.sink_scaler *= 1.0 - alpha_h
        else:
            self.climb_scaler = self.climb_scaler * (1.0 - alpha_h) + alpha_h
            self.sink_scaler = self.sink_scaler * (1.0 - alpha_h) + alpha_h
        self.h_dem_prev = self.h_dem
        # energies
        self.vdot_lpf += a * (vdot - self.vdot_lpf)
        spe_dem, ske_dem = self.h_dem * G, 0.5 * self.tas_dem_adj ** 2
        ske_dot_dem = tas * (self.tas_rate_dem - self.tas_rate_lpf)
        spe_est, ske_est = h * G, 0.5 * tas * tas
        spe_dot, ske_dot = climb * G, tas * (vdot - self.vdot_lpf)
        # throttle
        spe_err_max = max(ske_est - 0.5 * tas_min * tas_min, 0.0)
        spe_err_min = min(ske_est - 0.5 * tas_max * tas_max, 0.0)
        spe_dot_dem = (spe_dem - spe_est) / tc
        ste_err = clamp(spe_dem - spe_est, spe_err_min, spe_err_max) + ske_dem - ske_est
        ste_dot_dem = clamp(spe_dot_dem + ske_dot_dem, ste_dot_min, ste_dot_max)
        ste_dot_err = ste_dot_dem - spe_dot - ske_dot
        fc = 2.0 * dt
        ste_dot_err = fc * ste_dot_err + (1.0 - fc) * self.ste_dot_err_last
        self.ste_dot_err_last = ste_dot_err
        k_ste = 1.0 / (tc * (ste_dot_max - ste_dot_min) / (thr_max - thr_min))
        nom = p.TRIM_THROTTLE / 100.0
        ste_dot_ff = ste_dot_dem + p.TECS_RLL2THR * (1.0 / clamp(cos_phi_sq_for_ff, 0.1, 1.0) - 1.0)
        ff = nom + ste_dot_ff / (ste_dot_max - ste_dot_min) * (thr_max - thr_min)
        thr = (ste_err + ste_dot_err * p.TECS_THR_DAMP) * k_ste + ff
        thr_min0 = clamp(thr_min, 0.0, thr_max)
        amp = 0.5 * (thr_max - thr_min0)
        i_max = clamp(thr_max - thr + 0.1, -amp, amp)
        i_min = clamp(thr_min - thr - 0.1, -amp, amp)
        self.integ_thr = clamp(self.integ_thr + ste_err * p.TECS_INTEG_GAIN * dt * k_ste, i_min, i_max)
        if p.THR_SLEWRATE:
            inc = dt * (thr_max - thr_min0) * p.THR_SLEWRATE * 0.01
            thr = clamp(thr, self.last_thr - inc, self.last_thr + inc)
            self.last_thr = thr
        thr += self.integ_thr
        if thr > thr_max:
            self.thr_clip, thr = 1, thr_max
        elif thr < thr_min:
            self.thr_clip, thr = -1, thr_min
        else:
            self.thr_clip = 0
        self.thr_dem = thr
        # pitch: balance of potential and kinetic energy
        w_ske = clamp(p.TECS_SPDWEIGHT, 0.0, 2.0)
        w_spe = min(2.0 - w_ske, 1.0)
        w_ske = min(w_ske, 1.0)
        seb_err = (spe_dem * w_spe - ske_dem * w_ske) - (spe_est * w_spe - ske_est * w_ske)
        seb_dot_dem = self.h_rate_dem * G * w_spe + seb_err / tc
        lo, hi = -p.TECS_SINK_MAX * G, p.TECS_CLMB_MAX * G
        if seb_dot_dem < lo:
            seb_dot_dem, self.seb_clip = lo, -1
        elif seb_dot_dem > hi:
            seb_dot_dem, self.seb_clip = hi, 1
        else:
            self.seb_clip = 0
        seb_dot_est = spe_dot * w_spe - ske_dot * w_ske
        seb_dot_err = seb_dot_dem - seb_dot_est
        total = seb_dot_dem + seb_dot_err * p.TECS_PTCH_DAMP
        gain_inv = max(tas, 3.0) * G
        i_lo = gain_inv * (pitch_min - math.radians(5.0)) - total
        i_hi = gain_inv * (pitch_max + math.radians(5.0)) - total
        rng = i_hi - i_lo
        delta = clamp(seb_dot_err * p.TECS_INTEG_GAIN * dt, -0.1 * rng, 0.1 * rng)
        unc = (total + self.integ_seb + delta + self.integ_ke) / gain_inv
        if (unc > pitch_max and delta > 0) or (unc < pitch_min and delta < 0):
            c = 1.0 - dt / (dt + tc)
            self.integ_seb *= c
            self.integ_ke *= c
        else:
            self.integ_seb += delta
            self.integ_ke += (ske_est - ske_dem) * w_ske * dt / tc
        self.integ_seb = clamp(self.integ_seb, i_lo, i_hi)
        kel = 0.25 * (pitch_max - pitch_min) * gain_inv
        self.integ_ke = clamp(self.integ_ke, -kel, kel)
        self.pitch_dem_unc = (total + self.integ_seb + self.integ_ke) / gain_inv
        pd = clamp(self.pitch_dem_unc, pitch_min, pitch_max)
        inc = dt * p.TECS_VERT_ACC / max(tas, 3.0)
        pd = clamp(pd, self.last_pitch_dem - inc, self.last_pitch_dem + inc)
        self.last_pitch_dem = pd
        self.pitch_dem = pd
        return thr, pd


class L1:
    """The L1 lateral guidance laws; positions and velocities as (north, east)."""

    def __init__(self, p: ApParams):
        self.p = p
        self.xtrack_i = 0.0
        self.last_nu = 0.0
        self.l1_dist = 0.0
        self.lat_acc = 0.0
        self.circling = False  # the loiter law (not its capture) is in control
        self.crosstrack = 0.0
        self.target_bearing = 0.0

    def _indecision(self, nu: float, yaw: float) -> float:
        lim = 0.9 * math.pi
        if (abs(nu) > lim and abs(self.last_nu) > lim and abs(wrap_pi(self.target_bearing - yaw)) > math.radians(120)
                and nu * self.last_nu < 0):
            return self.last_nu
        return nu

    def waypoint(self, a, b, pos, vel, yaw: float, dt: float):
        """Track line a -> b (N, E tuples) from pos with ground velocity vel."""
        p = self.p
        k = 4.0 * p.NAVL1_DAMPING ** 2
        vn, ve = vel
        gs = math.hypot(vn, ve)
        self.target_bearing = math.atan2(b[1] - pos[1], b[0] - pos[0])
        forwards = abs(wrap_pi(math.atan2(ve, vn) - yaw)) < math.pi / 2
        if gs < 0.1 or not forwards:
            gs = 0.1
            vn, ve = math.cos(yaw) * gs, math.sin(yaw) * gs
        self.l1_dist = max(p.NAVL1_DAMPING * p.NAVL1_PERIOD * gs / math.pi, 0.0)
        abn, abe = b[0] - a[0], b[1] - a[1]
        ab_len = math.hypot(abn, abe)
        if ab_len < 1e-6:
            abn, abe = b[0] - pos[0], b[1] - pos[1]
            if math.hypot(abn, abe) < 1e-6:
                abn, abe = math.cos(yaw), math.sin(yaw)
        n = math.hypot(abn, abe)
        abn, abe = abn / n, abe / n
        an, ae = pos[0] - a[0], pos[1] - a[1]
        self.crosstrack = an * abe - ae * abn
        wp_a_dist = math.hypot(an, ae)
        along = an * abn + ae * abe
        if wp_a_dist > self.l1_dist and along / max(wp_a_dist, 1.0) < -0.7071:
            un, ue = -an / wp_a_dist, -ae / wp_a_dist  # fly to A
            nu = math.atan2(vn * ue - ve * un, vn * un + ve * ue)
        elif along > ab_len + gs * 3.0:
            bn, be = pos[0] - b[0], pos[1] - b[1]
            d = max(math.hypot(bn, be), 1e-9)
            un, ue = -bn / d, -be / d  # fly to B
            nu = math.atan2(vn * ue - ve * un, vn * un + ve * ue)
        else:
            nu2 = math.atan2(vn * abe - ve * abn, vn * abn + ve * abe)
            s1 = clamp(self.crosstrack / max(self.l1_dist, 0.1), -0.7071, 0.7071)
            nu1 = math.asin(s1)
            if p.NAVL1_XTRACK_I <= 0:
                self.xtrack_i = 0.0
            elif abs(nu1) < math.radians(5):
                self.xtrack_i = clamp(self.xtrack_i + nu1 * p.NAVL1_XTRACK_I * dt, -0.1, 0.1)
            nu = nu1 + self.xtrack_i + nu2
        nu = self._indecision(nu, yaw)
        self.last_nu = nu
        nu = clamp(nu, -1.5708, 1.5708)
        self.lat_acc = k * gs * gs / max(self.l1_dist, 1e-3) * math.sin(nu)
        self.circling = False

    def loiter(self, c, radius: float, direction: int, pos, vel, yaw: float):
        """Circle centre c (N, E) at `radius` (already scaled), direction +1 clockwise."""
        p = self.p
        omega = 2.0 * math.pi / p.NAVL1_PERIOD
        kx, kv = omega * omega, 2.0 * p.NAVL1_DAMPING * omega
        k = 4.0 * p.NAVL1_DAMPING ** 2
        vn, ve = vel
        gs = max(math.hypot(vn, ve), 1.0)
        self.target_bearing = math.atan2(c[1] - pos[1], c[0] - pos[0])
        self.l1_dist = p.NAVL1_DAMPING * p.NAVL1_PERIOD * gs / math.pi
        an, ae = pos[0] - c[0], pos[1] - c[1]
        d = math.hypot(an, ae)
        if d > 0.1:
            un, ue = an / d, ae / d
        elif math.hypot(vn, ve) < 0.1:
            un, ue = math.cos(yaw), math.sin(yaw)
        else:
            un, ue = vn / math.hypot(vn, ve), ve / math.hypot(vn, ve)
        xv_cap = un * ve - ue * vn
        lv_cap = -(vn * un + ve * ue)
        nu = math.atan2(xv_cap, lv_cap)
        nu = self._indecision(nu, yaw)
        self.last_nu = nu
        nu = clamp(nu, -math.pi / 2, math.pi / 2)
        acc_cap = k * gs * gs / self.l1_dist * math.sin(nu)
        xv_circ = -lv_cap
        xe_circ = d - radius
        self.crosstrack = xe_circ
        pd = xe_circ * kx + xv_circ * kv
        vt = xv_cap * direction
        if lv_cap < 0 and vt < 0:
            pd = max(pd, 0.0)
        ctr = vt * vt / max(0.5 * radius, radius + xe_circ)
        acc_circ = direction * (pd + ctr)
        if xe_circ > 0 and direction * acc_cap < direction * acc_circ:
            self.lat_acc, self.circling = acc_cap, False
        else:
            self.lat_acc, self.circling = acc_circ, True

    def heading_hold(self, heading: float, yaw: float, vel):
        omega_a = 4.4428 / self.p.NAVL1_PERIOD
        nu = clamp(wrap_pi(heading - yaw), -math.pi / 2, math.pi / 2)
        gs = math.hypot(*vel)
        self.lat_acc = 2.0 * math.sin(nu) * gs * omega_a
        self.circling = False


@dataclass
class Leg:
    """The current NAV target as ArduPlane holds it (next_WP_loc and friends)."""
    kind: str  # "wp" | "loiter" | "heading"
    target: tuple[float, float, float]  # x, y, h (h: height above the origin's ellipsoid height)
    prev: tuple[float, float, float]
    crosstrack: bool = True
    accept: float = 0.0  # param2 (whole metres), 0: the turn distance
    passby: float = 0.0
    turn_angle_deg: float = 90.0
    radius: float = 0.0  # loiter radius as commanded (<= 1: WP_LOITER_RAD)
    direction: int = 1
    heading: float = 0.0
    offset: float = 0.0  # glide slope: target height - previous height, 0 = none
    started_loiter: bool = False  # loiter: the circle (not the approach) was reached once
    seq: int = -1
    # loiters that complete (NAV_LOITER_TURNS / _TIME): ArduPlane's angle sum and exit heading
    goal: str = "unlim"  # "unlim" | "turns" | "time"
    turns: float = 0.0
    time_s: float = 0.0
    xtrack_exit: bool = False
    following: tuple | None = None  # (x, y) of the next NAV item
    angle_sum: float = 0.0  # rad turned about the centre since the circle was reached
    old_bearing: float = 0.0
    timer: float | None = None
    phase: str = "goal"  # "goal", then "heading" (lining up with the next waypoint)


class ApAircraft:
    """The aircraft and its autopilot: the vehicle gives it NAV targets and steps it.

    Same surface as `model.Aircraft` for the vehicle's telemetry (`state`,
    `ground_velocity()`, `ground_speed()`, `course()`, `airspeed_cmd`)."""

    def __init__(self, x: float, y: float, z: float, heading: float, eas: float, params: ApParams | None = None,
                 airframe: Airframe | None = None, wind: Wind | None = None, origin_alt: float = 0.0,
                 curved: bool = True):
        self.p = params or ApParams()
        self.af = airframe or Airframe()
        self.wind = wind or Wind()
        self.origin_alt = origin_alt
        self.curved = curved
        h = z + self._drop(x, y)
        e2t = eas2tas(origin_alt + h)
        self.state = ApState(x, y, h, heading % (2 * math.pi), eas * e2t)
        self._update_atmosphere()
        self.new_airspeed: float | None = None  # DO_CHANGE_SPEED (EAS); None: AIRSPEED_CRUISE
        self.l1 = L1(self.p)
        self.tecs = Tecs(self.p)
        self.leg: Leg | None = None
        self.alt_target = h
        self.next_wp_crosstrack = False
        self.nav_clock = 0.0
        self._vdot = 0.0
        self.alpha = 0.0
        self.q = 0.0  # body pitch rate
        self.side = 0.0  # lateral acceleration lost to sideslip
        self.nav_roll = 0.0
        self._trim()
        self._sync()

    @property
    def airspeed_cmd(self) -> float:
        """The airspeed demand (EAS): the last DO_CHANGE_SPEED, else AIRSPEED_CRUISE."""
        return self.p.AIRSPEED_CRUISE if self.new_airspeed is None else self.new_airspeed

    @airspeed_cmd.setter
    def airspeed_cmd(self, v: float | None):
        self.new_airspeed = v

    # -- geometry helpers ------------------------------------------------------------------
    def height_of(self, x: float, y: float, z: float) -> float:
        return z + self._drop(x, y)

    def _drop(self, x: float, y: float) -> float:
        return (x * x + y * y) / (2.0 * EARTH_R) if self.curved else 0.0

    def _update_atmosphere(self):
        """EAS2TAS of the sensor and of the autopilot at the current height (once per step:
        the height only changes in the physics update)."""
        alt = self.origin_alt + self.state.h
        p = isa_pressure(alt)
        self._e2t = math.sqrt(RHO0 * GAS_R * (298.15 - LAPSE * alt) / p)
        t = self.af.ground_temp_c + 273.15 - LAPSE * (alt - self.origin_alt)
        self._ap_e2t = math.sqrt(RHO0 * GAS_R * t / p)

    def e2t(self) -> float:
        return self._e2t

    def ap_e2t(self) -> float:
        """The autopilot's EAS2TAS (see `autopilot_eas2tas`; the origin is taken as ground)."""
        return self._ap_e2t

    def air_velocity(self):
        s = self.state
        vh = s.tas * math.cos(s.gamma)
        return vh * math.sin(s.heading), vh * math.cos(s.heading), s.tas * math.sin(s.gamma)

    def ground_velocity(self) -> tuple[float, float, float]:
        ae, an, au = self.air_velocity()
        we, wn, wu = self.wind.velocity()
        return ae + we, an + wn, au + wu

    def ground_speed(self) -> float:
        ve, vn, _ = self.ground_velocity()
        return math.hypot(ve, vn)

    def course(self) -> float:
        ve, vn, _ = self.ground_velocity()
        if abs(ve) + abs(vn) < 1e-6:
            return self.state.heading
        return math.atan2(ve, vn)

    def eas(self) -> float:
        """What the airspeed sensor reads (and VFR_HUD reports): the pitot sees the air
        velocity along the body axis, TAS cos(alpha), as equivalent airspeed (less its
        zero-offset error)."""
        v = self.state.tas * math.cos(self.alpha) / self.e2t()
        return math.sqrt(max(v * v - self.af.pitot_offset_sq, 0.0))

    def _sync(self):
        s = self.state
        s.z = s.h - self._drop(s.x, s.y)
        s.vz = self.ground_velocity()[2]
        s.airspeed = s.tas
        s.omega = abs(s.turn_rate)
        s.load = 1.0 / max(math.cos(s.bank), 1e-3)

    # -- trim: start in steady level flight --------------------------------------------------
    def _aero(self, tas: float, load: float):
        af = self.af
        q_m = 0.5 * RHO0 * tas * tas * af.wing_area / af.mass
        cl = load * G / max(q_m, 1e-6)
        cd = af.cd0 + cl * cl / (math.pi * af.oswald * af.aspect)
        alpha = (cl - af.cl0) / af.cl_alpha
        return q_m * cd, alpha

    def _trim(self):
        """Steady level flight at the start airspeed (the sensor reading given as `eas`)."""
        s = self.state
        eas = s.tas / self.e2t()
        for _ in range(3):  # the sensor sees TAS cos(alpha), less its offset
            drag, alpha = self._aero(s.tas, 1.0)
            s.tas = math.sqrt(eas * eas + self.af.pitot_offset_sq) * self.e2t() / math.cos(alpha)
        self.alpha = alpha
        s.gamma = 0.0
        s.pitch = alpha
        s.throttle = clamp(drag / (G * self.af.thrust_per_g), 0.0, 1.0)
        tas_tecs = eas * self.ap_e2t()
        self.tecs.init(s.h, tas_tecs, 0.0, s.pitch, s.throttle)
        self.tecs.integ_thr = s.throttle - self.p.TRIM_THROTTLE / 100.0
        self.tecs.integ_seb = s.pitch * tas_tecs * G
        self.alt_target = s.h

    # -- NAV targets (set by the vehicle) -------------------------------------------------------
    def pos(self):
        s = self.state
        return (s.x, s.y, s.h)

    def begin_waypoint(self, target, accept: float = 0.0, passby: float = 0.0, following=None, seq: int = -1):
        """ArduPlane's set_next_WP for a NAV_WAYPOINT: `target` (x, y, h); `following` the next
        NAV item's (x, y) for the turn angle (None: 90 deg)."""
        s = self.state
        here = (s.x, s.y, s.h)
        if self.next_wp_crosstrack and self.leg is not None:
            prev, cross = self.leg.target, True
        else:
            prev, cross = here, False
            self.next_wp_crosstrack = True
        leg = Leg("wp", tuple(target), tuple(prev), cross, accept=float(int(max(accept, 0.0)) if accept < 256 else 255),
                  passby=float(int(clamp(passby, 0.0, 255.0))), seq=seq)
        if self._proportion(leg.prev, leg.target) >= 1.0:
            leg.prev = here
        self.leg = leg
        self._setup_glide_slope()
        if following is None:
            leg.turn_angle_deg = 90.0
        else:
            c1 = math.atan2(target[0] - leg.prev[0], target[1] - leg.prev[1])
            c2 = math.atan2(following[0] - target[0], following[1] - target[1])
            leg.turn_angle_deg = math.degrees(wrap_pi(c2 - c1))
        self._update_alt_target()

    def begin_loiter(self, center, radius: float = 0.0, direction: int = 1, seq: int = -1, from_here: bool = False,
                     goal: str = "unlim", turns: float = 0.0, time_s: float = 0.0, xtrack_exit: bool = False,
                     following=None):
        """NAV_LOITER_* / RTL / LOITER modes: circle `center` (x, y, h); radius <= 1:
        WP_LOITER_RAD (its sign: direction). `goal` "turns"/"time" complete (see
        `_loiter_goal`) and then leave when heading for `following` (x, y)."""
        s = self.state
        here = (s.x, s.y, s.h)
        if self.next_wp_crosstrack and self.leg is not None and not from_here:
            prev, cross = self.leg.target, True
        else:
            prev, cross = here, False
            self.next_wp_crosstrack = not from_here
        if abs(radius) <= 1.0:
            direction = -1 if (direction < 0 or self.p.WP_LOITER_RAD < 0) else 1
            radius = abs(self.p.WP_LOITER_RAD) if abs(self.p.WP_LOITER_RAD) > 1 else 60.0
        self.leg = Leg("loiter", tuple(center), tuple(prev), cross, radius=abs(radius), direction=direction, seq=seq,
                       goal=goal, turns=turns, time_s=time_s, xtrack_exit=xtrack_exit,
                       following=None if following is None else tuple(following))
        if self._proportion(self.leg.prev, self.leg.target) >= 1.0:
            self.leg.prev = here
        self._setup_glide_slope()
        self._update_alt_target()

    def loiter_flown_radius(self, radius: float) -> float:
        """The steady radius the loiter law settles on for a commanded `radius` at the current
        airspeed and height: the scaled radius r plus the radial error e that makes up for the
        airframe's turn deficit, e = (1 - k) V^2 / (R k omega^2), R = r + e (150 m -> 177 m)."""
        r = abs(radius) * self.ap_e2t() ** 2
        k = self.af.turn_efficiency
        om = 2.0 * math.pi / self.p.NAVL1_PERIOD
        c = (1.0 - k) * self.state.tas ** 2 / (k * om * om)
        return 0.5 * (r + math.sqrt(r * r + 4.0 * c))

    def begin_heading(self, heading: float, h: float):
        """Straight and level on `heading` at height h (the stub's non-AUTO modes)."""
        s = self.state
        self.leg = Leg("heading", (s.x, s.y, h), (s.x, s.y, h), False, heading=heading)
        self.alt_target = h

    def reset_crosstrack(self):
        """Mode change / set-current: the next leg starts from where the aircraft is."""
        self.next_wp_crosstrack = False

    # -- altitude target -------------------------------------------------------------------------
    def _proportion(self, a, b) -> float:
        s = self.state
        dx, dy = b[0] - a[0], b[1] - a[1]
        d2 = dx * dx + dy * dy
        if d2 < 0.001:
            return 1.0
        return ((s.x - a[0]) * dx + (s.y - a[1]) * dy) / d2

    def _setup_glide_slope(self):
        leg = self.leg
        if leg.kind == "heading":
            leg.offset = 0.0
            return
        # AUTO: slope when above 20 m relative (always, for us) or descending
        off = leg.target[2] - leg.prev[2]
        if self.p.GLIDE_SLOPE_MIN <= 0 or abs(off) < self.p.GLIDE_SLOPE_MIN:
            off = 0.0
        leg.offset = off

    def _update_alt_target(self):
        leg = self.leg
        if leg is None:
            return
        tgt = leg.target[2]
        if leg.kind == "loiter" and self.l1.circling:
            self.alt_target = tgt
            return
        if leg.kind != "heading" and leg.offset != 0 and self._proportion(leg.prev, leg.target) < 1.0:
            prop = clamp(1.0 - self._proportion(leg.prev, leg.target), 0.0, 1.0)
            t = tgt - leg.offset * prop
            if self.p.GLIDE_SLOPE_THR > 0 and leg.offset > 0 and (t - self.state.h) < -self.p.GLIDE_SLOPE_THR:
                s = self.state
                leg.offset = tgt - s.h
                t = tgt - leg.offset * prop
                if prop > 0:
                    leg.offset /= prop
            lo, hi = sorted((leg.prev[2], tgt))
            self.alt_target = clamp(t, lo, hi)
        else:
            self.alt_target = tgt

    # -- navigation tick (10 Hz) -------------------------------------------------------------------
    def turn_distance(self) -> float:
        """The acceptance distance of a waypoint with param2 = 0."""
        leg = self.leg
        d90 = min(self.p.WP_RADIUS * self.ap_e2t() ** 2, self.l1.l1_dist)
        a = abs(leg.turn_angle_deg)
        return d90 if a >= 90 else d90 * a / 90.0

    def _nav_tick(self):
        """L1 update and waypoint verification; returns ("Reached"|"Passed", dist) when the
        current waypoint completes."""
        leg = self.leg
        if leg is None:
            return None
        s = self.state
        ve, vn, _ = self.ground_velocity()
        pos = (s.y, s.x)
        vel = (vn, ve)
        yaw = s.heading
        done = None
        if leg.kind == "wp":
            tx, ty = leg.target[0], leg.target[1]
            if leg.passby > 0:
                d = math.hypot(tx - leg.prev[0], ty - leg.prev[1])
                if d > 0:
                    tx += (tx - leg.prev[0]) / d * leg.passby
                    ty += (ty - leg.prev[1]) / d * leg.passby
            a = (leg.prev[1], leg.prev[0]) if leg.crosstrack else pos
            self.l1.waypoint(a, (ty, tx), pos, vel, yaw, NAV_PERIOD)
            if leg.accept > 0:
                acc = leg.accept
            elif leg.passby == 0:
                acc = self.turn_distance()
            else:
                acc = 0.0
            dist = math.hypot(tx - s.x, ty - s.y)
            if dist <= acc:
                done = ("Reached", dist)
            elif self._proportion(leg.prev, (tx, ty)) >= 1.0:
                done = ("Passed", dist)
        elif leg.kind == "loiter":
            r = leg.radius * self.ap_e2t() ** 2
            far = math.hypot(leg.target[0] - s.x, leg.target[1] - s.y) > 3 * leg.radius
            if not leg.started_loiter and leg.crosstrack and far:
                self.l1.waypoint((leg.prev[1], leg.prev[0]), (leg.target[1], leg.target[0]), pos, vel, yaw, NAV_PERIOD)
            else:
                self.l1.loiter((leg.target[1], leg.target[0]), r, leg.direction, pos, vel, yaw)
            if not leg.started_loiter and (self.l1.circling or self._proportion(leg.prev, leg.target) > 1.0):
                leg.started_loiter = True
            done = self._loiter_goal(leg)
        else:
            self.l1.heading_hold(leg.heading, yaw, vel)
        self._update_alt_target()
        return done

    def _loiter_goal(self, leg: Leg):
        """ArduPlane's loiter bookkeeping: the angle turned about the centre (summed from when
        the circle is reached), the turns or time goal, then the exit once the ground course
        points at the next waypoint within 10 deg (+10 deg per further circle)."""
        tb = self.l1.target_bearing
        if leg.angle_sum == 0.0 and not self.l1.circling:
            pass
        elif leg.angle_sum == 0.0:
            leg.angle_sum = math.radians(0.01)
        else:
            leg.angle_sum += wrap_pi(tb - leg.old_bearing) * leg.direction
        leg.old_bearing = tb
        if leg.goal == "unlim":
            return None
        if leg.phase == "goal":
            if leg.goal == "turns":
                met = leg.angle_sum > 2 * math.pi * leg.turns and leg.angle_sum > math.radians(0.01)
            else:
                if leg.timer is None and self.l1.circling and leg.angle_sum > math.radians(0.01):
                    leg.timer = 0.0
                elif leg.timer is not None:
                    leg.timer += NAV_PERIOD
                met = leg.timer is not None and leg.timer > leg.time_s
            if not met:
                return None
            leg.phase, leg.angle_sum = "heading", 0.0
        s = self.state
        if leg.following is None:
            return self._loiter_exit(leg)
        fx, fy = leg.following
        if math.hypot(fx - leg.target[0], fy - leg.target[1]) < 1.05 * leg.radius:
            return self._loiter_exit(leg)
        bearing = math.atan2(fx - s.x, fy - s.y)
        tol = math.radians(10.0) * (1 + int(abs(leg.angle_sum) / (2 * math.pi)))
        if abs(wrap_pi(bearing - self.course())) <= tol:
            return self._loiter_exit(leg)
        return None

    def _loiter_exit(self, leg: Leg):
        if leg.xtrack_exit:  # the next leg crosstracks from where the loiter was left
            s = self.state
            leg.target = (s.x, s.y, leg.target[2])
        return ("Loiter", math.hypot(leg.target[0] - self.state.x, leg.target[1] - self.state.y))

    # -- physics and control (50 Hz) -------------------------------------------------------------------
    def step(self, dt: float):
        """Advance dt; returns the waypoint completion of a navigation tick in this step."""
        s, p, af = self.state, self.p, self.af
        self.wind.step(dt)
        done = None
        self.nav_clock += dt
        if self.nav_clock >= NAV_PERIOD - 1e-9:
            self.nav_clock -= NAV_PERIOD
            done = self._nav_tick()
        eas = self.eas()  # what the airspeed sensor reads
        e2t = self.ap_e2t()
        tas_meas = eas * e2t  # TECS's true airspeed: the reading times the autopilot's EAS2TAS
        # roll: demand from the lateral acceleration, limits, rate-limited first-order response
        lim = math.radians(p.ROLL_LIMIT_DEG)
        cp = math.cos(clamp(s.pitch, -math.radians(60), math.radians(60)))
        roll_dem = math.atan(self.l1.lat_acc / (G * cp))
        roll_dem = clamp(roll_dem, -math.radians(90), math.radians(90))
        roll_dem = clamp(roll_dem, -lim, lim)
        if p.STALL_PREVENTION:
            lf_max = eas / max(p.AIRSPEED_MIN, 1.0)
            dem = min(abs(roll_dem), math.radians(85))
            lf = 1.0 / math.sqrt(max(math.cos(dem), 1e-6))
            if lf_max <= 1.0:
                roll_dem = clamp(roll_dem, -math.radians(25), math.radians(25))
            elif lf_max < lf:
                rl = max(math.acos(min(1.0 / (lf_max * lf_max), 1.0)), math.radians(25))
                roll_dem = clamp(roll_dem, -rl, rl)
        self.nav_roll = roll_dem
        rmax = math.radians(p.RLL2SRV_RMAX) if p.RLL2SRV_RMAX > 0 else math.inf
        rate_dem = clamp((roll_dem - s.bank) / max(p.RLL2SRV_TCONST, 0.05), -rmax, rmax)
        s.roll_rate += (rate_dem - s.roll_rate) * min(dt / max(af.roll_lag, 1e-3), 1.0)
        s.bank += s.roll_rate * dt
        # TECS
        hgt_dem = self.alt_target
        climb = s.tas * math.sin(s.gamma) + self.wind.velocity()[2]
        thr, pitch_dem = self.tecs.update(dt, hgt_dem, self.airspeed_cmd, s.h, climb, tas_meas, self._vdot, e2t,
                                          self.nav_roll, math.cos(s.bank) ** 2)
        s.throttle += (thr - s.throttle) * min(dt / max(af.throttle_lag, 1e-3), 1.0)
        # pitch: body rate demand from the attitude error plus the turn coordination rate
        # (g / V tan(bank) sin(bank), what a level turn needs), reached with a lag; it moves the
        # angle of attack, whose lift turns the flight path (so a roll-in pulls g: the turn
        # starts hard and the aircraft balloons, until TECS takes the pitch back)
        v = max(s.tas, 3.0)
        cb = math.cos(s.bank)
        up_max, dn_max = math.radians(p.PTCH2SRV_RMAX_UP or 1e3), math.radians(p.PTCH2SRV_RMAX_DN or 1e3)
        q_dem = clamp((pitch_dem - s.pitch) / max(p.PTCH2SRV_TCONST, 0.05), -dn_max, up_max)
        if abs(s.pitch) < math.radians(70):
            b = clamp(s.bank, -math.radians(80), math.radians(80))
            q_dem += math.cos(s.pitch) * G / max(tas_meas, p.AIRSPEED_MIN * e2t, 1.0) * math.tan(b) * math.sin(b) * p.PTCH2SRV_RLL
        self.q += (q_dem - self.q) * min(dt / max(af.pitch_rate_lag, 1e-3), 1.0)
        q_m = 0.5 * RHO0 * v * v * af.wing_area / af.mass  # dynamic pressure x area / mass
        g_n = G * math.cos(s.gamma) * cb  # gravity across the flight path, in the lift direction
        # implicit step of alpha' = q - (lift(alpha) - g_n) / V (stiff: ~0.05 s time constant)
        k_a = q_m * af.cl_alpha / v
        self.alpha = (self.alpha + dt * (self.q - (q_m * af.cl0 - g_n) / v)) / (1.0 + dt * k_a)
        cl = af.cl0 + af.cl_alpha * self.alpha
        lift = q_m * cl
        drag = q_m * (af.cd0 + cl * cl / (math.pi * af.oswald * af.aspect))
        s.gamma = clamp(s.gamma + dt * (lift * cb - G * math.cos(s.gamma)) / v, -1.4, 1.4)
        s.pitch = s.gamma + self.alpha * cb
        thrust = s.throttle * af.thrust_per_g * G
        vdot = thrust - drag - G * math.sin(s.gamma)
        self._vdot = vdot
        # horizontal: the lift's horizontal part turns the path, less the airframe's sideslip loss
        vh = s.tas * math.cos(s.gamma)
        lat = lift * math.sin(s.bank)
        loss = (1.0 - af.turn_efficiency) * lat
        self.side = loss if af.sideslip_lag <= 0 else self.side + (loss - self.side) * min(dt / af.sideslip_lag, 1.0)
        s.turn_rate = (lat - self.side) / max(vh, 1.0)
        hmid = s.heading + 0.5 * s.turn_rate * dt
        tas_mid = s.tas + 0.5 * vdot * dt
        we, wn, wu = self.wind.velocity()
        vhm = tas_mid * math.cos(s.gamma)
        s.x += (vhm * math.sin(hmid) + we) * dt
        s.y += (vhm * math.cos(hmid) + wn) * dt
        s.h += (tas_mid * math.sin(s.gamma) + wu) * dt
        s.heading = (s.heading + s.turn_rate * dt) % (2 * math.pi)
        s.tas = max(s.tas + vdot * dt, 3.0)
        s.theta = s.pitch
        self._update_atmosphere()
        self._sync()
        return done


def simulate(waypoints, radii, params: ApParams | None = None, start=(0.0, 0.0, 100.0, 0.0, 22.0),
             wind=(0.0, 0.0, 0.0), dt: float = 0.02, origin_alt: float = 584.0, max_time: float | None = None,
             airframe: Airframe | None = None, sample_every: int = 1):
    """Fly a waypoint polyline as ArduPlane does in AUTO, without the vehicle around it: the
    reference that the planner's Rust copy (src/plan/apmodel/) is tested against.

    `waypoints`: [(x, y, z)] ENU metres, z the height above the origin (flat world, like
    SITL); `radii`: the acceptance radius (param2) of each, 0 = ArduPlane's turn distance
    (one value for all, or one per waypoint); `start`: (x, y, z, heading deg, EAS m/s) in
    steady level flight; the first leg starts from there (as after AUTO starts), the others
    from the previous waypoint. Returns dict(events=[(index, t, x, y, z, how, dist)],
    samples=[(t, x, y, z, eas, bank)], length_m (3-D ground track), duration_s)."""
    n = len(waypoints)
    if len(radii) not in (1, n):
        raise ValueError(f"{len(radii)} acceptance radii for {n} waypoints")
    p = params or ApParams()
    x, y, z, hdg, eas = start
    ac = ApAircraft(x, y, z, math.radians(hdg), eas, p, airframe, Wind(wind[0], wind[1], up=wind[2]), origin_alt,
                    curved=False)
    ac.reset_crosstrack()
    length = sum(math.dist(a, b) for a, b in zip([(x, y, z)] + list(waypoints), waypoints))
    limit = max_time if max_time is not None else 600.0 + 10.0 * length / max(eas, 1.0)

    def begin(i):
        r = radii[i] if len(radii) == n else radii[0]
        ac.begin_waypoint(tuple(waypoints[i]), accept=r, following=tuple(waypoints[i + 1][:2]) if i + 1 < n else None)

    events, samples = [], [(0.0, x, y, z, ac.eas(), 0.0)]
    flown, t, i, k = 0.0, 0.0, 0, 0
    if n:
        begin(0)
    while i < n:
        if t > limit:
            raise RuntimeError(f"waypoint {i} not reached in {limit:.0f} s")
        s = ac.state
        p0 = (s.x, s.y, s.z)
        done = ac.step(dt)
        k += 1
        t = k * dt
        flown += math.dist(p0, (s.x, s.y, s.z))
        if k % sample_every == 0:
            samples.append((t, s.x, s.y, s.z, ac.eas(), s.bank))
        if done is not None:
            events.append((i, t, s.x, s.y, s.z, done[0], done[1]))
            i += 1
            if i < n:
                begin(i)
    return dict(events=events, samples=samples, length_m=flown, duration_s=t)
