//! The stages of `fly` from the plan to the start: predict where each aircraft, held in its
//! loiter ([`super::hold`]), will be on its circle at the common start, plan from there,
//! build and upload every mission; in at most [`PLAN_TRIES`] tries, again a third of a
//! loiter turn later when nothing is flyable from where they will be, again with a longer
//! lead when the uploads outlast it. Then start every aircraft on its own clock at the
//! planned moment.

use super::flow::{FlyError, FlyEvent, FlyOptions, FlyStage, PerUav, StartFailure, who};
use super::hold::{Hold, start_on_loiter};
use super::live::{LiveError, Motion, live_scenario};
use super::live::{track_of, vehicle_now, wait_until};
use crate::geometry::Vec3;
use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::ids::SystemId;
use crate::link::Gcs;
use crate::mission::build::UavMission;
use crate::mission::items::first_nav_item;
use crate::plan::{FlyablePlan, PlanError, flyable_plan};
use crate::plandoc::doc::{LimitDoc, PlanDoc};
use crate::plandoc::{attach_missions, plan_doc};
use crate::scenario::Scenario;
use crate::vehicle::{UploadReport, VehicleHandle};
use crate::wire::modes::ArduPlaneMode;
use futures::future::join_all;
use std::time::Duration;
use tokio::time::Instant;

/// ArduPlane's AUTO custom mode.
const MODE_AUTO: u32 = ArduPlaneMode::Auto.number();
/// The start must still be this far ahead once every upload verified; otherwise the plan
/// is made again with a longer lead.
const START_MARGIN: Duration = Duration::from_millis(300);
/// Tries at most of planning and uploading from the live states: again when no plan is
/// flyable from where the aircraft will be at the start (a third of a loiter turn later,
/// `replan_wait_s`), or when the uploads outlast the lead (with a doubled lead).
pub const PLAN_TRIES: usize = 3;
/// How far round their loiter circles the aircraft fly before a failed plan is made again,
/// in turns: each starts on another course then.
const REPLAN_TURNS: f64 = 1.0 / 3.0;
/// Wall time for a mode change to show in the heartbeat.
const MODE_CONFIRM: Duration = Duration::from_secs(5);

/// Where each aircraft starts, if known: position and course (degrees).
pub(super) type Starts = Vec<Option<(Vec3, Option<f64>)>>;

/// What was uploaded, and when each aircraft starts on its own clock.
pub(super) struct Launch {
    pub doc: PlanDoc,
    pub missions: Vec<UavMission>,
    pub uploads: Vec<UploadReport>,
    /// Per aircraft, its vehicle time (s since boot) of the start command.
    pub start_boot: Vec<f64>,
}

/// The scenario from the aircraft's predicted starts, and its plan.
pub(super) fn plan_live(scenario: &Scenario, starts: &Starts, k: usize) -> Result<(Scenario, FlyablePlan), FlyError> {
    let live = live_scenario(scenario, starts)?;
    let plan = flyable_plan(&live, k)?;
    Ok((live, plan))
}

/// Whether a failed plan from the live states may succeed once the aircraft flew on round
/// their loiters: what
/// depends on where they are (clearance of the first turns, reachability, a feasible common
/// time), not on the file (its limits, Qhull).
pub(super) fn replannable(e: &FlyError) -> bool {
    use crate::plan::rendezvous::RendezvousError as R;
    match e {
        FlyError::Live(LiveError::TooClose { .. }) | FlyError::FailedByRequest(_) | FlyError::Separation(_) => true,
        FlyError::Plan(p) => match p {
            PlanError::Graph(g) => !matches!(g, crate::plan::graph::GraphError::Voronoi(_)),
            PlanError::Rendezvous(r) => matches!(r, R::NoFlyableCandidate { .. } | R::Infeasible { .. }),
            // The ring or stack itself is the file's; the way into a point is the start's.
            PlanError::Arrival(a) => matches!(a, crate::plan::arrival::ArrivalError::Unreachable { .. }),
            PlanError::Invalid { .. }
            | PlanError::Climb { .. }
            | PlanError::NoFlyablePath { .. }
            | PlanError::BandRoutesUnflyable { .. } => true,
        },
        _ => false,
    }
}

