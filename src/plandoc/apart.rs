//! Separation all the way (issue 20): a plan's missions, flown on their planned times (the
//! flight model's for an autopilot), must keep every pair of aircraft `separation_m` apart,
//! or `vertical_separation_m` apart in height, at every moment. Where a `ring` or `stack`
//! plan does not, the plan is made again from its waypoint stage
//! ([`crate::plan::replan_arrivals`]) with, in turn, the pair's arrival points taken from
//! them, a ring spread wider or into one more tier of altitude, or the candidate one of
//! them flew dropped, for at most [`SEPARATION_ROUNDS`] rounds; what
//! is still in conflict then is an error naming the pair, the moment and the distance. A
//! `point` plan is measured and warned about (`attach_missions`), never refused.
//!
//! May import: `plan`, `mission`, `scenario`, `geometry`.

use crate::geometry::frames::Geodetic;
use crate::mission::build::UavMission;
use crate::plan::arrival::{Avoid, Constraints};
use crate::plan::{FlyablePlan, replan_arrivals};
use crate::scenario::{ArrivalGeometry, ArrivalSettings, Scenario};

/// Rounds of assigning the arrivals again after a conflict.
pub const SEPARATION_ROUNDS: usize = 12;

/// Two aircraft planned too close.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "UAVs {a} and {b} are planned {distance_m:.1} m apart ({vertical_m:.2} m in height) at {time_s:.1} s after the start, less than separation_m {separation_m} m and vertical_separation_m {vertical_separation_m} m, with every arrival assignment tried ({rounds} more)"
)]
pub struct SeparationError {
    pub a: String,
    pub b: String,
    pub distance_m: f64,
    pub vertical_m: f64,
    pub time_s: f64,
    pub separation_m: f64,
    pub vertical_separation_m: f64,
    pub rounds: usize,
}

/// The worst moment two aircraft are not separated: pair indices, 3-D distance, height
/// difference, time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conflict {
    pub a: usize,
    pub b: usize,
    pub distance_m: f64,
    pub vertical_m: f64,
    pub time_s: f64,
}

/// The closest moment any pair of `missions` is neither `separation_m` apart nor
/// `vertical_separation_m` apart in height, over the time both fly (exact on the tracks:
/// [`crate::mission::separation::closest_within`]); `None` when every pair is separated
/// throughout.
pub fn worst_conflict(s: &ArrivalSettings, missions: &[UavMission]) -> Option<Conflict> {
    use crate::mission::separation::{Track, closest_within};
    let tracks: Vec<Track> =
        missions.iter().map(|m| Track { points: &m.polyline, times_s: &m.vertex_times_s }).collect();
    let vertical = s.vertical_separation_m - crate::scenario::SEPARATION_TOL_M;
    let c = closest_within(&tracks, vertical)?;
    // Closer than `separation_m` while under `vertical_separation_m` apart in height (at
    // worst just at it: the closest moment of a step may be where its height difference
    // reaches the limit, and another pair then closer in height must not be missed).
    (c.distance_m < s.separation_m - crate::scenario::SEPARATION_TOL_M).then_some(Conflict {
        a: c.a,
        b: c.b,
        distance_m: c.distance_m,
        vertical_m: c.vertical_m,
        time_s: c.time_s,
    })
}

/// Whether `c` happens where the aircraft converge on the ring: both within
/// [`NEAR_ARRIVAL_RADII`] ring radii (and their final legs) of the target.
fn near_arrival(scenario: &Scenario, plan: &FlyablePlan, missions: &[UavMission], c: &Conflict) -> bool {
    let Some(r) = plan.arrivals.ring_radius_m else { return false };
    let leg =
        plan.arrivals.slots.iter().filter_map(|s| s.entry.map(|e| e.metric_distance(&s.point))).fold(0.0, f64::max);
    let reach = NEAR_ARRIVAL_RADII * r + leg;
    [c.a, c.b].iter().all(|&i| {
        missions.get(i).is_some_and(|m| {
            let track = crate::mission::separation::Track { points: &m.polyline, times_s: &m.vertex_times_s };
            (track.position_at(c.time_s) - scenario.target).xy().norm() < reach
        })
    })
}

