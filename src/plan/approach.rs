//! Every UAV's candidate routes moved to its own arrival point (issue 20): the stage
//! between the waypoint stage's routes and the rendezvous, where the arrivals are assigned
//! ([`arrival::arrivals`]) and each route rewritten to end on its point's final leg
//! ([`arrival::rewrites`]), smoothed as the waypoint stage checks its routes.
//!
//! Part of the pipeline (`plan`): may import `geometry`, `scenario` and the rooms of `plan`.

use super::{
    ARRIVAL_RETRIES, Failed, UavPaths, WaypointPlan, arrival, band_route_fails_near, check_speeds, flyable, keep_where,
};
use crate::geometry::Vec3;
use crate::par;
use crate::scenario::Scenario;
use std::collections::HashMap;

/// Each UAV's arrival point ([`arrival::arrivals`], assigned on its best route), and every
/// candidate route moved to end there ([`arrival::rewrites`]: the first way of moving it
/// that is flyable at the airspeeds the waypoint stage checks, with those smoothings, which
/// the rendezvous takes): a route that cannot be moved is dropped. Where none of a UAV's
/// routes moved to its point is flyable, its point is taken from it and the arrivals are
/// assigned again, [`ARRIVAL_RETRIES`] times at most (the routes moved to a point are kept
/// for the next). A UAV none of whose routes can be moved is the error, with its point to
/// avoid.
pub(super) fn arrive_apart(
    scenario: &Scenario,
    plan: &mut WaypointPlan,
    constraints: &arrival::Constraints,
    origin: &mut [Vec<usize>],
) -> Result<arrival::Arrivals, Failed> {
    let field = arrival::ArrivalField {
        obstacles: &plan.obstacles,
        bounds: &scenario.bounds,
        clearance: scenario.max_clearance(),
    };
    let best: Vec<&[Vec3]> = plan.uavs.iter().map(|u| u.routes[0].as_slice()).collect();
    let mut constraints = constraints.clone();
    let mut known: HashMap<(usize, SlotKey), Vec<Option<Moved>>> = HashMap::new();
    let mut round = 0;
    let arrivals = loop {
        let arrivals =
            arrival::arrivals(scenario, &best, field, &constraints).map_err(|e| Box::new((e.into(), None)))?;
        if arrivals.is_point() {
            return Ok(arrivals);
        }
        let key = |i: usize| (i, slot_key(&arrivals.slots[i]));
        let todo: Vec<usize> = (0..plan.uavs.len()).filter(|&i| !known.contains_key(&key(i))).collect();
        let work = todo.iter().map(|&i| plan.uavs[i].routes.len()).sum::<usize>() * par::MIN_PARALLEL_WORK;
        let moved = par::par_map(&todo, work, |&i| moved_routes(scenario, &plan.uavs[i], i, &arrivals.slots[i], field));
        for (&i, m) in todo.iter().zip(moved) {
            known.insert(key(i), m);
        }
        // UAVs none of whose moved routes is flyable: their points taken, and again.
        let unflyable: Vec<usize> = (0..plan.uavs.len())
            .filter(|&i| known[&key(i)].iter().all(|m| m.as_ref().is_none_or(|(_, s)| s.is_empty())))
            .collect();
        if unflyable.is_empty() || round == ARRIVAL_RETRIES {
            break arrivals;
        }
        round += 1;
        for i in unflyable {
            tracing::debug!(uav = i, round, "no route moved to its arrival point is flyable: assigned again");
            constraints.avoid.push(arrival::Avoid { uav: i, point: arrivals.slots[i].point });
        }
    };
    for (i, (u, origin)) in plan.uavs.iter_mut().zip(origin).enumerate() {
        let slot = &arrivals.slots[i];
        let moved = known.remove(&(i, slot_key(slot))).unwrap_or_default();
        if moved.iter().all(Option::is_none) {
            let entry = slot.entry.unwrap_or(slot.point);
            let e =
                arrival::ArrivalError::Unreachable { uav: u.id.clone(), point: slot.point.into(), entry: entry.into() };
            return Err(Box::new((e.into(), Some(arrival::Avoid { uav: i, point: slot.point }))));
        }
        let keep: Vec<bool> = moved.iter().map(Option::is_some).collect();
        u.keep_where(&keep);
        keep_where(origin, &keep);
        (u.routes, u.smoothed) = moved.into_iter().flatten().unzip();
    }
    Ok(arrivals)
}

/// A route moved to an arrival point, with its smoothings at the airspeeds checked (none
/// where it is not flyable).
type Moved = (Vec<Vec3>, Vec<flyable::fit::Smoothing>);
/// An arrival point and its entry, bit for bit.
type SlotKey = [u64; 6];

fn slot_key(s: &arrival::Slot) -> SlotKey {
    let e = s.entry.unwrap_or(Vec3::new(f64::NAN, f64::NAN, f64::NAN));
    [s.point.x, s.point.y, s.point.z, e.x, e.y, e.z].map(f64::to_bits)
}

/// Every route of UAV `i` (`u`) moved to `slot`: per route, the first way of moving it
/// that is flyable, with its smoothings; else the first way, without; `None` where there
/// is no way.
fn moved_routes(
    scenario: &Scenario,
    u: &UavPaths,
    i: usize,
    slot: &arrival::Slot,
    field: arrival::ArrivalField,
) -> Vec<Option<Moved>> {
    let spec = &scenario.uavs[i];
    let speeds = check_speeds(scenario, &spec.aircraft);
    u.routes
        .iter()
        .map(|r| {
            let tries = arrival::rewrites(r, slot, field);
            let flown = tries.iter().find_map(|w| {
                band_route_fails_near(w, spec, &speeds, field.obstacles, field.bounds).ok().map(|s| (w.clone(), s))
            });
            flown.or_else(|| tries.into_iter().next().map(|w| (w, Vec::new())))
        })
        .collect()
}
