//! The last stage of `fly`: following every aircraft to the target, with in-flight
//! airspeed control towards the common time, until each one has flown past it (or is late
//! on its own clock, or silent, or held in LOITER by `on_conflict`), watching the
//! separation of every pair (below `separation_m` an event; below `min_separation_m` the
//! configured action).

use super::abort::{AbortFailure, OnAbort, abort_one};
use super::arrival::{ClosestApproach, Sample};
use super::control::{CommonTime, Decision, SpeedController, TimeEvent, WindEstimator};
use super::flow::{FlyEvent, FlyOptions, UavProgress};
use super::live::vehicle_now;
use super::progress::{PlannedPath, ProgressTracker};
use crate::geometry::Vec3;
use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::mission::build::UavMission;
use crate::mission::items::cmd;
use crate::scenario::{OnConflict, Scenario};
use crate::upload::{Command, CommandReport, MissionError};
use crate::vehicle::{VehicleHandle, VehicleState};
use futures::stream::{FuturesUnordered, StreamExt};
use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

/// An aircraft whose position has not come for this long (vehicle seconds at the measured
/// clock rate, at least `SILENT_GIVE_UP_MIN_WALL_S` of wall time) is given up on.
pub(super) const SILENT_GIVE_UP_S: f64 = 60.0;
const SILENT_GIVE_UP_MIN_WALL_S: f64 = 10.0;
/// An aircraft has passed the target once it is this much further than its closest approach.
const PASSED_MARGIN_M: f64 = 5.0;
/// An aircraft whose earliest possible arrival is later than the common time by more than
/// this is reported (and, with `move_time`, the common time moves); seconds.
const CONTROL_TIME_TOL_S: f64 = 0.3;

/// Which polyline vertex each mission item flies to: the k-th NAV_WAYPOINT after home is
/// polyline vertex k; the item after the target (loiter or RTL) is past the end.
fn vertex_of_seq(m: &UavMission) -> Vec<Option<usize>> {
    let mut k = 0;
    m.items
        .iter()
        .map(|it| {
            if it.seq == 0 || !cmd::is_nav(it.command) {
                None
            } else if it.command == cmd::NAV_WAYPOINT && k < m.polyline.len() {
                k += 1;
                Some(k - 1)
            } else {
                Some(m.polyline.len())
            }
        })
        .collect()
}

/// Whether an aircraft flying to polyline vertex `to_vertex` (of `vertices`) is under
/// speed control: from the start point (vertex 0) on, through the last leg, until it flies
/// past the target. The last leg is often most of the flight (a path with few corners),
/// so it is controlled too; the controller itself stops `stop_before_s` before the common
/// time, where a small error would need a large speed change.
pub(super) fn controlled(to_vertex: Option<usize>, vertices: usize) -> bool {
    to_vertex.is_some_and(|v| v >= 1 && v < vertices)
}

/// What `follow` found for one aircraft.
#[derive(Debug, Clone, Default)]
pub(super) struct Followed {
    pub arrival_s: Option<f64>,
    pub closest_m: Option<f64>,
    pub commands: Vec<(f64, f64)>,
    pub wind: Option<[f64; 2]>,
    pub refused: u32,
    /// Given up on because its position stopped coming, not because it was late.
    pub silent: bool,
    /// Its positions (ENU) from the start until it was done, at plan time (its own clock
    /// from the common start): what the flight's measured separation is made of.
    pub track: Vec<(f64, Vec3)>,
    /// Commanded to LOITER by `on_conflict = "loiter"` (the other aircraft, its distance):
    /// it does not arrive.
    pub held: Option<(String, f64)>,
}

/// Per-aircraft state of the follow loop.
struct Follower {
    approach: ClosestApproach,
    progress: ProgressTracker,
    wind: WindEstimator,
    control: SpeedController,
    vertex_of_seq: Vec<Option<usize>>,
    /// Seq of the target waypoint (the last NAV_WAYPOINT).
    target_seq: u16,
    /// Vehicle time of the plan's start point.
    start_s: f64,
    last_boot: u32,
    /// Plan time of the latest sample.
    t_s: f64,
    decision: Option<Decision>,
    pending: bool,
    done: Option<(Option<f64>, Option<f64>)>,
    refused: u32,
    /// When its latest position sample came (wall clock).
    heard_wall: std::time::Instant,
    silent: bool,
    track: Vec<(f64, Vec3)>,
    held: Option<(String, f64)>,
}

