//! Seeded families of fields (issue 23): the kinds of field a new user tries, each a valid
//! [`Scenario`] with the default aircraft (`guidance = "autopilot"`, [`Aircraft::default`])
//! and the mission file's defaults elsewhere, deterministic from `(family, seed)`.
//!
//! Every field leaves a fixed-wing room to leave its start and to reach the target: no
//! obstacle comes within `clearance_m +` [`ROOM_MARGIN_M`] of a level disc of two turn
//! radii ([`super::turn_radius_m`] at the maximum airspeed and the ceiling's true airspeed)
//! around each UAV's start and around the target (for `climb` and `descend`, of a column
//! from the UAVs' altitude to the target's, where a helix flies); each of those keeps two
//! turn radii plus the margin from every side face of the box; UAVs are at least
//! [`MIN_UAV_SEPARATION_M`] apart horizontally and head within [`HEADING_SPREAD_DEG`] of the
//! bearing to the target. Outside `climb` and `descend`, no UAV starts more than
//! [`GRADIENT_SHARE`] of its gradient limit (on the straight line) above or below the target.

use super::fields::{FIELD_ORIGIN, field, range};
use super::room::{FreeCylinder, gradient_limits, side_room, turn_radius_m};
use crate::geometry::{Obstacle, Vec3};
use crate::ids::SystemId;
use crate::scenario::{Aircraft, Bounds, DEFAULT_K, Scenario, UavSpec};
use fastrand::Rng;
use std::fmt;
use std::str::FromStr;

/// How much farther than the clearance obstacles stay from the free room, metres.
pub const ROOM_MARGIN_M: f64 = 5.0;
/// Largest angle between a UAV's heading and its bearing to the target, degrees.
pub const HEADING_SPREAD_DEG: f64 = 30.0;
/// Smallest horizontal distance between two UAVs' starts, metres.
pub const MIN_UAV_SEPARATION_M: f64 = 100.0;
/// Share of the gradient limit the straight line from a UAV to the target may need
/// (families other than `climb` and `descend`), so the height change fits a route longer
/// than the straight line.
pub const GRADIENT_SHARE: f64 = 0.6;
/// Height change of the `climb` and `descend` families' target from the UAVs' base
/// altitude, metres (each UAV starts within [`CLIMB_BAND_M`] of that base).
pub const CLIMB_HEIGHT_M: f64 = 200.0;
pub const CLIMB_BAND_M: f64 = 10.0;

/// A family of generated fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// Like the paper's field: 3 UAVs, 26 spheres in a 5 km box, spheres at altitudes
    /// across the box, UAVs at a range of starting altitudes.
    Paper,
    /// 10 UAVs, 200 spheres of 18-130 m in the 5 km x 5 km x 1.5 km box of the dense fields.
    D200,
    /// 20 UAVs, 1000 spheres, the same box.
    D1000,
    /// 50 UAVs, 5000 spheres, the same box.
    D5000,
    /// A small city: 30-100 vertical cylinders (base 0, 15-250 m tall, radius 10-60 m),
    /// 3-5 UAVs and the target at 100-150 m.
    City,
    /// 3-5 UAVs, some spheres and buildings, the target [`CLIMB_HEIGHT_M`] above the UAVs.
    Climb,
    /// As `climb`, the target [`CLIMB_HEIGHT_M`] below the UAVs.
    Descend,
}

impl Family {
    pub const ALL: [Family; 7] =
        [Family::Paper, Family::D200, Family::D1000, Family::D5000, Family::City, Family::Climb, Family::Descend];

