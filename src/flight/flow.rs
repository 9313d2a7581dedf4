//! What `fly` takes, tells and returns: its options, its stages and progress events, its
//! errors (each failure names the aircraft), and the report of a flight.

use super::control::TimeEvent;
use super::hold::HoldError;
use super::live::LiveError;
use crate::link::GcsError;
use crate::mission::build::MissionError;
use crate::plan::PlanError;
use crate::plandoc::doc::PlanDoc;
use crate::plandoc::limits::LimitsError;
use crate::scenario::Scenario;
use crate::upload::MissionError as ExchangeError;
use crate::vehicle::UploadReport;
use std::sync::Arc;
use std::time::Duration;

#[derive(Debug, Clone)]
pub struct FlyOptions {
    /// How long to wait for every UAV's heartbeat and GPS fix.
    pub wait: Duration,
    /// Wall time from planning to the common start (doubled on each retry).
    pub lead: Duration,
    pub k: usize,
    /// Give up on a UAV this long (vehicle time) after its planned arrival.
    pub late_after_s: f64,
    /// Vehicle seconds of straight flight between the start command and the plan's start
    /// point (a waypoint): a start command that arrives late by less than this costs
    /// nothing, since the aircraft was flying that line anyway.
    pub lead_in_s: f64,
    /// In-flight airspeed control towards the common time (also needs the mission's
    /// `[control] enabled`).
    pub control: bool,
    /// Test aid: hold these UAVs' start commands back by this many vehicle seconds.
    pub start_delays: Vec<(String, f64)>,
    /// Test aid: count the plans of the first this many tries as failed (as if nothing were
    /// flyable from the live states), to fly the re-plan.
    pub fail_first_plans: usize,
    /// What the aircraft are commanded when the start fails for one of them after others
    /// may have started ([`super::abort`]).
    pub on_abort: super::abort::OnAbort,
}