/// A speed command's outcome: aircraft, airspeed, plan time it was sent, its answer.
type CommandDone = (usize, f64, f64, Result<CommandReport, MissionError>);
type Pending = FuturesUnordered<Pin<Box<dyn Future<Output = CommandDone> + Send>>>;

impl Follower {
    fn new(scenario: &Scenario, i: usize, m: &UavMission, start_s: f64, start_wall: std::time::Instant) -> Follower {
        let (u, settings) = (&scenario.uavs[i], scenario.control);
        Follower {
            // Each aircraft's own arrival point (a ring's or a stack's): its mission's end.
            approach: ClosestApproach::new(m.polyline.last().copied().unwrap_or(scenario.target)),
            progress: ProgressTracker::new(PlannedPath::with_legs(
                m.polyline.clone(),
                &m.leg_flown_m,
                scenario.origin.alt_m,
            )),
            wind: WindEstimator::default(),
            control: SpeedController::new(
                settings,
                u.aircraft.min_airspeed_mps,
                u.aircraft.max_airspeed_mps,
                m.airspeed_mps,
            ),
            vertex_of_seq: vertex_of_seq(m),
            target_seq: m.items.len().saturating_sub(2) as u16,
            start_s,
            last_boot: 0,
            t_s: 0.0,
            decision: None,
            pending: false,
            done: None,
            refused: 0,
            heard_wall: start_wall,
            silent: false,
            track: Vec::new(),
            held: None,
        }
    }

    /// Take a new position sample (if there is one): closest approach, progress, wind, and
    /// the controller's decision; a speed command to send, if it decided one. The
    /// controller's window of possible arrivals goes to `windows` while it is active.
    #[allow(clippy::too_many_arguments)]
    fn sample(
        &mut self,
        i: usize,
        s: &VehicleState,
        enu: &EnuFrame,
        vertices: usize,
        control_on: bool,
        common_s: f64,
        windows: &mut Vec<(usize, f64, f64)>,
    ) -> Option<f64> {
        let to_vertex = s.mission.as_ref().and_then(|m| self.vertex_of_seq.get(m.current as usize).copied().flatten());
        let p = s.valid_position().filter(|p| p.time_boot_ms != self.last_boot)?;
        self.last_boot = p.time_boot_ms;
        self.heard_wall = std::time::Instant::now();
        let t_boot = p.time_boot_ms as f64 / 1e3;
        let q = enu.to_enu(Geodetic::new(p.lat_deg, p.lon_deg, p.alt_amsl_m));
        self.approach.push(Sample { t_s: t_boot, p: q });
        self.progress.update(q, to_vertex);
        self.t_s = t_boot - self.start_s;
        // A held aircraft is still in the air: its track counts for the separation.
        let flying = self.done.is_none() || self.held.is_some();
        if flying && self.t_s >= 0.0 && self.track.last().is_none_or(|&(t, _)| self.t_s > t) {
            self.track.push((self.t_s, q));
        }
        let ground = Vec3::new(p.vel_ned_m_s[1] as f64, p.vel_ned_m_s[0] as f64, -p.vel_ned_m_s[2] as f64);
        if let (Some(hdg), Some(eas)) = (p.heading_deg, s.airspeed_m_s) {
            self.wind.sample(t_boot, ground, hdg as f64, eas as f64, p.alt_amsl_m);
        }
        let active = control_on && controlled(to_vertex, vertices);
        let d = self.control.decide(
            self.t_s,
            self.progress.s(),
            self.progress.path(),
            self.wind.wind(t_boot),
            common_s,
            active,
        );
        if active {
            windows.push((i, d.earliest_s, d.latest_s));
        }
        self.decision = Some(d);
        let send = d.command.filter(|_| !self.pending && self.done.is_none());
        self.pending |= send.is_some();
        send
    }

    /// Whether the aircraft is done: past the target, late on its own clock, or silent
    /// for `silent_after` of wall time.
    fn check_done(&mut self, s: &VehicleState, common_s: f64, late_after_s: f64, silent_after: Duration) {
        if self.done.is_some() {
            return;
        }
        let reached = s.last_reached.is_some_and(|r| r >= self.target_seq)
            || s.mission.as_ref().is_some_and(|m| m.current > self.target_seq);
        if reached && self.approach.passed(PASSED_MARGIN_M) {
            let b = self.approach.best().expect("samples were seen");
            self.done = Some((Some(b.t_s - self.start_s), Some(b.distance_m)));
        } else if self.t_s > common_s + late_after_s {
            self.done = Some((None, self.approach.best().map(|b| b.distance_m)));
        } else if self.heard_wall.elapsed() > silent_after {
            self.silent = true;
            self.done = Some((None, self.approach.best().map(|b| b.distance_m)));
        }
    }

