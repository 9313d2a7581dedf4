"""Reads what a stub needs from a rendezvous mission file (TOML); other keys are ignored."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass

from .geo import Origin


@dataclass
class UavStart:
    id: str
    sysid: int
    position: tuple[float, float, float]
    heading_deg: float
    airspeed_mps: float
    min_airspeed_mps: float | None
    max_airspeed_mps: float | None
    max_load_factor: float | None
    acceptance_radius_m: float | None


@dataclass
class MissionFile:
    origin: Origin
    uavs: list[UavStart]

    def uav(self, uav_id: str) -> UavStart:
        for u in self.uavs:
            if u.id == uav_id:
                return u
        raise KeyError(f"no [[uav]] with id {uav_id!r} (have: {', '.join(u.id for u in self.uavs)})")


def load(path: str) -> MissionFile:
    with open(path, "rb") as f:
        doc = tomllib.load(f)
    o = doc["origin"]
    origin = Origin(float(o["lat"]), float(o["lon"]), float(o["alt_m"]))
    ac = doc.get("aircraft", {})
    uavs = []
    for u in doc.get("uav", []):
        def pick(key, default=None):
            v = u.get(key, ac.get(key, default))
            return None if v is None else float(v)
        pos = u["position"]
        uavs.append(UavStart(
            id=str(u["id"]), sysid=int(u["sysid"]),
            position=(float(pos[0]), float(pos[1]), float(pos[2])),
            heading_deg=float(u["heading_deg"]),
            airspeed_mps=pick("airspeed_mps", 20.0),
            min_airspeed_mps=pick("min_airspeed_mps"),
            max_airspeed_mps=pick("max_airspeed_mps"),
            max_load_factor=pick("max_load_factor"),
            acceptance_radius_m=pick("acceptance_radius_m"),
        ))
    return MissionFile(origin, uavs)