/// Vehicle seconds the aircraft fly round their loiters before a failed plan is made again:
/// [`REPLAN_TURNS`] of the slowest circle (at least 2 s).
pub(super) fn replan_wait_s(holds: &[Hold]) -> f64 {
    holds
        .iter()
        .filter_map(|h| match h.motion? {
            Motion::Circling { radius, airspeed, .. } => {
                Some(REPLAN_TURNS * std::f64::consts::TAU * radius / airspeed.max(1.0))
            }
            Motion::Straight { .. } => None,
        })
        .fold(2.0, f64::max)
}

/// Where each aircraft was predicted to start, for messages: "uav1 at [x, y, z] course c°".
pub(super) fn describe_starts(scenario: &Scenario, starts: &Starts) -> String {
    scenario
        .uavs
        .iter()
        .zip(starts)
        .map(|(u, s)| match s {
            Some((p, c)) => format!(
                "{} at [{:.1}, {:.1}, {:.1}] course {}",
                u.id,
                p.x,
                p.y,
                p.z,
                c.map_or("unknown".to_string(), |c| format!("{c:.1}°"))
            ),
            None => format!("{} from the file", u.id),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Where each held aircraft will be when its clock reaches `start_boot` (its start command)
/// and `lead_in_s` later: on its loiter circle at the start command, then straight on along
/// the tangent to the start waypoint.
fn predict_starts(
    holds: &mut [Hold],
    handles: &[VehicleHandle],
    enu: &EnuFrame,
    start_boot: &[f64],
    lead_in_s: f64,
) -> Starts {
    holds
        .iter_mut()
        .zip(handles)
        .zip(start_boot)
        .map(|((hold, h), &t0)| start_on_loiter(hold, &track_of(enu, &h.state().borrow()), t0, lead_in_s))
        .collect()
}

/// The missions of `plan` (made in `live`) as `fly` uploads them: live homes, a start
/// waypoint first; and the plan document with the limits each was made with.
fn missions_of(
    live: &Scenario,
    plan: &mut FlyablePlan,
    handles: &[VehicleHandle],
    limit_docs: &[Vec<LimitDoc>],
) -> Result<(PlanDoc, Vec<UavMission>), FlyError> {
    let homes: Vec<(String, Geodetic)> = live
        .uavs
        .iter()
        .zip(handles)
        .filter_map(|(u, h)| {
            h.state()
                .borrow()
                .home
                .as_ref()
                .map(|hm| (u.id.clone(), Geodetic::new(hm.lat_deg, hm.lon_deg, hm.alt_amsl_m)))
        })
        .collect();
    let missions = crate::plandoc::apart::separated_missions(live, plan, &homes, true).map_err(|e| match e {
        crate::plandoc::PlanDocError::Plan(p) => FlyError::Plan(p),
        crate::plandoc::PlanDocError::Mission(m) => FlyError::Mission(m),
        crate::plandoc::PlanDocError::Separation(s) => FlyError::Separation(s),
    })?;
    let mut doc = plan_doc(live, plan);
    attach_missions(&mut doc, &missions);
    for (u, docs) in doc.uavs.iter_mut().zip(limit_docs) {
        u.limits = docs.clone();
    }
    Ok((doc, missions))
}

/// Upload every mission; each one's report, or every failure.
async fn upload_every(
    gcs: &Gcs,
    live: &Scenario,
    missions: &[UavMission],
    opts: &FlyOptions,
    events: &mut impl FnMut(FlyEvent),
) -> Result<Vec<UploadReport>, FlyError> {
    let jobs: Vec<(SystemId, Vec<_>)> =
        live.uavs.iter().zip(missions).map(|(u, m)| (u.sysid, m.items.clone())).collect();
    let results = gcs.upload_all(jobs, opts.wait).await;
    let mut failed = Vec::new();
    let mut uploads = Vec::new();
    for (u, (_, r)) in live.uavs.iter().zip(results) {
        match r {
            Ok(rep) => {
                events(FlyEvent::Uploaded(u.id.clone(), Ok(rep.clone())));
                uploads.push(rep);
            }
            Err(e) => {
                let e = std::sync::Arc::new(e);
                events(FlyEvent::Uploaded(u.id.clone(), Err(e.clone())));
                failed.push((u.id.clone(), e));
            }
        }
    }
    if failed.is_empty() { Ok(uploads) } else { Err(FlyError::Upload(PerUav(failed))) }
}

/// Stage 6: plan, build, upload, in at most [`PLAN_TRIES`] tries, each named with every
/// predicted start: again a little later (the aircraft loitering) when nothing is flyable
/// from where they will be, again with a doubled lead when the uploads outlast it. Each
/// vehicle starts when its own clock reaches its start time, so the prediction (made on that
/// clock) holds however the wall-to-vehicle rate drifts.
#[allow(clippy::too_many_arguments)]
pub(super) async fn plan_and_upload(
    gcs: &Gcs,
    scenario: &Scenario,
    handles: &[VehicleHandle],
    enu: &EnuFrame,
    holds: &mut [Hold],
    limit_docs: &[Vec<LimitDoc>],
    rate: f64,
    opts: &FlyOptions,
    events: &mut impl FnMut(FlyEvent),
) -> Result<Launch, FlyError> {
    let mut lead = opts.lead;
    for try_no in 1..=PLAN_TRIES {
        events(FlyEvent::Stage(FlyStage::Planning));
        let now = std::time::Instant::now();
        let start_boot: Vec<f64> = handles
            .iter()
            .map(|h| vehicle_now(&h.state().borrow(), rate, now).unwrap_or(0.0) + rate * lead.as_secs_f64())
            .collect();
        let starts = predict_starts(holds, handles, enu, &start_boot, opts.lead_in_s);
        let told = describe_starts(scenario, &starts);
        events(FlyEvent::Info(format!("try {try_no} of {PLAN_TRIES}: planning from {told}")));
        let planned = if try_no <= opts.fail_first_plans {
            Err(FlyError::FailedByRequest(try_no))
        } else {
            plan_live(scenario, &starts, opts.k)
        };
        // Where an aircraft will be at the start decides what is flyable: heading past an
        // obstacle, no smoothed turn may keep its clearance. The aircraft keep circling, so
        // a little later each starts on another course, from where it really is.
        let (live, mut plan) = match planned {
            Ok(x) => x,
            Err(e) if try_no < PLAN_TRIES && replannable(&e) => {
                let wait_s = replan_wait_s(holds);
                events(FlyEvent::Info(format!(
                    "try {try_no} of {PLAN_TRIES} failed: {e}; the aircraft keep loitering; try {} in {wait_s:.0} s \
                     (vehicle time)",
                    try_no + 1
                )));
                tokio::time::sleep(Duration::from_secs_f64(wait_s / rate)).await;
                continue;
            }
            Err(e) => return Err(FlyError::LivePlan { starts: told, tries: try_no, source: Box::new(e) }),
        };
        let (doc, missions) = missions_of(&live, &mut plan, handles, limit_docs)?;
        events(FlyEvent::Planned(Box::new(doc.clone())));
        events(FlyEvent::Stage(FlyStage::Uploading));
        events(FlyEvent::Info(format!(
            "planned from live states: arrival {:.1} s after the start; uploading",
            missions.first().map_or(0.0, |m| m.arrival_time_s)
        )));
        let uploads = upload_every(gcs, &live, &missions, opts, events).await?;
        let now = std::time::Instant::now();
        let in_time = handles.iter().zip(&start_boot).all(|(h, &t0)| {
            vehicle_now(&h.state().borrow(), rate, now).is_none_or(|t| t + rate * START_MARGIN.as_secs_f64() <= t0)
        });
        if in_time {
            return Ok(Launch { doc, missions, uploads, start_boot });
        }
        if try_no == PLAN_TRIES {
            return Err(FlyError::TooSlow { attempts: PLAN_TRIES, lead });
        }
        lead *= 2;
        events(FlyEvent::Info(format!(
            "try {try_no} of {PLAN_TRIES}: the uploads outlasted the lead; try {} with a {lead:?} lead",
            try_no + 1
        )));
    }
    unreachable!("every try returns or continues, the last one returns")
}

/// Stage 7: the common start: each vehicle when its clock reaches the planned start (plus its
/// test delay), on its first NAV item (the start waypoint).
pub(super) async fn start_all(
    scenario: &Scenario,
    handles: &[VehicleHandle],
    launch: &Launch,
    rate: f64,
    opts: &FlyOptions,
) -> Result<(), FlyError> {
    let firsts: Vec<u16> = launch.missions.iter().map(|m| first_nav_item(&m.items).unwrap_or(1)).collect();
    let delays: Vec<f64> = scenario
        .uavs
        .iter()
        .map(|u| opts.start_delays.iter().filter(|(id, _)| *id == u.id).map(|(_, d)| *d).sum())
        .collect();
    let started = join_all(handles.iter().zip(&launch.start_boot).zip(&firsts).zip(&delays).map(
        |(((h, &t0), &first), &delay)| async move {
            let t0 = t0 + delay;
            // Out of AUTO, the index can be set ahead of time (it only moves the mission's
            // resume point); the mode change is the start.
            let in_auto = h.state().borrow().custom_mode == MODE_AUTO;
            if !in_auto {
                h.set_current(first, first).await.map_err(|error| StartFailure::SetCurrent { item: first, error })?;
            }
            loop {
                let t = vehicle_now(&h.state().borrow(), rate, std::time::Instant::now()).unwrap_or(f64::INFINITY);
                if t >= t0 {
                    break;
                }
                let wait = ((t0 - t) / rate).clamp(0.0005, 0.05);
                tokio::time::sleep(Duration::from_secs_f64(wait)).await;
            }
            start_one(h, first, in_auto).await
        },
    ))
    .await;
    let errors: Vec<(String, StartFailure)> =
        started.into_iter().enumerate().filter_map(|(i, r)| r.err().map(|e| (who(scenario, i), e))).collect();
    if errors.is_empty() { Ok(()) } else { Err(FlyError::Start(PerUav(errors))) }
}

/// Start one aircraft on its new mission at its first NAV item `first`. In AUTO,
/// ArduPlane ignores MISSION_START and only a new current item restarts the mission (sent
/// once: an accepted one is never repeated, each restarts the mission). Out of AUTO the
/// item was set beforehand and the switch to AUTO resumes there.
async fn start_one(h: &VehicleHandle, first: u16, in_auto: bool) -> Result<(), StartFailure> {
    if in_auto {
        h.set_current(first, first).await.map_err(|error| StartFailure::SetCurrent { item: first, error })?;
        return Ok(());
    }
    h.set_mode_auto().await.map_err(StartFailure::SetMode)?;
    let deadline = Instant::now() + MODE_CONFIRM;
    if !wait_until(h, deadline, |s| s.custom_mode == MODE_AUTO).await {
        let mode = h.state().borrow().custom_mode;
        return Err(StartFailure::ModeNotShown { mode, waited: MODE_CONFIRM });
    }
    // The item was confirmed as `first` before the switch; from there the mission only
    // moves on (at speed-up, past several items before a report arrives).
    if !wait_until(h, deadline, |s| s.mission.is_some_and(|m| m.current >= first)).await {
        let current = h.state().borrow().mission.map(|m| m.current);
        return Err(StartFailure::ItemNotShown { current, item: first, waited: MODE_CONFIRM });
    }
    Ok(())
}
