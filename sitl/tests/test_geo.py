import math
import random

from rendezvous_sitl import geo

# Reference values computed with GeographicLib 2.1.2 CartConvert (WGS84), printed to 1e-6 m.
CANBERRA = geo.Origin(-35.363262, 149.165237, 584.0)
ZURICH = geo.Origin(47.397742, 8.545594, 488.0)


def test_published_reference_values():
    # Published examples: the `geodetic-to-ecef` npm package's README (WGS84, h = 0) ...
    for (lat, lon), want in (((37.8043722, -122.2708026), (-2694044.4111565403, -4266368.805493665, 3888310.602276871)),
                             ((-36.867, 174.767), (-5087568.564323121, 465959.663344287, -3805595.1124150762))):
        got = geo.geodetic_to_ecef(lat, lon, 0.0)
        assert max(abs(g - w) for g, w in zip(got, want)) < 1e-6
        back = geo.ecef_to_geodetic(*want)
        assert abs(back[0] - lat) < 1e-12 and abs(back[1] - lon) < 1e-12 and abs(back[2]) < 1e-6
    # ... and MATLAB's geodetic2ecef example for Paris (km, 5 significant digits)
    x, y, z = (v / 1000 for v in geo.geodetic_to_ecef(48.8562, 2.3508, 67.4))
    assert (round(x, 1), round(y, 4), round(z, 1)) == (4201.0, 172.4603, 4780.1)


def test_ecef_reference_value():
    x, y, z = geo.geodetic_to_ecef(33.3, 44.4, 6000.0)
    assert abs(x - 3816209.604493) < 1e-5
    assert abs(y - 3737108.550254) < 1e-5
    assert abs(z - 3485109.572568) < 1e-5
    # pole and equator (exact by definition)
    assert abs(geo.geodetic_to_ecef(90.0, 0.0, 0.0)[2] - 6356752.314245179) < 1e-6
    assert geo.geodetic_to_ecef(0.0, 0.0, 0.0) == (6378137.0, 0.0, 0.0)


def test_enu_reference_values():
    e, n, u = ZURICH.geodetic_to_enu(47.40, 8.55, 600.0)
    assert max(abs(e - 332.624828), abs(n - 251.074380), abs(u - 111.986396)) < 1e-5
    e, n, u = CANBERRA.geodetic_to_enu(-35.30, 149.25, 700.0)
    assert max(abs(e - 7710.353890), abs(n - 7016.178222), abs(u - 107.473741)) < 1e-5
    lat, lon, h = CANBERRA.enu_to_geodetic(1500.0, -2500.0, 120.0)
    assert abs(lat - -35.38579156640374) < 1e-11  # ~1 micrometre
    assert abs(lon - 149.18174452256994) < 1e-11
    assert abs(h - 704.667710072) < 1e-6


def test_round_trip_millimetres():
    rng = random.Random(7)
    for origin in (CANBERRA, ZURICH, geo.Origin(78.2, 15.6, 10.0), geo.Origin(0.0, -179.9, 0.0)):
        for _ in range(200):
            p = (rng.uniform(-20000, 20000), rng.uniform(-20000, 20000), rng.uniform(-100, 3000))
            q = origin.geodetic_to_enu(*origin.enu_to_geodetic(*p))
            assert math.dist(p, q) < 1e-6


def test_ecef_round_trip_high_latitude_and_altitude():
    for lat in (-89.999, -60.0, 0.0, 45.0, 89.9999):
        for h in (-100.0, 0.0, 10000.0, 400000.0):
            back = geo.ecef_to_geodetic(*geo.geodetic_to_ecef(lat, 12.5, h))
            assert abs(back[0] - lat) < 1e-12 and abs(back[2] - h) < 1e-6