    pub fn name(self) -> &'static str {
        match self {
            Family::Paper => "paper",
            Family::D200 => "d200",
            Family::D1000 => "d1000",
            Family::D5000 => "d5000",
            Family::City => "city",
            Family::Climb => "climb",
            Family::Descend => "descend",
        }
    }

    fn index(self) -> u64 {
        Family::ALL.iter().position(|&f| f == self).expect("every family is in ALL") as u64
    }

    fn spec(self) -> Spec {
        let dense = |uavs: usize, spheres: usize| Spec {
            size_m: 5000.0,
            pad_m: 0.0,
            floor_z: 50.0,
            ceiling_z: 1500.0,
            uavs: (uavs, uavs),
            target_z: (450.0, 1050.0),
            uav_z: Altitudes::Band(300.0, 1200.0),
            target_distance_m: (2000.0, 6500.0),
            spheres: (spheres, spheres, 18.0, 130.0),
            buildings: (0, 0, 0.0, 0.0, 0.0, 0.0),
        };
        match self {
            Family::Paper => Spec {
                size_m: 5000.0,
                pad_m: 0.0,
                floor_z: 50.0,
                ceiling_z: 700.0,
                uavs: (3, 3),
                target_z: (200.0, 400.0),
                uav_z: Altitudes::Band(120.0, 480.0),
                target_distance_m: (2500.0, 6500.0),
                spheres: (26, 26, 10.0, 40.0),
                buildings: (0, 0, 0.0, 0.0, 0.0, 0.0),
            },
            Family::D200 => dense(10, 200),
            Family::D1000 => dense(20, 1000),
            Family::D5000 => dense(50, 5000),
            Family::City => Spec {
                size_m: 2000.0,
                pad_m: 400.0,
                floor_z: 30.0,
                ceiling_z: 400.0,
                uavs: (3, 5),
                target_z: (100.0, 150.0),
                uav_z: Altitudes::Band(100.0, 150.0),
                target_distance_m: (1000.0, 3500.0),
                spheres: (0, 0, 0.0, 0.0),
                buildings: (30, 100, 10.0, 60.0, 15.0, 250.0),
            },
            Family::Climb | Family::Descend => Spec {
                size_m: 4000.0,
                pad_m: 0.0,
                floor_z: 50.0,
                ceiling_z: 700.0,
                uavs: (3, 5),
                target_z: if self == Family::Climb { (310.0, 450.0) } else { (100.0, 250.0) },
                uav_z: Altitudes::Climb(if self == Family::Climb { -CLIMB_HEIGHT_M } else { CLIMB_HEIGHT_M }),
                target_distance_m: (800.0, 3500.0),
                spheres: (10, 30, 15.0, 60.0),
                buildings: (0, 8, 20.0, 50.0, 50.0, 350.0),
            },
        }
    }
}

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is no family.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown field family \"{0}\" (expected one of paper, d200, d1000, d5000, city, climb, descend)")]
pub struct UnknownFamily(pub String);

impl FromStr for Family {
    type Err = UnknownFamily;
    fn from_str(s: &str) -> Result<Family, UnknownFamily> {
        Family::ALL.into_iter().find(|f| f.name() == s).ok_or_else(|| UnknownFamily(s.to_string()))
    }
}

/// Where the UAVs start in height.
#[derive(Debug, Clone, Copy)]
enum Altitudes {
    /// Anywhere in `lo..hi`, within [`GRADIENT_SHARE`] of the gradient limit of the target.
    Band(f64, f64),
    /// This far from the target's altitude (within [`CLIMB_BAND_M`]), in a free column.
    Climb(f64),
}

/// One family's shape.
#[derive(Debug, Clone, Copy)]
struct Spec {
    /// Side of the square where obstacles stand, metres, from the origin.
    size_m: f64,
    /// How far the box reaches beyond that square on every side.
    pad_m: f64,
    floor_z: f64,
    ceiling_z: f64,
    /// Fewest and most UAVs.
    uavs: (usize, usize),
    target_z: (f64, f64),
    uav_z: Altitudes,
    /// Horizontal distance of each UAV's start from the target.
    target_distance_m: (f64, f64),
    /// Fewest and most spheres, smallest and largest radius (centres anywhere in the box).
    spheres: (usize, usize, f64, f64),
    /// Fewest and most buildings, smallest and largest radius, lowest and highest top.
    buildings: (usize, usize, f64, f64, f64, f64),
}

/// Uniform in `[lo, hi)`, to a tenth (of a metre, of a degree): a field reads like a
/// hand-written mission file, and its file holds exactly the generated numbers.
fn tenth(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    (range(rng, lo, hi) * 10.0).round() / 10.0
}

/// A count in `lo..=hi`.
fn count(rng: &mut Rng, (lo, hi): (usize, usize)) -> usize {
    rng.usize(lo..=hi)
}