    /// Its line of the live table.
    #[allow(clippy::too_many_arguments)]
    fn row(
        &self,
        id: &str,
        s: &VehicleState,
        enu: &EnuFrame,
        target: Vec3,
        items: usize,
        rate: f64,
        common_s: f64,
    ) -> UavProgress {
        let now_v = vehicle_now(s, rate, std::time::Instant::now()).unwrap_or(self.start_s);
        let w = self.wind.wind(now_v);
        UavProgress {
            id: id.to_string(),
            current: s.mission.as_ref().map_or(0, |m| m.current),
            total: items as u16,
            distance_to_target_m: s
                .valid_position()
                .map(|p| enu.to_enu(Geodetic::new(p.lat_deg, p.lon_deg, p.alt_amsl_m)).metric_distance(&target))
                .unwrap_or(f64::NAN),
            elapsed_s: now_v - self.start_s,
            arrived_s: self.done.and_then(|d| d.0),
            predicted_arrival_s: self.decision.map(|d| d.predicted_arrival_s),
            target_arrival_s: common_s,
            commanded_airspeed_mps: self.control.commanded(),
            wind_mps: [w.x, w.y],
            nearest_m: None,
        }
    }

    fn finish(self) -> Followed {
        let (arrival_s, closest_m) = self.done.unwrap_or((None, None));
        let w = self.wind.wind(f64::INFINITY);
        Followed {
            arrival_s,
            closest_m,
            commands: self.control.history.clone(),
            wind: Some([w.x, w.y]),
            refused: self.refused,
            silent: self.silent,
            track: self.track,
            held: self.held,
        }
    }
}

/// A speed command answered: the controller learns what was accepted or refused.
fn answered(f: &mut Follower, id: &str, (_, v, t, r): CommandDone, events: &mut impl FnMut(FlyEvent)) {
    f.pending = false;
    match r {
        Ok(_) => {
            f.control.accepted(t, v);
            tracing::info!(uav = %id, "airspeed {v:.2} m/s accepted at t+{t:.1} s");
        }
        Err(e) => {
            f.control.failed(t);
            f.refused += 1;
            events(FlyEvent::Info(format!("{id}: DO_CHANGE_SPEED {v:.2} m/s failed: {e}")));
        }
    }
}