/// How far from the target, in ring radii (and final legs), a conflict is one of the ring.
pub const NEAR_ARRIVAL_RADII: f64 = 2.0;

/// The missions of `plan` ([`super::timed_missions`]) with every pair separated: for a
/// `ring` or `stack`, the arrivals assigned again round each conflict (the plan then is the
/// one flown); for a `point`, as they are.
pub fn separated_missions(
    scenario: &Scenario,
    plan: &mut FlyablePlan,
    homes: &[(String, Geodetic)],
    start_waypoint: bool,
) -> Result<Vec<UavMission>, super::PlanDocError> {
    let missions = super::timed_missions(scenario, plan, homes, start_waypoint)?;
    if scenario.arrival.geometry == ArrivalGeometry::Point || plan.arrivals.is_point() {
        return Ok(missions);
    }
    let Some(mut conflict) = worst_conflict(&scenario.arrival, &missions) else { return Ok(missions) };
    let mut constraints = Constraints::default();
    // The last plan tried (whose conflict is avoided next) and the least bad one.
    let mut last = plan.clone();
    let mut best = (conflict.distance_m, plan.clone(), missions);
    let mut drops = 0;
    let mut last_missions = best.2.clone();
    for round in 1..=SEPARATION_ROUNDS {
        // In turn: the pair's points taken from them, then, for a conflict on the ring's
        // last legs, the ring spread (wider, then in one tier more), else the candidate one
        // of them flies (the second, then the first) dropped, where it has another.
        let (a, b) = (conflict.a, conflict.b);
        let spread = scenario.arrival.geometry == ArrivalGeometry::Ring
            && near_arrival(scenario, &last, &last_missions, &conflict);
        if round % 2 == 1 {
            for i in [a, b] {
                constraints.avoid.push(Avoid { uav: i, point: last.arrival_point(i) });
            }
        } else if spread {
            constraints.ring_spread += 1;
        } else {
            let i = if drops % 2 == 0 { b } else { a };
            drops += 1;
            let rank = last.rendezvous.uavs.get(i).map_or(1, |u| u.chosen_rank);
            if let Some(&k) = last.candidate_origin.get(i).and_then(|o| o.get(rank - 1)) {
                constraints.dropped.push((i, k));
            }
        }
        let attempt = replan_arrivals(&last, &constraints).map_err(super::PlanDocError::from).and_then(|mut p| {
            let m = super::timed_missions(scenario, &mut p, homes, start_waypoint)?;
            Ok((p, m))
        });
        let Ok((p, m)) = attempt else {
            tracing::debug!(round, "arrivals assigned again: no plan");
            continue;
        };
        match worst_conflict(&scenario.arrival, &m) {
            None => {
                *plan = p;
                return Ok(m);
            }
            Some(c) => {
                tracing::debug!(round, distance_m = c.distance_m, "arrivals assigned again: still in conflict");
                conflict = c;
                last = p.clone();
                last_missions = m.clone();
                if c.distance_m > best.0 {
                    best = (c.distance_m, p, m);
                }
            }
        }
    }
    let c = worst_conflict(&scenario.arrival, &best.2).unwrap_or(conflict);
    let name = |i: usize| scenario.uavs.get(i).map_or_else(String::new, |u| u.id.clone());
    Err(super::PlanDocError::Separation(SeparationError {
        a: name(c.a),
        b: name(c.b),
        distance_m: c.distance_m,
        vertical_m: c.vertical_m,
        time_s: c.time_s,
        separation_m: scenario.arrival.separation_m,
        vertical_separation_m: scenario.arrival.vertical_separation_m,
        rounds: SEPARATION_ROUNDS,
    }))
}
