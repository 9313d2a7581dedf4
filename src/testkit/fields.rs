//! Random scenarios for property tests and benchmarks.
//!
//! Deterministic from a seed (`fastrand::Rng::with_seed`), so a failing seed printed by a
//! test reproduces the same field (with the fastrand version of `Cargo.lock`).

use crate::geometry::{Obstacle, Vec3};
use crate::ids::SystemId;
use crate::scenario::{
    AfterArrival, Aircraft, AltitudeFrame, Bounds, Discretise, Guidance, Origin, RendezvousMode, Scenario, UavSpec,
};
use fastrand::Rng;

/// Uniform in `[lo, hi)`.
pub(super) fn range(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.f64()
}

/// Options for [`random_scenario`].
#[derive(Debug, Clone, Copy)]
pub struct FieldSpec {
    pub uavs: usize,
    pub obstacles: usize,
    /// Side of the square field, metres.
    pub size_m: f64,
    /// Share of obstacles that are cylinders (buildings).
    pub cylinder_share: f64,
    pub k: usize,
}

impl Default for FieldSpec {
    fn default() -> Self {
        FieldSpec { uavs: 3, obstacles: 26, size_m: 5000.0, cylinder_share: 0.0, k: 5 }
    }
}

/// A random, valid field: UAVs spread along the south and west edges, the target in the
/// north-east, obstacles in between, nothing closer than the clearance to anything.
pub fn random_scenario(seed: u64, spec: FieldSpec) -> Scenario {
    let mut rng = Rng::with_seed(seed);
    let s = spec.size_m;
    let bounds = Bounds { min: Vec3::new(-0.1 * s, -0.1 * s, 60.0), max: Vec3::new(1.1 * s, 1.1 * s, 600.0) };
    // The paper's model: the Voronoi graph's links from a UAV climb steeply, which only the
    // inclined-plane turns fly (an autopilot's plan needs the climb-limited graph).
    let aircraft = Aircraft { guidance: Guidance::Paper, ..Aircraft::default() };
    let keep_out = aircraft.clearance_m + 5.0;
    let target =
        Vec3::new(s * range(&mut rng, 0.85, 1.0), s * range(&mut rng, 0.85, 1.0), range(&mut rng, 200.0, 400.0));
    let mut uavs: Vec<UavSpec> = Vec::new();
    let mut tries = 0;
    while uavs.len() < spec.uavs && tries < 100_000 {
        tries += 1;
        let along = range(&mut rng, 0.0, s * 0.6);
        let p = if rng.f64() < 0.5 {
            Vec3::new(along, range(&mut rng, 0.0, 0.05 * s), range(&mut rng, 150.0, 450.0))
        } else {
            Vec3::new(range(&mut rng, 0.0, 0.05 * s), along, range(&mut rng, 150.0, 450.0))
        };
        if uavs.iter().any(|u| u.position.metric_distance(&p) < 100.0) {
            continue;
        }
        let n = uavs.len() + 1;
        uavs.push(UavSpec {
            id: format!("uav{n}"),
            sysid: SystemId(n as u8),
            position: p,
            heading_deg: range(&mut rng, 0.0, 360.0),
            aircraft,
            airspeed_range: crate::scenario::AirspeedRangeSource::File,
        });
    }
    let mut obstacles: Vec<Obstacle> = Vec::new();
    tries = 0;
    while obstacles.len() < spec.obstacles && tries < 1_000_000 {
        tries += 1;
        let c = Vec3::new(
            range(&mut rng, 0.05 * s, 0.95 * s),
            range(&mut rng, 0.05 * s, 0.95 * s),
            range(&mut rng, 80.0, 580.0),
        );
        let o = if rng.f64() < spec.cylinder_share {
            Obstacle::Cylinder {
                cx: c.x,
                cy: c.y,
                radius: range(&mut rng, 30.0, 80.0),
                base_z: 0.0,
                top_z: range(&mut rng, 150.0, 500.0),
            }
        } else {
            Obstacle::Sphere { center: c, radius: range(&mut rng, 5.0, 40.0) }
        };
        let clear = |p: Vec3| o.distance_to_point(p) > keep_out;
        if clear(target) && uavs.iter().all(|u| clear(u.position)) {
            obstacles.push(o);
        }
    }
    field(format!("random-{seed}"), spec.k, bounds, target, obstacles, uavs)
}

/// Options for [`dense_scenario`]: the fields of issue 13 (a 5 km x 5 km x 1.5 km box,
/// spherical obstacles of 18-130 m radius, clearance 10 m).
#[derive(Debug, Clone, Copy)]
pub struct DenseSpec {
    pub uavs: usize,
    pub obstacles: usize,
    /// Side of the square field, metres (the issue's fields: 5000).
    pub size_m: f64,
    /// Height of the box, metres (the issue's fields: 1500).
    pub height_m: f64,
    pub min_radius_m: f64,
    pub max_radius_m: f64,
    pub clearance_m: f64,
    pub k: usize,
}

