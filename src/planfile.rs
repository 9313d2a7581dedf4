//! The JSON plan: what `rendezvous plan` writes and `export`, `upload` and the daemon read.
//!
//! One schema, versioned by `schema`; fields are added by later stages, never renamed.
//! Readers ignore unknown fields so that an older reader can still upload a newer plan.

use crate::geometry::{Obstacle, Vec3};
use crate::mission::MissionItem;
use crate::scenario::{Bounds, Origin};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const SCHEMA_VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanDoc {
    pub schema: u32,
    pub mission: String,
    pub origin: Origin,
    pub bounds: Bounds,
    pub target: Vec3,
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    pub uavs: Vec<UavPlan>,
    /// Wall time of each planning stage, milliseconds.
    #[serde(default)]
    pub timings_ms: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UavPlan {
    pub id: String,
    pub sysid: u8,
    pub candidates: Vec<CandidateDoc>,
    #[serde(default)]
    pub mission_items: Vec<MissionItem>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateDoc {
    pub rank: usize,
    pub waypoints: Vec<Vec3>,
    /// Indices of the waypoint-graph nodes (the paper's node sequences).
    pub nodes: Vec<usize>,
    pub polyline_length_m: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum PlanFileError {
    #[error("{path}: cannot read: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}:{line}:{column}: not a rendezvous plan: {message}")]
    Parse { path: String, line: usize, column: usize, message: String },
    #[error("{path}: plan schema {found} is newer than this program understands ({SCHEMA_VERSION})")]
    Schema { path: String, found: u32 },
}

impl PlanDoc {
    pub fn load(path: &Path) -> Result<PlanDoc, PlanFileError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| PlanFileError::Read { path: p.clone(), source })?;
        let doc: PlanDoc = serde_json::from_str(&text).map_err(|e| PlanFileError::Parse {
            path: p.clone(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        if doc.schema > SCHEMA_VERSION {
            return Err(PlanFileError::Schema { path: p, found: doc.schema });
        }
        Ok(doc)
    }

    pub fn uav(&self, id: &str) -> Option<&UavPlan> {
        self.uavs.iter().find(|u| u.id == id)
    }
}
