"""stub.py's flags and the mission-file reader (no sockets)."""

import math
import os

import pytest

from rendezvous_sitl import scenario
from rendezvous_sitl.cli import build_config, parser
from rendezvous_sitl.vehicle import AUTO

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "two_uavs.toml")


def cfg(*argv):
    return build_config(parser().parse_args(list(argv)))


def test_mission_file_supplies_identity_start_and_limits():
    c = cfg("--mission", DATA, "--uav", "bravo")
    assert (c.uav_id, c.sysid, c.start, c.heading_deg, c.airspeed) == ("bravo", 12, (500.0, 0.0, 110.0), 315.0, 20.0)
    assert (c.origin.lat, c.origin.lon, c.origin.alt_m) == (-35.363262, 149.165237, 584.0)
    assert c.limits.load_factor == 1.5 and c.wp_radius == 4.0  # from [aircraft]
    a = cfg("--mission", DATA, "--uav", "alpha")
    assert a.airspeed == 22.0  # [aircraft] default
    with pytest.raises(SystemExit):
        cfg("--mission", DATA)  # two UAVs: --uav needed
    with pytest.raises(KeyError):
        cfg("--mission", DATA, "--uav", "charlie")


def test_flags_override_and_defaults():
    c = cfg("--mission", DATA, "--uav", "alpha", "--sysid", "40", "--heading", "10", "--load-factor", "2",
            "--exact-readback", "--request-int", "--rerequest-ms", "250", "--mode", "AUTO", "--armed",
            "--wind-north", "3", "--wind-east", "-2", "--wp-radius", "7")
    assert (c.sysid, c.heading_deg, c.limits.load_factor, c.wp_radius) == (40, 10.0, 2.0, 7.0)
    assert not c.ardupilot_readback and c.request_int and c.rerequest_ms == 250
    assert c.mode == AUTO and c.armed and (c.wind_n, c.wind_e) == (3.0, -2.0)
    d = cfg("--position", "1", "2", "3")
    assert d.sysid == 1 and d.limits.load_factor == 1.414 and d.ardupilot_readback and not d.request_int
    assert d.wp_radius == 10.0 and d.start == (1.0, 2.0, 3.0)
    assert abs(math.degrees(d.limits.bank_max) - 45.0) < 0.01


def test_scenario_reader_ignores_other_keys():
    mf = scenario.load(DATA)
    assert [u.id for u in mf.uavs] == ["alpha", "bravo"]
    assert mf.uav("alpha").acceptance_radius_m == 4.0


def test_guidance_flag_defaults_to_ap():
    from rendezvous_sitl.vehicle import Config

    assert Config().guidance == "ap"
    c = cfg("--position", "1", "2", "3")
    assert c.guidance == "ap"
    assert (c.limits.lookahead3d_r, c.limits.lookahead3d_s) == (0.3, 0.2)
    c = cfg("--guidance", "paper3d", "--lookahead3d-r", "0.5", "--lookahead3d-s", "0.1")
    assert c.guidance == "paper3d" and (c.limits.lookahead3d_r, c.limits.lookahead3d_s) == (0.5, 0.1)
    with pytest.raises(SystemExit):
        cfg("--guidance", "2d")  # superseded by "ap"


def test_ap_parameters_from_plane_parm_file_and_flags():
    c = cfg("--position", "1", "2", "3")
    ap = c.ap  # ArduPilot SITL's plane.parm
    assert (ap.AIRSPEED_CRUISE, ap.AIRSPEED_MIN, ap.AIRSPEED_MAX, ap.ROLL_LIMIT_DEG) == (20.0, 10.0, 30.0, 65.0)
    assert (ap.TECS_CLMB_MAX, ap.TECS_SINK_MAX, ap.NAVL1_PERIOD, ap.NAVL1_DAMPING) == (5.0, 5.0, 15.0, 0.75)
    assert (ap.WP_RADIUS, ap.WP_LOITER_RAD) == (50.0, 80.0)
    # the mission file's airspeed limits and cruise; flags; --param by ArduPlane name
    m = cfg("--mission", DATA, "--uav", "bravo", "--max-climb", "3", "--loiter-radius", "120",
            "--param", "NAVL1_PERIOD", "12", "--param", "roll_limit_deg", "45")
    assert m.ap.AIRSPEED_CRUISE == 20.0 and m.ap.TECS_CLMB_MAX == 3.0 and m.ap.WP_LOITER_RAD == 120.0
    assert m.ap.NAVL1_PERIOD == 12.0 and m.ap.ROLL_LIMIT_DEG == 45.0
    assert m.ap.WP_RADIUS == 50.0  # the file's acceptance radius goes into param2, not WP_RADIUS
    with pytest.raises(SystemExit, match="NAVL1_PERIO"):
        cfg("--param", "NAVL1_PERIO", "12")
    with pytest.raises(SystemExit, match="not a number"):
        cfg("--param", "WP_RADIUS", "x")
    g = cfg("--gust-std", "1.5", "--gust-tau", "3", "--seed", "4")
    assert (g.gust_std, g.gust_tau) == (1.5, 3.0) and g.wind_seed is not None


def test_airspeed_range_reads_answer_as_arduplane_does(tmp_path):
    """PARAM_REQUEST_READ of AIRSPEED_MIN/MAX: plane.parm's 10/30 (INT16, as ArduPlane 4.5.6 types
    them) where neither the mission file nor a flag gives a range, in both flight models; else
    the file's or the flag's range."""
    from conftest import Wire
    from rendezvous_sitl.mav import mavlink as C
    from rendezvous_sitl.vehicle import Vehicle

    def answers(c):
        veh, w, got = Vehicle(c), Wire(), {}
        for name in ("AIRSPEED_MIN", "AIRSPEED_MAX"):
            veh.handle(w.up(C.MAVLink_param_request_read_message(c.sysid, 1, name.encode(), -1)), 0)
            (pv,) = w.down(veh.drain())
            assert pv.param_id == name and pv.param_type == C.MAV_PARAM_TYPE_INT16, pv
            got[name] = pv.param_value
        return got["AIRSPEED_MIN"], got["AIRSPEED_MAX"]

    for guidance in ("ap", "paper3d"):
        assert answers(cfg("--mission", DATA, "--uav", "alpha", "--guidance", guidance)) == (10.0, 30.0), guidance
        flags = cfg("--mission", DATA, "--uav", "alpha", "--guidance", guidance, "--min-airspeed", "12",
                    "--max-airspeed", "26")
        assert answers(flags) == (12.0, 26.0), guidance
        written = tmp_path / f"ranged-{guidance}.toml"
        text = open(DATA).read().replace("max_load_factor = 1.5", "max_load_factor = 1.5\nmin_airspeed_mps = 15.0\n"
                                         "max_airspeed_mps = 27.0")
        written.write_text(text)
        assert answers(cfg("--mission", str(written), "--uav", "alpha", "--guidance", guidance)) == (15.0, 27.0)