impl Default for DenseSpec {
    fn default() -> Self {
        DenseSpec {
            uavs: 10,
            obstacles: 200,
            size_m: 5000.0,
            height_m: 1500.0,
            min_radius_m: 18.0,
            max_radius_m: 130.0,
            clearance_m: 10.0,
            k: 5,
        }
    }
}

impl DenseSpec {
    /// The issue's field with `uavs` UAVs and `obstacles` spheres.
    pub fn issue(uavs: usize, obstacles: usize) -> Self {
        DenseSpec { uavs, obstacles, ..DenseSpec::default() }
    }
}

/// Free space kept around every UAV and the target beyond the clearance, metres: room for
/// the first turn (a loop of the default aircraft reaches about 100 m from its start) so
/// that a UAV placed in free space can always leave its position.
pub const DENSE_FREE_SPACE_M: f64 = 120.0;

/// A random field of the issue-13 kind: spheres of `min_radius_m..max_radius_m` anywhere in
/// the box (they may overlap, as random fields do), UAVs along the south and west edges
/// and the target in the north-east corner, each at least `clearance_m +`
/// [`DENSE_FREE_SPACE_M`] from every obstacle. Deterministic from `seed`.
pub fn dense_scenario(seed: u64, spec: DenseSpec) -> Scenario {
    let mut rng = Rng::with_seed(seed ^ 0xD5E5_F1E1_D500_0013);
    let s = spec.size_m;
    let h = spec.height_m;
    let bounds = Bounds { min: Vec3::new(0.0, 0.0, 0.0), max: Vec3::new(s, s, h) };
    // The paper's point-mass model (the issue's fields are the kind the paper's method is
    // meant for): with autopilot climb limits, only about a fifth of a 3D Voronoi graph's
    // edges are within a 0.2 gradient, and the filtered graph falls apart in these fields.
    let aircraft = Aircraft { clearance_m: spec.clearance_m, guidance: Guidance::Paper, ..Aircraft::default() };
    let free = spec.clearance_m + DENSE_FREE_SPACE_M;
    let zr = (0.25 * h, 0.75 * h);
    let target =
        Vec3::new(s * range(&mut rng, 0.85, 0.95), s * range(&mut rng, 0.85, 0.95), range(&mut rng, zr.0, zr.1));
    let mut uavs: Vec<UavSpec> = Vec::new();
    let mut tries = 0;
    while uavs.len() < spec.uavs && tries < 100_000 {
        tries += 1;
        let along = range(&mut rng, 0.05 * s, 0.7 * s);
        let across = range(&mut rng, 0.04 * s, 0.08 * s);
        let p = if rng.f64() < 0.5 {
            Vec3::new(along, across, range(&mut rng, zr.0, zr.1))
        } else {
            Vec3::new(across, along, range(&mut rng, zr.0, zr.1))
        };
        if uavs.iter().any(|u| u.position.metric_distance(&p) < 150.0) {
            continue;
        }
        let n = uavs.len() + 1;
        uavs.push(UavSpec {
            id: format!("uav{n}"),
            sysid: SystemId(n.min(254) as u8),
            position: p,
            heading_deg: range(&mut rng, 0.0, 360.0),
            aircraft,
            airspeed_range: crate::scenario::AirspeedRangeSource::File,
        });
    }
    let mut obstacles: Vec<Obstacle> = Vec::with_capacity(spec.obstacles);
    tries = 0;
    while obstacles.len() < spec.obstacles && tries < 10_000_000 {
        tries += 1;
        let c = Vec3::new(range(&mut rng, 0.0, s), range(&mut rng, 0.0, s), range(&mut rng, 0.0, h));
        let o = Obstacle::Sphere { center: c, radius: range(&mut rng, spec.min_radius_m, spec.max_radius_m) };
        let clear = |p: Vec3| o.distance_to_point(p) > free;
        if clear(target) && uavs.iter().all(|u| clear(u.position)) {
            obstacles.push(o);
        }
    }
    field(format!("dense-{}-{}-{seed}", spec.uavs, spec.obstacles), spec.k, bounds, target, obstacles, uavs)
}

/// The geodetic origin of every generated field (the paper mission's).
pub const FIELD_ORIGIN: Origin = Origin { lat: 22.3149, lon: 87.3105, alt_m: 50.0 };

/// A generated field with the mission file's defaults for everything else.
pub(super) fn field(
    name: String,
    k: usize,
    bounds: Bounds,
    target: Vec3,
    obstacles: Vec<Obstacle>,
    uavs: Vec<UavSpec>,
) -> Scenario {
    Scenario {
        name,
        k,
        origin: FIELD_ORIGIN,
        bounds,
        target,
        arrival: crate::scenario::ArrivalSettings::default(),
        obstacles,
        uavs,
        rendezvous: RendezvousMode::default(),
        after_arrival: AfterArrival::Loiter,
        altitude_frame: AltitudeFrame::Relative,
        discretise: Discretise::default(),
        control: crate::scenario::ControlSettings::default(),
        planner: crate::scenario::PlannerSettings::default(),
    }
}
