//! Validation of the raw shape: every problem of a mission file, each with its key path,
//! so that all of them are reported at once.

use super::locate::{KeyPath, Seg};
use super::raw::{
    RawAircraft, RawBounds, RawControl, RawDiscretise, RawObstacle, RawOrigin, RawPlanner, RawScenario, RawTarget,
    RawUav,
};
use super::{
    Aircraft, Bounds, ControlSettings, DEFAULT_K, DEFAULT_MAX_OVERLAP, Discretise, MAX_ID_CHARS, MAX_K, MAX_NAME_CHARS,
    MAX_OBSTACLES, Origin, PlannerSettings, Scenario, UavSpec,
};
use super::{AirspeedRangeSource, ArrivalSettings, DEFAULT_SPEED_BAND, MAX_SEPARATION_M};
use crate::geometry::{Obstacle, Vec3};
use crate::ids::SystemId;

/// A key path from its parts: `path!["obstacle", i, "radius"]`.
macro_rules! path {
    ($($seg:expr),* $(,)?) => { vec![$(Seg::from($seg)),*] };
}

/// Collects every problem found, with its key path.
pub(super) struct Validator {
    pub(super) problems: Vec<(KeyPath, String)>,
}

impl Validator {
    fn err(&mut self, path: KeyPath, msg: impl Into<String>) {
        self.problems.push((path, msg.into()));
    }

    /// Check a number is finite; returns it (or 0.0 after recording the problem).
    fn finite(&mut self, path: KeyPath, x: f64) -> f64 {
        if x.is_finite() {
            x
        } else {
            self.err(path, format!("must be a finite number, got {x}"));
            0.0
        }
    }

    fn vec3(&mut self, path: KeyPath, a: [f64; 3]) -> Vec3 {
        let mut out = [0.0; 3];
        for i in 0..3 {
            let mut p = path.clone();
            p.push(Seg::Index(i));
            out[i] = self.finite(p, a[i]);
        }
        Vec3::from(out)
    }

    fn positive(&mut self, path: KeyPath, x: f64, what: &str) -> f64 {
        let x = self.finite(path.clone(), x);
        if x <= 0.0 {
            self.err(path, format!("{what} must be positive, got {x}"));
        }
        x
    }

    fn non_negative(&mut self, path: KeyPath, x: f64, what: &str) -> f64 {
        let x = self.finite(path.clone(), x);
        if x < 0.0 {
            self.err(path, format!("{what} must not be negative, got {x}"));
        }
        x
    }