/// The field of `family` from `seed`.
pub fn family_field(family: Family, seed: u64) -> Scenario {
    let mut rng = Rng::with_seed(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (0xF1E1_D500_0023 + family.index()));
    let spec = family.spec();
    let aircraft = Aircraft::default();
    let lo = -spec.pad_m;
    let hi = spec.size_m + spec.pad_m;
    let bounds = Bounds { min: Vec3::new(lo, lo, spec.floor_z), max: Vec3::new(hi, hi, spec.ceiling_z) };
    let turn = turn_radius_m(&aircraft, FIELD_ORIGIN.alt_m, spec.ceiling_z);
    let room = 2.0 * turn;
    let keep_out = aircraft.clearance_m + ROOM_MARGIN_M;
    let inner = room + ROOM_MARGIN_M;
    let gradient = gradient_limits(&aircraft, FIELD_ORIGIN.alt_m, spec.ceiling_z);

    let target = loop {
        // The target in the north-east quarter of the inner box.
        let mid = 0.5 * (lo + hi);
        let t = Vec3::new(
            tenth(&mut rng, mid, hi - inner),
            tenth(&mut rng, mid, hi - inner),
            tenth(&mut rng, spec.target_z.0, spec.target_z.1),
        );
        if side_room(&bounds, t) >= inner {
            break t;
        }
    };
    let n = count(&mut rng, spec.uavs);
    let mut uavs: Vec<UavSpec> = Vec::with_capacity(n);
    let mut tries = 0;
    while uavs.len() < n {
        tries += 1;
        assert!(tries < 1_000_000, "{family} seed {seed}: no room for {n} UAVs");
        let d = range(&mut rng, spec.target_distance_m.0, spec.target_distance_m.1);
        let bearing = range(&mut rng, 0.0, std::f64::consts::TAU);
        let round = |x: f64| (x * 10.0).round() / 10.0;
        let z = match spec.uav_z {
            Altitudes::Band(zl, zh) => tenth(&mut rng, zl, zh),
            Altitudes::Climb(dz) => round(target.z + dz + range(&mut rng, -CLIMB_BAND_M, CLIMB_BAND_M)),
        };
        let p = Vec3::new(round(target.x + d * bearing.sin()), round(target.y + d * bearing.cos()), z);
        if side_room(&bounds, p) < inner
            || (matches!(spec.uav_z, Altitudes::Band(..))
                && (z - target.z).abs() > GRADIENT_SHARE * gradient.limit_for(target.z - z) * d)
            || uavs.iter().any(|u| (u.position.x - p.x).hypot(u.position.y - p.y) < MIN_UAV_SEPARATION_M)
        {
            continue;
        }
        let to_target = (target.x - p.x).atan2(target.y - p.y).to_degrees();
        // Within the spread after rounding to a tenth of a degree.
        let spread = HEADING_SPREAD_DEG - 0.1;
        let heading = round((to_target + range(&mut rng, -spread, spread)).rem_euclid(360.0)) % 360.0;
        let i = uavs.len() + 1;
        uavs.push(UavSpec {
            id: format!("uav{i}"),
            sysid: SystemId(i as u8),
            position: p,
            heading_deg: heading,
            aircraft,
            airspeed_range: crate::scenario::AirspeedRangeSource::File,
        });
    }
    let rooms = free_rooms(&uavs, target, room, matches!(spec.uav_z, Altitudes::Climb(_)));
    let obstacles = obstacles(&mut rng, &spec, &bounds, &rooms, keep_out, family, seed);
    field(format!("{family}-{seed}"), DEFAULT_K, bounds, target, obstacles, uavs)
}

/// The free room of every UAV and of the target, `radius` wide: level discs, or with
/// `columns` vertical columns from each start's altitude to the target's and around the
/// target over every UAV's altitude.
fn free_rooms(uavs: &[UavSpec], target: Vec3, radius: f64, columns: bool) -> Vec<FreeCylinder> {
    let mut rooms: Vec<FreeCylinder> = uavs
        .iter()
        .map(|u| {
            if columns {
                FreeCylinder::column(u.position, target.z, radius)
            } else {
                FreeCylinder::disc(u.position, radius)
            }
        })
        .collect();
    let mut t = FreeCylinder::disc(target, radius);
    if columns {
        for u in uavs {
            t.z_lo = t.z_lo.min(u.position.z);
            t.z_hi = t.z_hi.max(u.position.z);
        }
    }
    rooms.push(t);
    rooms
}

