"""WGS84 geodesy: geodetic <-> ECEF <-> local ENU, exact (no flat-earth approximation).

The local frame is the tangent plane at the origin (x east, y north, z up along the
ellipsoid normal), as in the mission file. Altitudes are heights above the ellipsoid;
the mission file's `origin.alt_m` is taken as the origin's height (no geoid model), which
is what the Rust side does too, so the two agree to well below a millimetre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

A = 6378137.0
F = 1.0 / 298.257223563
B = A * (1.0 - F)
E2 = F * (2.0 - F)  # first eccentricity squared
EP2 = E2 / (1.0 - E2)  # second eccentricity squared


def geodetic_to_ecef(lat_deg: float, lon_deg: float, h: float) -> tuple[float, float, float]:
    lat = math.radians(lat_deg)
    lon = math.radians(lon_deg)
    sl, cl = math.sin(lat), math.cos(lat)
    n = A / math.sqrt(1.0 - E2 * sl * sl)
    return ((n + h) * cl * math.cos(lon), (n + h) * cl * math.sin(lon), (n * (1.0 - E2) + h) * sl)


def ecef_to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Bowring's start value refined by Newton-like iteration to full double precision."""
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    if p < 1e-9:  # on the polar axis
        lat = math.copysign(math.pi / 2, z)
        return math.degrees(lat), math.degrees(lon), abs(z) - B
    # Bowring's formula as the first guess
    theta = math.atan2(z * A, p * B)
    lat = math.atan2(z + EP2 * B * math.sin(theta) ** 3, p - E2 * A * math.cos(theta) ** 3)
    for _ in range(5):
        sl = math.sin(lat)
        n = A / math.sqrt(1.0 - E2 * sl * sl)
        h = p / math.cos(lat) - n if abs(lat) < math.radians(80) else z / sl - n * (1.0 - E2)
        new = math.atan2(z, p * (1.0 - E2 * n / (n + h)))
        if abs(new - lat) < 1e-15:
            lat = new
            break
        lat = new
    sl, cl = math.sin(lat), math.cos(lat)
    n = A / math.sqrt(1.0 - E2 * sl * sl)
    if abs(cl) > 1e-3:
        h = p / cl - n
    else:
        h = z / sl - n * (1.0 - E2)
    return math.degrees(lat), math.degrees(lon), h


@dataclass(frozen=True)
class Origin:
    """Geodetic origin of the local ENU frame (alt_m: height of z = 0)."""

    lat: float
    lon: float
    alt_m: float

    def _rot(self):
        lat = math.radians(self.lat)
        lon = math.radians(self.lon)
        return math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)

    def enu_to_geodetic(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        sphi, cphi, slam, clam = self._rot()
        x0, y0, z0 = geodetic_to_ecef(self.lat, self.lon, self.alt_m)
        dx = -slam * e - sphi * clam * n + cphi * clam * u
        dy = clam * e - sphi * slam * n + cphi * slam * u
        dz = cphi * n + sphi * u
        return ecef_to_geodetic(x0 + dx, y0 + dy, z0 + dz)

    def geodetic_to_enu(self, lat: float, lon: float, h: float) -> tuple[float, float, float]:
        sphi, cphi, slam, clam = self._rot()
        x0, y0, z0 = geodetic_to_ecef(self.lat, self.lon, self.alt_m)
        x, y, z = geodetic_to_ecef(lat, lon, h)
        dx, dy, dz = x - x0, y - y0, z - z0
        e = -slam * dx + clam * dy
        n = -sphi * clam * dx - sphi * slam * dy + cphi * dz
        u = cphi * clam * dx + cphi * slam * dy + sphi * dz
        return e, n, u


# ArduPilot's metres per 1e-7 degree (a 6378100 m sphere), its LOCATION_SCALING_FACTOR.
ARDUPILOT_M_PER_DEG = 0.011131884502145034 * 1e7


@dataclass(frozen=True)
class ArduPilotOrigin:
    """The local frame of ArduPilot's SITL world (and of ArduPilot's own navigation): flat,
    north = dlat x 111318.8 m/deg, east = dlon x the same x cos(mid latitude), height =
    altitude. SITL integrates its aircraft in these metres, so a mission given in lat/lon is
    flown 0.33 % longer north-south and 0.11 % shorter east-west (at 35 deg latitude) than
    its WGS84 lengths: a stand-in for SITL must live in the same world."""

    lat: float
    lon: float
    alt_m: float

    def _lon_scale(self, lat: float) -> float:
        return max(math.cos(math.radians(0.5 * (self.lat + lat))), 0.01)

    def enu_to_geodetic(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        lat = self.lat + n / ARDUPILOT_M_PER_DEG
        return lat, self.lon + e / (ARDUPILOT_M_PER_DEG * self._lon_scale(lat)), self.alt_m + u

    def geodetic_to_enu(self, lat: float, lon: float, h: float) -> tuple[float, float, float]:
        return ((lon - self.lon) * ARDUPILOT_M_PER_DEG * self._lon_scale(lat), (lat - self.lat) * ARDUPILOT_M_PER_DEG,
                h - self.alt_m)