impl Default for FlyOptions {
    fn default() -> Self {
        FlyOptions {
            wait: Duration::from_secs(60),
            lead: Duration::from_secs(4),
            k: 5,
            late_after_s: 60.0,
            lead_in_s: 3.0,
            control: true,
            start_delays: Vec::new(),
            fail_first_plans: 0,
            on_abort: super::abort::OnAbort::default(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    #[error("no heartbeat within {waited:?} from: {missing}")]
    Missing { missing: String, waited: Duration },
    #[error("not ready to plan from within {waited:?}: {details}")]
    NotReady { details: String, waited: Duration },
    #[error(transparent)]
    Limits(#[from] LimitsError),
    #[error(transparent)]
    Live(#[from] LiveError),
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error(transparent)]
    Mission(#[from] MissionError),
    #[error(transparent)]
    Separation(#[from] crate::plandoc::apart::SeparationError),
    #[error("holding the aircraft in LOITER before planning failed: {0}")]
    Hold(PerUav<HoldError>),
    #[error(
        "no flyable plan from the live states in {tries} of at most {} tries, the aircraft loitering (the last from {starts}): {source}",
        super::launch::PLAN_TRIES
    )]
    LivePlan { starts: String, tries: usize, source: Box<FlyError> },
    #[error("test aid --fail-first-plans: the plan of try {0} counted as failed")]
    FailedByRequest(usize),
    #[error("upload failed: {0}")]
    Upload(PerUav<Arc<GcsError>>),
    #[error("uploads took longer than the lead time in {attempts} tries (last lead {lead:?}); use a longer --lead")]
    TooSlow { attempts: usize, lead: Duration },
    #[error("start failed: {0}")]
    Start(PerUav<StartFailure>),
    /// Some aircraft may have started: every one was commanded `on_abort`; the report
    /// (the plan, the uploads, no arrivals) is kept.
    #[error("start failed: {start}; every UAV commanded {mode}: {aborted}")]
    StartAborted { start: PerUav<StartFailure>, mode: &'static str, aborted: String, report: Box<FlyReport> },
    /// The flight happened: the report (plan, arrivals of the others) is kept.
    #[error("did not arrive: {late}")]
    NotArrived { late: String, report: Box<FlyReport> },
    #[error(
        "{uav}: no HOME_POSITION within {waited:?}: relative altitudes need it (altitude_frame = \"amsl\" flies without)"
    )]
    NoHome { uav: String, waited: Duration },
}

impl FlyError {
    /// The flight's report, where it got as far as flying (some aircraft did not arrive).
    pub fn report(&self) -> Option<&FlyReport> {
        match self {
            FlyError::NotArrived { report, .. } | FlyError::StartAborted { report, .. } => Some(report),
            _ => None,
        }
    }
}

/// What happened to one UAV.
#[derive(Debug, Clone, serde::Serialize)]
pub struct UavOutcome {
    pub id: String,
    pub sysid: u8,
    pub upload: Option<UploadReport>,
    /// Seconds after the common start, on the vehicle's clock.
    pub arrival_s: Option<f64>,
    pub closest_m: Option<f64>,
    pub planned_arrival_s: f64,
    /// Airspeeds commanded in flight and accepted: (seconds after the start, m/s).
    pub commanded_airspeeds: Vec<(f64, f64)>,
    /// Speed commands the aircraft refused or never acknowledged.
    pub refused_commands: u32,
    /// The last wind estimate, east and north, m/s (the direction it blows to).
    pub wind_mps: Option<[f64; 2]>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct FlyReport {
    pub plan: PlanDoc,
    pub uavs: Vec<UavOutcome>,
    pub planned_arrival_s: f64,
    /// Latest minus earliest arrival, seconds.
    pub spread_s: Option<f64>,
    /// Vehicle seconds per wall second (1 for real aircraft).
    pub clock_rate: f64,
    /// Whether arrival control ran, and the common time it steered to (the planned one
    /// unless it had to move).
    pub control: bool,
    pub target_arrival_s: f64,
    /// Infeasibilities found in flight and what was done about them.
    pub control_events: Vec<TimeEvent>,
    /// The closest two aircraft came at the same moment, measured from their position
    /// reports (each on its own clock from the common start, until it passed the target):
    /// which two, how far, when and how far apart in height. `None` with one aircraft.
    pub separation: Option<crate::plandoc::doc::SeparationDoc>,
}

/// One line of progress per UAV, for the CLI's display.
#[derive(Debug, Clone, PartialEq)]
pub struct UavProgress {
    pub id: String,
    pub current: u16,
    pub total: u16,
    pub distance_to_target_m: f64,
    pub elapsed_s: f64,
    pub arrived_s: Option<f64>,
    /// Predicted arrival at the airspeed in force (seconds after the start on the
    /// vehicle's clock; `None` until a prediction is made).
    pub predicted_arrival_s: Option<f64>,
    /// The common time steered to.
    pub target_arrival_s: f64,
    pub commanded_airspeed_mps: f64,
    /// Wind estimate, east and north, m/s.
    pub wind_mps: [f64; 2],
    /// Distance to the nearest other aircraft still flying, from the latest reports
    /// ([`super::watch`]); `None` when none is comparable.
    pub nearest_m: Option<f64>,
}

/// The stages of the flow, in order, for callers that track where a flight is (the
/// service's flight status).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlyStage {
    /// Waiting for every UAV's heartbeat, telemetry and GPS fix.
    Waiting,
    /// Planning from the live states (again after uploads that outlasted the lead).
    Planning,
    /// Uploading and verifying every mission.
    Uploading,
    /// Arming and the common start.
    Starting,
    /// Every UAV started; following them to the target.
    Flying,
}

/// Progress events for the caller to show.
#[derive(Debug, Clone)]
pub enum FlyEvent {
    Info(String),
    Uploaded(String, Result<UploadReport, Arc<GcsError>>),
    Progress(Vec<UavProgress>),
    /// The flow entered a stage.
    Stage(FlyStage),
    /// The plan about to be uploaded (with its missions); again for each new plan.
    Planned(Box<PlanDoc>),
}

/// The aircraft a failure concerns, each with its own error: `"uav1: ...; uav2: ..."`.
#[derive(Debug)]
pub struct PerUav<E>(pub Vec<(String, E)>);

impl<E: std::fmt::Display> std::fmt::Display for PerUav<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, (uav, e)) in self.0.iter().enumerate() {
            if i > 0 {
                write!(f, "; ")?;
            }
            write!(f, "{uav}: {e}")?;
        }
        Ok(())
    }
}

/// Each UAV's "name (sysid N)" for messages.
pub(super) fn who(scenario: &Scenario, i: usize) -> String {
    let u = &scenario.uavs[i];
    format!("{} (sysid {})", u.id, u.sysid)
}

/// Why one aircraft did not start.
#[derive(Debug, thiserror::Error)]
pub enum StartFailure {
    #[error("set current item {item}: {error}")]
    SetCurrent { item: u16, error: ExchangeError },
    #[error("set mode AUTO: {0}")]
    SetMode(ExchangeError),
    #[error("mode change to AUTO accepted, but the heartbeat still says mode {mode} after {waited:?}")]
    ModeNotShown { mode: u32, waited: Duration },
    #[error("in AUTO, but MISSION_CURRENT says {} instead of item {item} after {waited:?}", current.map_or("nothing".to_string(), |c| c.to_string()))]
    ItemNotShown { current: Option<u16>, item: u16, waited: Duration },
}