/// The family's spheres and buildings, none within `keep_out` of any free room.
fn obstacles(
    rng: &mut Rng,
    spec: &Spec,
    bounds: &Bounds,
    rooms: &[FreeCylinder],
    keep_out: f64,
    family: Family,
    seed: u64,
) -> Vec<Obstacle> {
    let (s_lo, s_hi, r_lo, r_hi) = spec.spheres;
    let (b_lo, b_hi, br_lo, br_hi, top_lo, top_hi) = spec.buildings;
    let spheres = count(rng, (s_lo, s_hi));
    let buildings = count(rng, (b_lo, b_hi));
    let mut out: Vec<Obstacle> = Vec::with_capacity(spheres + buildings);
    let clear = |o: &Obstacle| rooms.iter().all(|r| r.keeps_clear_of(o, keep_out));
    let mut tries = 0;
    while out.len() < spheres + buildings {
        tries += 1;
        assert!(tries < 10_000_000, "{family} seed {seed}: no room for {} obstacles", spheres + buildings);
        let (x, y) = (tenth(rng, 0.0, spec.size_m), tenth(rng, 0.0, spec.size_m));
        let o = if out.len() < spheres {
            let z = tenth(rng, bounds.min.z, bounds.max.z);
            Obstacle::Sphere { center: Vec3::new(x, y, z), radius: tenth(rng, r_lo, r_hi) }
        } else {
            let top_z = tenth(rng, top_lo, top_hi);
            Obstacle::Cylinder { cx: x, cy: y, radius: tenth(rng, br_lo, br_hi), base_z: 0.0, top_z }
        };
        if clear(&o) {
            out.push(o);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Guidance;

    /// Seeds per family the unit tests look at (the 5000-sphere fields are the slowest).
    fn seeds(f: Family) -> std::ops::Range<u64> {
        match f {
            Family::D5000 => 0..2,
            Family::D1000 => 0..4,
            _ => 0..12,
        }
    }

    #[test]
    fn a_field_is_its_family_and_seed_alone() {
        for f in Family::ALL {
            assert_eq!(family_field(f, 3), family_field(f, 3), "{f}");
            assert_ne!(family_field(f, 3), family_field(f, 4), "{f}");
            assert_eq!(f.name().parse::<Family>(), Ok(f));
        }
        let e = "town".parse::<Family>().expect_err("no such family");
        assert!(e.to_string().contains("\"town\"") && e.to_string().contains("city"), "{e}");
    }

    #[test]
    fn every_field_is_a_valid_mission_file() {
        for f in Family::ALL {
            for seed in seeds(f) {
                let s = family_field(f, seed);
                let text = super::super::mission_toml(&s).expect("a given scenario");
                let back = Scenario::parse(&text, &s.name).unwrap_or_else(|e| panic!("{}: {e}", s.name));
                assert_eq!(back, s, "{}", s.name);
            }
        }
    }

    /// The family's counts and sizes, as its documentation gives them.
    fn check_shape(f: Family, s: &Scenario) {
        let n = s.uavs.len();
        let spheres = s.obstacles.iter().filter(|o| matches!(o, Obstacle::Sphere { .. })).count();
        let buildings = s.obstacles.len() - spheres;
        let what = &s.name;
        match f {
            Family::Paper => assert!(n == 3 && spheres == 26 && buildings == 0, "{what}"),
            Family::D200 => assert!(n == 10 && spheres == 200 && buildings == 0, "{what}"),
            Family::D1000 => assert!(n == 20 && spheres == 1000 && buildings == 0, "{what}"),
            Family::D5000 => assert!(n == 50 && spheres == 5000 && buildings == 0, "{what}"),
            Family::City => {
                assert!((3..=5).contains(&n) && spheres == 0 && (30..=100).contains(&buildings), "{what}");
                for o in &s.obstacles {
                    let Obstacle::Cylinder { radius, base_z, top_z, .. } = *o else { unreachable!() };
                    assert!(base_z == 0.0 && (15.0..=250.0).contains(&top_z) && (10.0..=60.0).contains(&radius));
                }
                for p in s.uavs.iter().map(|u| u.position).chain([s.target]) {
                    assert!((100.0..=150.0).contains(&p.z), "{what}: {p}");
                }
            }
            Family::Climb | Family::Descend => {
                assert!((3..=5).contains(&n) && spheres >= 10, "{what}");
                let up = if f == Family::Climb { CLIMB_HEIGHT_M } else { -CLIMB_HEIGHT_M };
                for u in &s.uavs {
                    assert!((s.target.z - u.position.z - up).abs() <= CLIMB_BAND_M, "{what}: {}", u.id);
                }
            }
        }
        if f == Family::Paper {
            let z: Vec<f64> = s.uavs.iter().map(|u| u.position.z).collect();
            let spread = z.iter().fold(f64::MIN, |a, &b| a.max(b)) - z.iter().fold(f64::MAX, |a, &b| a.min(b));
            assert!(spread > 0.0, "{what}: UAVs at one altitude");
        }
    }

    #[test]
    fn every_field_leaves_room_to_leave_and_to_arrive() {
        for f in Family::ALL {
            for seed in seeds(f) {
                let s = family_field(f, seed);
                check_shape(f, &s);
                let what = &s.name;
                let a = Aircraft::default();
                let r = turn_radius_m(&a, s.origin.alt_m, s.bounds.max.z);
                let highest = s.uavs.iter().map(|u| u.position.z).fold(s.target.z, f64::max);
                assert!(s.bounds.max.z >= highest + 200.0, "{what}: ceiling {}", s.bounds.max.z);
                let lowest = s.uavs.iter().map(|u| u.position.z).fold(s.target.z, f64::min);
                assert!(lowest >= s.bounds.min.z + 50.0, "{what}: floor {}", s.bounds.min.z);
                assert!(side_room(&s.bounds, s.target) >= 2.0 * r, "{what}: the target");
                let columns = matches!(f, Family::Climb | Family::Descend);
                for u in &s.uavs {
                    assert_eq!(u.aircraft, Aircraft { guidance: Guidance::Autopilot, ..a }, "{what}");
                    let p = u.position;
                    assert!(side_room(&s.bounds, p) >= 2.0 * r, "{what}: {} {}", u.id, side_room(&s.bounds, p));
                    let to = (s.target.x - p.x).atan2(s.target.y - p.y).to_degrees();
                    let off = (u.heading_deg - to + 540.0).rem_euclid(360.0) - 180.0;
                    assert!(off.abs() <= HEADING_SPREAD_DEG, "{what}: {} heads {off} deg off", u.id);
                    for v in s.uavs.iter().filter(|v| v.id != u.id) {
                        let d = (v.position.x - p.x).hypot(v.position.y - p.y);
                        assert!(d >= MIN_UAV_SEPARATION_M, "{what}: {} and {} {d} m apart", u.id, v.id);
                    }
                    if !columns {
                        let run = (s.target.x - p.x).hypot(s.target.y - p.y);
                        let g = gradient_limits(&a, s.origin.alt_m, s.bounds.max.z).limit_for(s.target.z - p.z);
                        assert!((s.target.z - p.z).abs() <= GRADIENT_SHARE * g * run, "{what}: {} too steep", u.id);
                    }
                }
                // Each room, built again here: the level disc of two turn radii (the
                // column to the target's altitude for climbs), clear of every obstacle.
                let mut rooms: Vec<(String, FreeCylinder)> = Vec::new();
                for u in &s.uavs {
                    let z = if columns { s.target.z } else { u.position.z };
                    rooms.push((u.id.clone(), FreeCylinder::column(u.position, z, 2.0 * r)));
                }
                let zs = s.uavs.iter().map(|u| u.position.z).filter(|_| columns);
                let (lo, hi) = zs.fold((s.target.z, s.target.z), |(l, h), z| (l.min(z), h.max(z)));
                let mut t = FreeCylinder::disc(s.target, 2.0 * r);
                (t.z_lo, t.z_hi) = (lo, hi);
                rooms.push(("the target".into(), t));
                for (who, room) in &rooms {
                    for (j, o) in s.obstacles.iter().enumerate() {
                        let d = room.distance(o);
                        assert!(d > a.clearance_m + ROOM_MARGIN_M, "{what}: obstacle[{j}] {d} m from {who}'s room");
                    }
                }
            }
        }
    }
}