/// Follow every aircraft until each one is done. `start_vehicle[i]` is aircraft `i`'s
/// vehicle time of the plan's start point; `planned` the common time it steers to.
#[allow(clippy::too_many_arguments)]
pub(super) async fn follow(
    scenario: &Scenario,
    enu: &EnuFrame,
    handles: &[VehicleHandle],
    missions: &[UavMission],
    rate: f64,
    start_vehicle: &[f64],
    start_wall: std::time::Instant,
    planned: f64,
    opts: &FlyOptions,
    events: &mut impl FnMut(FlyEvent),
) -> (Vec<Followed>, CommonTime, Vec<TimeEvent>) {
    let n = handles.len();
    let settings = scenario.control;
    let control_on = settings.enabled && opts.control;
    let mut f: Vec<Follower> =
        (0..n).map(|i| Follower::new(scenario, i, &missions[i], start_vehicle[i], start_wall)).collect();
    let mut common = CommonTime::new(planned, settings.on_infeasible);
    let mut time_events = Vec::new();
    // Lateness is judged on each vehicle's own clock: a simulator that falls behind its
    // nominal speed-up (a loaded machine) is not late. Only silence is judged on the wall.
    let silent_after = Duration::from_secs_f64((SILENT_GIVE_UP_S / rate.max(1e-3)).max(SILENT_GIVE_UP_MIN_WALL_S));
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    let mut shown = std::time::Instant::now() - Duration::from_secs(10);
    let mut commands: Pending = FuturesUnordered::new();
    let mut watch = super::watch::SeparationWatch::new(n, scenario.arrival.separation_m);
    let mut floor = super::watch::SeparationWatch::new(n, scenario.arrival.min_separation_m);
    let mut holds: Holds = FuturesUnordered::new();
    let orbit_v = orbit_airspeed(scenario, missions);
    let mut orbits: Orbits = FuturesUnordered::new();
    while f.iter().any(|x| x.done.is_none()) {
        tokio::select! {
            _ = tick.tick() => {}
            Some(done) = commands.next() => {
                let i = done.0;
                answered(&mut f[i], &scenario.uavs[i].id, done, events);
                continue;
            }
            Some((id, r)) = holds.next() => {
                held(&id, r, events);
                continue;
            }
            Some((id, v, r)) = orbits.next() => {
                orbiting(&id, v, r, events);
                continue;
            }
        }
        let mut windows: Vec<(usize, f64, f64)> = Vec::new();
        for i in 0..n {
            let s = handles[i].state().borrow().clone();
            let x = &mut f[i];
            let vertices = missions[i].polyline.len();
            if let Some(v) = x.sample(i, &s, enu, vertices, control_on, common.target_s, &mut windows) {
                let h = handles[i].clone();
                let t = x.t_s;
                commands.push(Box::pin(async move { (i, v, t, h.command(Command::change_speed(0, v as f32)).await) }));
            }
            let was_done = x.done.is_some();
            x.check_done(&s, common.target_s, opts.late_after_s, silent_after);
            // Arrived onto the ring's shared orbit: the one airspeed every aircraft flies it at.
            if let (Some(v), false, Some((Some(_), _))) = (orbit_v, was_done, x.done) {
                orbits.push(orbit_command(&scenario.uavs[i].id, &handles[i], v));
            }
        }
        if control_on {
            let ids: Vec<(&str, f64, f64)> =
                windows.iter().map(|&(i, e, l)| (scenario.uavs[i].id.as_str(), e, l)).collect();
            let at = f.iter().map(|x| x.t_s).fold(0.0, f64::max);
            // Within stop_before_s of the common time no command is sent any more: a move
            // then would change nothing but the report.
            let open = common.target_s - at > settings.stop_before_s;
            if open && let Some(ev) = common.update(at, &ids, CONTROL_TIME_TOL_S) {
                events(FlyEvent::Info(ev.message.clone()));
                tracing::warn!("{}", ev.message);
                time_events.push(ev);
            }
        }
        let latest: Vec<Option<(f64, Vec3)>> = f
            .iter()
            .map(|x| if x.done.is_none() || x.held.is_some() { x.track.last().copied() } else { None })
            .collect();
        for c in watch.update(&latest) {
            let message = format!(
                "{} and {} are {:.1} m apart ({:.1} m in height) at t+{:.1} s, closer than {:.0} m",
                scenario.uavs[c.a].id,
                scenario.uavs[c.b].id,
                c.distance_m,
                c.vertical_m,
                c.at_s,
                watch.threshold_m()
            );
            tracing::warn!("{message}");
            events(FlyEvent::Info(message));
        }
        for c in floor.update(&latest) {
            below_floor(scenario, &mut f, handles, c, &mut holds, events);
        }
        if shown.elapsed() >= Duration::from_millis(200) || f.iter().all(|x| x.done.is_some()) {
            shown = std::time::Instant::now();
            let rows = (0..n)
                .map(|i| {
                    let s = handles[i].state().borrow().clone();
                    let items = missions[i].items.len();
                    let end = missions[i].polyline.last().copied().unwrap_or(scenario.target);
                    let row = f[i].row(&scenario.uavs[i].id, &s, enu, end, items, rate, common.target_s);
                    UavProgress { nearest_m: watch.nearest(i), ..row }
                })
                .collect();
            events(FlyEvent::Progress(rows));
        }
    }
    answer_all(holds, orbits, events).await;
    (f.into_iter().map(Follower::finish).collect(), common, time_events)
}

/// Every LOITER and orbit airspeed commanded is answered (or timed out) before the flight
/// is reported.
async fn answer_all(mut holds: Holds, mut orbits: Orbits, events: &mut impl FnMut(FlyEvent)) {
    while let Some((id, r)) = holds.next().await {
        held(&id, r, events);
    }
    while let Some((id, v, r)) = orbits.next().await {
        orbiting(&id, v, r, events);
    }
}

/// The orbit airspeed `v` commanded to aircraft `id`.
fn orbit_command(id: &str, h: &VehicleHandle, v: f64) -> OrbitCommand {
    let (h, id) = (h.clone(), id.to_string());
    Box::pin(async move {
        let r = h.command(Command::change_speed(0, v as f32)).await;
        (id, v, r)
    })
}

