//! What the store keeps and the API shows: flights (with each UAV's progress), plans and
//! flight events. One set of types for both, so that what a restarted service reads back
//! is exactly what it served before.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Where a flight is. The first five follow `rendezvous fly`'s stages; the others are final.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum FlightStatus {
    Waiting,
    Planning,
    Uploading,
    Starting,
    Flying,
    /// Every UAV reached the target.
    Arrived,
    Failed,
    /// Stopped through the API: every UAV was commanded to RTL or loiter.
    Aborted,
    /// The service stopped while the flight ran (the aircraft kept flying their missions).
    Interrupted,
}

impl FlightStatus {
    pub const ALL: [FlightStatus; 9] = [
        FlightStatus::Waiting,
        FlightStatus::Planning,
        FlightStatus::Uploading,
        FlightStatus::Starting,
        FlightStatus::Flying,
        FlightStatus::Arrived,
        FlightStatus::Failed,
        FlightStatus::Aborted,
        FlightStatus::Interrupted,
    ];

    pub fn is_final(self) -> bool {
        matches!(self, FlightStatus::Arrived | FlightStatus::Failed | FlightStatus::Aborted | FlightStatus::Interrupted)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            FlightStatus::Waiting => "waiting",
            FlightStatus::Planning => "planning",
            FlightStatus::Uploading => "uploading",
            FlightStatus::Starting => "starting",
            FlightStatus::Flying => "flying",
            FlightStatus::Arrived => "arrived",
            FlightStatus::Failed => "failed",
            FlightStatus::Aborted => "aborted",
            FlightStatus::Interrupted => "interrupted",
        }
    }

    pub fn parse(s: &str) -> Option<FlightStatus> {
        FlightStatus::ALL.into_iter().find(|f| f.as_str() == s)
    }
}

/// Where one UAV of a flight is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum UavStatus {
    Waiting,
    Planning,
    Uploading,
    /// Its mission is uploaded and verified.
    Uploaded,
    UploadFailed,
    Starting,
    Flying,
    Arrived,
    /// The flight ended without this UAV's arrival.
    Failed,
    /// Commanded to RTL or loiter by an abort (acknowledged).
    Aborted,
    /// An abort could not command it (see the flight's `error`).
    AbortFailed,
    Interrupted,
}

/// The upload of one UAV's mission, once read back and verified (or failed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct UploadView {
    pub items: usize,
    /// Our retransmissions during the upload and the read-back.
    pub retries: u32,
    pub verified: bool,
    /// Upload, read-back and check, seconds.
    pub elapsed_s: f64,
}

/// One UAV of a flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct UavView {
    pub id: String,
    pub sysid: u8,
    pub status: UavStatus,
    /// MISSION_CURRENT item.
    pub item: u16,
    /// Items of its mission (0 before the plan).
    pub items: u16,
    /// Distance to the target (null before a position with a 3D fix).
    pub distance_to_target_m: Option<f64>,
    /// Predicted arrival, seconds after the start on the vehicle's clock.
    pub predicted_arrival_s: Option<f64>,
    /// Arrival at the target (closest approach), seconds after the start, vehicle clock.
    pub arrival_s: Option<f64>,
    pub upload: Option<UploadView>,
    /// Distance to the nearest other aircraft of the flight still flying, from their latest
    /// reports (null before two of them report together); the flight's smallest current
    /// separation is the least of these.
    #[serde(default)]
    pub nearest_m: Option<f64>,
}

/// A flight as `GET /v1/flights/{id}` shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FlightView {
    pub id: i64,
    pub status: FlightStatus,
    /// The mission file's `name`.
    pub mission: String,
    /// The plan flown (the latest, if the flow planned again), once planned.
    pub plan_id: Option<i64>,
    /// Common arrival time of the plan, seconds after the start.
    pub planned_arrival_s: Option<f64>,
    /// Latest minus earliest arrival, seconds (once every UAV arrived).
    pub spread_s: Option<f64>,
    /// What went wrong (failed, aborted with unacknowledged commands, interrupted).
    pub error: Option<String>,
    /// Unix time of the request, seconds.
    pub created_unix_s: f64,
    /// Unix time of the last change, seconds.
    pub updated_unix_s: f64,
    pub uavs: Vec<UavView>,
}

impl FlightView {
    /// The system ids the flight uses (one flight per aircraft at a time).
    pub fn sysids(&self) -> Vec<u8> {
        self.uavs.iter().map(|u| u.sysid).collect()
    }

    /// The flight as the service finds it after a restart: final, with every UAV that had
    /// not arrived marked interrupted.
    pub fn interrupt(&mut self, now_unix_s: f64) {
        let was = self.status;
        self.status = FlightStatus::Interrupted;
        self.error = Some(format!(
            "the service stopped while the flight was {}; the aircraft keep flying their missions",
            was.as_str()
        ));
        for u in &mut self.uavs {
            if u.status != UavStatus::Arrived {
                u.status = UavStatus::Interrupted;
            }
        }
        self.updated_unix_s = now_unix_s;
    }
}

/// A plan in the list (`GET /v1/plans`), without its plan JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlanSummary {
    pub id: i64,
    /// Always `planned`: a plan is stored once made.
    pub status: String,
    pub mission: String,
    /// `file` (positions from the mission file), `live` (from telemetry) or `flight`.
    pub source: String,
    /// The flight that made it (source `flight`).
    pub flight_id: Option<i64>,
    /// Common arrival time of the missions, seconds after the start.
    pub arrival_time_s: Option<f64>,
    pub uavs: Vec<String>,
    pub created_unix_s: f64,
}

/// One stored event of a flight (stage changes, uploads, messages of the flow, the end).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FlightEvent {
    pub seq: i64,
    pub at_unix_s: f64,
    /// `status`, `info`, `upload`, `plan`, `abort`, `arrival`.
    pub kind: String,
    pub message: String,
}

/// Unix time now, seconds.
pub fn unix_now() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}