    /// The aircraft of `raw` on `defaults`; `given_speed_range`: the file writes a speed
    /// range for it (else the range is [`DEFAULT_SPEED_BAND`] about its cruise speed).
    fn aircraft(&mut self, base: KeyPath, defaults: Aircraft, raw: &RawAircraft, given_speed_range: bool) -> Aircraft {
        let RawAircraft {
            airspeed_mps: airspeed,
            min_airspeed_mps: min_as,
            max_airspeed_mps: max_as,
            max_load_factor: eta,
            sensor_range_m: sensor,
            clearance_m: clearance,
            acceptance_radius_m: accept,
            guidance,
            max_climb_mps,
            max_sink_mps,
            max_bank_deg,
            l1_period_s,
            l1_damping,
        } = raw.clone();
        let at = |k: &'static str| {
            let mut p = base.clone();
            p.push(Seg::Key(k));
            p
        };
        let mut a = defaults;
        if let Some(x) = airspeed {
            a.airspeed_mps = self.positive(at("airspeed_mps"), x, "airspeed");
        }
        if !given_speed_range {
            // A speed range not written anywhere is the default band about the cruise speed
            // (`fly` narrows or widens it to the autopilot's AIRSPEED_MIN..MAX).
            a.min_airspeed_mps = a.airspeed_mps * (1.0 - DEFAULT_SPEED_BAND);
            a.max_airspeed_mps = a.airspeed_mps * (1.0 + DEFAULT_SPEED_BAND);
        }
        if let Some(x) = min_as {
            a.min_airspeed_mps = self.positive(at("min_airspeed_mps"), x, "minimum airspeed");
        }
        if let Some(x) = max_as {
            a.max_airspeed_mps = self.positive(at("max_airspeed_mps"), x, "maximum airspeed");
        }
        if let Some(x) = eta {
            let x = self.finite(at("max_load_factor"), x);
            if x <= 1.0 {
                self.err(
                    at("max_load_factor"),
                    format!("must be greater than 1 (lift must exceed weight to turn), got {x}"),
                );
            }
            a.max_load_factor = x;
        }
        if let Some(x) = sensor {
            a.sensor_range_m = self.non_negative(at("sensor_range_m"), x, "sensor range");
        }
        if let Some(x) = clearance {
            a.clearance_m = self.non_negative(at("clearance_m"), x, "clearance");
        }
        if let Some(x) = accept {
            a.acceptance_radius_m = self.positive(at("acceptance_radius_m"), x, "acceptance radius");
        }
        if let Some(g) = guidance {
            a.guidance = g;
        }
        if let Some(x) = max_climb_mps {
            a.max_climb_mps = self.positive(at("max_climb_mps"), x, "climb rate limit");
        }
        if let Some(x) = max_sink_mps {
            a.max_sink_mps = self.positive(at("max_sink_mps"), x, "sink rate limit");
        }
        if let Some(x) = max_bank_deg {
            let x = self.finite(at("max_bank_deg"), x);
            if !(x > 0.0 && x < 90.0) {
                self.err(at("max_bank_deg"), format!("bank limit must be within (0, 90) degrees, got {x}"));
            }
            a.max_bank_deg = x;
        }
        if let Some(x) = l1_period_s {
            a.l1_period_s = self.positive(at("l1_period_s"), x, "L1 period");
        }
        if let Some(x) = l1_damping {
            a.l1_damping = self.positive(at("l1_damping"), x, "L1 damping");
        }
        a
    }

    fn check_speed_range(&mut self, base: KeyPath, a: &Aircraft) {
        if a.min_airspeed_mps > a.max_airspeed_mps {
            let mut p = base.clone();
            p.push(Seg::Key("min_airspeed_mps"));
            self.err(
                p,
                format!(
                    "inconsistent aircraft limits: min_airspeed_mps {} exceeds max_airspeed_mps {}",
                    a.min_airspeed_mps, a.max_airspeed_mps
                ),
            );
        } else if a.airspeed_mps < a.min_airspeed_mps || a.airspeed_mps > a.max_airspeed_mps {
            let mut p = base.clone();
            p.push(Seg::Key("airspeed_mps"));
            self.err(
                p,
                format!(
                    "inconsistent aircraft limits: airspeed_mps {} is outside [min_airspeed_mps {}, max_airspeed_mps {}]",
                    a.airspeed_mps, a.min_airspeed_mps, a.max_airspeed_mps
                ),
            );
        }
    }

    /// The whole mission file, its parts checked one after the other (the order in which
    /// their problems are listed).
    pub(super) fn scenario(&mut self, raw: RawScenario) -> Scenario {
        if raw.name.trim().is_empty() {
            self.err(path!["name"], "must not be empty");
        }
        let name_chars = raw.name.chars().count();
        if name_chars > MAX_NAME_CHARS {
            self.err(path!["name"], format!("at most {MAX_NAME_CHARS} characters (the limit), got {name_chars}"));
        }
        if raw.obstacles.len() > MAX_OBSTACLES {
            self.err(
                path!["obstacle", MAX_OBSTACLES],
                format!(
                    "a mission file holds at most {MAX_OBSTACLES} obstacles (the limit), got {}",
                    raw.obstacles.len()
                ),
            );
        }
        let k = self.k(raw.k);
        let origin = self.origin(&raw.origin);
        let bounds = self.bounds(&raw.bounds);

        let ra = &raw.aircraft;
        let given_range = ra.min_airspeed_mps.is_some() || ra.max_airspeed_mps.is_some();
        let defaults = self.aircraft(path!["aircraft"], Aircraft::default(), ra, given_range);
        self.check_speed_range(path!["aircraft"], &defaults);

        let discretise = self.discretise(&raw.discretise);
        let control = self.control(&raw.control);
        let planner = self.planner(&raw.planner);

        let mut obstacles = Vec::with_capacity(raw.obstacles.len());
        for (i, o) in raw.obstacles.iter().enumerate().take(MAX_OBSTACLES) {
            if let Some(ob) = self.obstacle(i, o) {
                obstacles.push(ob);
            }
        }

        let target = self.vec3(path!["target", "position"], raw.target.position);
        let margin = defaults.clearance_m;
        self.placement(path!["target", "position"], "the target", target, &bounds, &obstacles, margin);

        let uavs = self.uavs(&raw.uavs, defaults, given_range, &bounds, &obstacles, target);
        let arrival = self.arrival(&raw.target);

        Scenario {
            name: raw.name,
            k,
            origin,
            bounds,
            target,
            arrival,
            obstacles,
            uavs,
            rendezvous: raw.rendezvous,
            after_arrival: raw.after_arrival,
            altitude_frame: raw.altitude_frame,
            discretise,
            control,
            planner,
        }
    }

    /// `k`: candidate paths per UAV, within `1..=MAX_K`.
    fn k(&mut self, k: Option<i64>) -> usize {
        match k {
            None => DEFAULT_K,
            Some(k) if k < 1 => {
                self.err(path!["k"], format!("must be at least 1, got {k}"));
                1
            }
            Some(k) if k as u64 > MAX_K as u64 => {
                self.err(path!["k"], format!("must be at most {MAX_K}, got {k}"));
                MAX_K
            }
            Some(k) => k as usize,
        }
    }

    fn origin(&mut self, raw: &RawOrigin) -> Origin {
        let lat = self.finite(path!["origin", "lat"], raw.lat);
        if !(-90.0..=90.0).contains(&lat) {
            self.err(path!["origin", "lat"], format!("latitude must be within [-90, 90] degrees, got {lat}"));
        }
        let lon = self.finite(path!["origin", "lon"], raw.lon);
        if !(-180.0..=180.0).contains(&lon) {
            self.err(path!["origin", "lon"], format!("longitude must be within [-180, 180] degrees, got {lon}"));
        }
        let alt_m = self.finite(path!["origin", "alt_m"], raw.alt_m);
        Origin { lat, lon, alt_m }
    }

    fn bounds(&mut self, raw: &RawBounds) -> Bounds {
        let min = self.vec3(path!["bounds", "min"], raw.min);
        let max = self.vec3(path!["bounds", "max"], raw.max);
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            if min[i] >= max[i] {
                self.err(
                    path!["bounds", "max", i],
                    format!("bounds.max {axis} ({}) must be greater than bounds.min {axis} ({})", max[i], min[i]),
                );
            }
        }
        Bounds { min, max }
    }

    fn discretise(&mut self, raw: &RawDiscretise) -> Discretise {
        let chord_tolerance_m = match raw.chord_tolerance_m {
            Some(x) => self.positive(path!["discretise", "chord_tolerance_m"], x, "chord tolerance"),
            None => Discretise::default().chord_tolerance_m,
        };
        let min_spacing_factor = match raw.min_spacing_factor {
            Some(x) => self.non_negative(path!["discretise", "min_spacing_factor"], x, "minimum spacing factor"),
            None => Discretise::default().min_spacing_factor,
        };
        Discretise { chord_tolerance_m, min_spacing_factor }
    }

    fn control(&mut self, rc: &RawControl) -> ControlSettings {
        let d = ControlSettings::default();
        ControlSettings {
            enabled: rc.enabled.unwrap_or(d.enabled),
            on_infeasible: rc.on_infeasible.unwrap_or(d.on_infeasible),
            deadband_mps: rc
                .deadband_mps
                .map_or(d.deadband_mps, |x| self.non_negative(path!["control", "deadband_mps"], x, "dead band")),
            min_interval_s: rc.min_interval_s.map_or(d.min_interval_s, |x| {
                self.non_negative(path!["control", "min_interval_s"], x, "command interval")
            }),
            stop_before_s: rc
                .stop_before_s
                .map_or(d.stop_before_s, |x| self.non_negative(path!["control", "stop_before_s"], x, "stop time")),
        }
    }

    /// `[target]`'s arrival keys: separations positive and at most [`MAX_SEPARATION_M`],
    /// the in-flight floor not above the planned separation.
    fn arrival(&mut self, raw: &RawTarget) -> ArrivalSettings {
        let d = ArrivalSettings::default();
        let distance = |v: &mut Self, key: &'static str, x: Option<f64>, default: f64, what: &str| {
            let Some(x) = x else { return default };
            let x = v.finite(path!["target", key], x);
            if !(x > 0.0 && x <= MAX_SEPARATION_M) {
                v.err(path!["target", key], format!("{what} must be within (0, {MAX_SEPARATION_M}] m, got {x}"));
                return default;
            }
            x
        };
        let separation_m = distance(self, "separation_m", raw.separation_m, d.separation_m, "the separation");
        let vertical_separation_m = distance(
            self,
            "vertical_separation_m",
            raw.vertical_separation_m,
            d.vertical_separation_m,
            "the vertical separation",
        );
        let min_separation_m =
            distance(self, "min_separation_m", raw.min_separation_m, d.min_separation_m.min(separation_m), "the floor");
        if min_separation_m > separation_m {
            self.err(
                path!["target", "min_separation_m"],
                format!("the in-flight floor {min_separation_m} m is above separation_m {separation_m} m"),
            );
        }
        let on_conflict = raw.on_conflict.unwrap_or(d.on_conflict);
        ArrivalSettings {
            geometry: raw.arrival.unwrap_or(d.geometry),
            course: raw.arrival_course.unwrap_or(d.course),
            separation_m,
            vertical_separation_m,
            min_separation_m,
            on_conflict,
        }
    }

    fn planner(&mut self, raw: &RawPlanner) -> PlannerSettings {
        let max_overlap = match raw.max_overlap {
            Some(x) => {
                let x = self.finite(path!["planner", "max_overlap"], x);
                if !(0.0..=1.0).contains(&x) {
                    self.err(
                        path!["planner", "max_overlap"],
                        format!("must be within [0, 1] (a share of length), got {x}"),
                    );
                }
                x
            }
            None => DEFAULT_MAX_OVERLAP,
        };
        PlannerSettings { max_overlap }
    }

    /// Every `[[uav]]`: its own keys, then its aircraft (the `[aircraft]` defaults with its
    /// overrides) and its start, which must be in free space and not at the target.
    fn uavs(
        &mut self,
        raw: &[RawUav],
        defaults: Aircraft,
        given_range: bool,
        bounds: &Bounds,
        obstacles: &[Obstacle],
        target: Vec3,
    ) -> Vec<UavSpec> {
        if raw.is_empty() {
            self.err(path!["uav"], "at least one [[uav]] is required");
        }
        let mut uavs: Vec<UavSpec> = Vec::with_capacity(raw.len());
        for (i, u) in raw.iter().enumerate() {
            let base = path!["uav", i];
            let id_chars = u.id.chars().count();
            if u.id.trim().is_empty() {
                self.err(path!["uav", i, "id"], "must not be empty");
            } else if id_chars > MAX_ID_CHARS {
                self.err(
                    path!["uav", i, "id"],
                    format!("at most {MAX_ID_CHARS} characters (the limit), got {id_chars}"),
                );
            } else if let Some(j) = uavs.iter().position(|o| o.id == u.id) {
                self.err(path!["uav", i, "id"], format!("duplicate id \"{}\" (also uav[{j}])", u.id));
            }
            let sysid = self.sysid(i, u.sysid, &uavs);
            let position = self.vec3(path!["uav", i, "position"], u.position);
            let heading = self.finite(path!["uav", i, "heading_deg"], u.heading_deg).rem_euclid(360.0);
            let own_range = u.min_airspeed_mps.is_some() || u.max_airspeed_mps.is_some() || given_range;
            let aircraft = self.aircraft(base.clone(), defaults, &u.limits(), own_range);
            self.check_speed_range(base.clone(), &aircraft);
            // Never more of an over-long id than the limit in a message.
            let what = format!("uav \"{}\"", u.id.chars().take(MAX_ID_CHARS).collect::<String>());
            self.placement(path!["uav", i, "position"], &what, position, bounds, obstacles, aircraft.clearance_m);
            if position.metric_distance(&target) < 1e-6 {
                self.err(path!["uav", i, "position"], format!("{what} starts at the target"));
            }
            let airspeed_range = if own_range { AirspeedRangeSource::File } else { AirspeedRangeSource::Default };
            uavs.push(UavSpec { id: u.id.clone(), sysid, position, heading_deg: heading, aircraft, airspeed_range });
        }
        uavs
    }

    /// The system id of `uav[i]`: a vehicle's, and not one of an earlier UAV.
    fn sysid(&mut self, i: usize, sysid: i64, earlier: &[UavSpec]) -> SystemId {
        if !(*SystemId::VEHICLES.start() as i64..=*SystemId::VEHICLES.end() as i64).contains(&sysid) {
            self.err(
                path!["uav", i, "sysid"],
                format!("must be a vehicle system id in 1..=254 (0 is broadcast, 255 a ground station's), got {sysid}"),
            );
            SystemId(0)
        } else {
            let s = SystemId(sysid as u8);
            if let Some(j) = earlier.iter().position(|o| o.sysid == s) {
                self.err(path!["uav", i, "sysid"], format!("duplicate sysid {sysid} (also uav[{j}])"));
            }
            s
        }
    }

    fn obstacle(&mut self, i: usize, o: &RawObstacle) -> Option<Obstacle> {
        let kind = o.kind.as_deref().unwrap_or("sphere");
        let radius = self.positive(path!["obstacle", i, "radius"], o.radius, "radius");
        let center: Vec<f64> =
            o.center.iter().enumerate().map(|(j, &c)| self.finite(path!["obstacle", i, "center", j], c)).collect();
        match kind {
            "sphere" => {
                if o.height_m.is_some() || o.base_m.is_some() {
                    self.err(path!["obstacle", i, "height_m"], "only a kind = \"cylinder\" obstacle has a height");
                }
                if center.len() != 3 {
                    self.err(
                        path!["obstacle", i, "center"],
                        format!("a sphere's center needs 3 coordinates [x, y, z], got {}", center.len()),
                    );
                    return None;
                }
                Some(Obstacle::Sphere { center: Vec3::new(center[0], center[1], center[2]), radius })
            }
            "cylinder" => {
                if center.len() != 2 {
                    self.err(
                        path!["obstacle", i, "center"],
                        format!("a cylinder's center needs 2 coordinates [x, y], got {}", center.len()),
                    );
                    return None;
                }
                let base = match o.base_m {
                    Some(b) => self.finite(path!["obstacle", i, "base_m"], b),
                    None => 0.0,
                };
                let Some(h) = o.height_m else {
                    self.err(path!["obstacle", i, "kind"], "a cylinder needs height_m (its top above the origin)");
                    return None;
                };
                let top = self.positive(path!["obstacle", i, "height_m"], h, "height");
                if top <= base {
                    self.err(
                        path!["obstacle", i, "height_m"],
                        format!("height_m ({top}) must be above base_m ({base})"),
                    );
                }
                Some(Obstacle::Cylinder { cx: center[0], cy: center[1], radius, base_z: base, top_z: top })
            }
            other if other.chars().count() > MAX_ID_CHARS => {
                self.err(path!["obstacle", i, "kind"], "unknown obstacle kind (expected \"sphere\" or \"cylinder\")");
                None
            }
            other => {
                self.err(
                    path!["obstacle", i, "kind"],
                    format!("unknown obstacle kind \"{other}\" (expected \"sphere\" or \"cylinder\")"),
                );
                None
            }
        }
    }

    fn placement(
        &mut self,
        path: KeyPath,
        what: &str,
        p: Vec3,
        bounds: &Bounds,
        obstacles: &[Obstacle],
        clearance: f64,
    ) {
        if !bounds.contains(p) {
            self.err(
                path.clone(),
                format!(
                    "{what} at [{}, {}, {}] is outside the bounds [{}, {}, {}]..[{}, {}, {}]",
                    p.x, p.y, p.z, bounds.min.x, bounds.min.y, bounds.min.z, bounds.max.x, bounds.max.y, bounds.max.z
                ),
            );
        }
        for (j, o) in obstacles.iter().enumerate() {
            let d = o.signed_distance(p);
            if d < 0.0 {
                self.err(path.clone(), format!("{what} is inside obstacle[{j}] ({:.2} m deep)", -d));
            } else if d < clearance {
                self.err(
                    path.clone(),
                    format!("{what} is {d:.2} m from obstacle[{j}], closer than the clearance of {clearance} m"),
                );
            }
        }
    }
}