/// An orbit airspeed commanded at an arrival: the aircraft, the airspeed, the answer.
type Orbits = FuturesUnordered<OrbitCommand>;
type OrbitCommand = Pin<Box<dyn Future<Output = (String, f64, Result<CommandReport, MissionError>)> + Send>>;

/// The airspeed every aircraft of a `ring` plan is commanded as it arrives, where they
/// share one orbit after the arrival (NAV_LOITER_UNLIM round the target on the ring, a
/// ring spacing apart, at one height per tier): at their own airspeeds a faster one would
/// close on the one ahead of it within a few turns. The slowest mission airspeed, within
/// every aircraft's range; `None` for a stack or a point (each on its own circle or the
/// paper's case), after `rtl`, or where no airspeed is in every range.
fn orbit_airspeed(scenario: &Scenario, missions: &[UavMission]) -> Option<f64> {
    use crate::scenario::{AfterArrival, ArrivalGeometry};
    if scenario.arrival.geometry != ArrivalGeometry::Ring
        || scenario.after_arrival != AfterArrival::Loiter
        || scenario.uavs.len() < 2
    {
        return None;
    }
    let lo = scenario.uavs.iter().map(|u| u.aircraft.min_airspeed_mps).fold(0.0, f64::max);
    let hi = scenario.uavs.iter().map(|u| u.aircraft.max_airspeed_mps).fold(f64::INFINITY, f64::min);
    let slowest = missions.iter().map(|m| m.airspeed_mps).fold(f64::INFINITY, f64::min);
    (lo <= hi && slowest.is_finite()).then(|| slowest.clamp(lo, hi))
}

/// The answer to an orbit airspeed, as an event.
fn orbiting(id: &str, v: f64, r: Result<CommandReport, MissionError>, events: &mut impl FnMut(FlyEvent)) {
    let message = match r {
        Ok(_) => format!("{id}: on the ring's orbit at {v:.2} m/s, the airspeed every aircraft flies there"),
        Err(e) => format!("{id}: the ring's orbit airspeed {v:.2} m/s (DO_CHANGE_SPEED) failed: {e}"),
    };
    tracing::info!("{message}");
    events(FlyEvent::Info(message));
}

/// A LOITER commanded by `on_conflict`: the aircraft and its outcome.
type Holds = FuturesUnordered<Pin<Box<dyn Future<Output = (String, Result<(), AbortFailure>)> + Send>>>;

/// A pair closer than `min_separation_m`, the hard floor: an event; with `on_conflict =
/// "loiter"` the one of the two with more of its path still to fly (the later to arrive,
/// had the plan been kept) is commanded to LOITER where it is, and followed no further.
fn below_floor(
    scenario: &Scenario,
    f: &mut [Follower],
    handles: &[VehicleHandle],
    c: super::watch::TooClose,
    holds: &mut Holds,
    events: &mut impl FnMut(FlyEvent),
) {
    let a = &scenario.arrival;
    let (ia, ib) = (&scenario.uavs[c.a].id, &scenario.uavs[c.b].id);
    let mut message = format!(
        "{ia} and {ib} are {:.1} m apart ({:.1} m in height) at t+{:.1} s, below min_separation_m {:.0} m",
        c.distance_m, c.vertical_m, c.at_s, a.min_separation_m
    );
    if a.on_conflict == OnConflict::Loiter {
        let later = if f[c.b].progress.remaining() > f[c.a].progress.remaining() { c.b } else { c.a };
        let other = if later == c.a { c.b } else { c.a };
        if f[later].done.is_none() {
            let id = scenario.uavs[later].id.clone();
            message += &format!(": {id} commanded to LOITER (on_conflict = \"loiter\")");
            f[later].held = Some((scenario.uavs[other].id.clone(), c.distance_m));
            f[later].done = Some((None, f[later].approach.best().map(|b| b.distance_m)));
            let h = handles[later].clone();
            holds.push(Box::pin(async move {
                let r = abort_one(&id, &h, OnAbort::Loiter).await;
                (id, r)
            }));
        }
    }
    tracing::warn!("{message}");
    events(FlyEvent::Info(message));
}

/// The answer to a LOITER commanded by `on_conflict`, as an event.
fn held(id: &str, r: Result<(), AbortFailure>, events: &mut impl FnMut(FlyEvent)) {
    let message = match r {
        Ok(()) => format!("{id}: in LOITER (acknowledged and shown), held after coming too close"),
        Err(e) => format!("{id}: LOITER after coming too close failed: {e}"),
    };
    tracing::warn!("{message}");
    events(FlyEvent::Info(message));
}
