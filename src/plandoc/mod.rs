//! The plan document: the JSON plan ([`doc`]: what `rendezvous plan --json` writes and
//! `export`, `upload`, `fly` and the service read and serve), how it is built from a
//! plan ([`build`]), how it reads on a terminal ([`report`]), the aircraft limits it was
//! made with ([`limits`]: the mission file's and the autopilot's), the files other
//! tools open ([`export`]), and the warnings of `paper` paths too steep for an autopilot
//! ([`steep`]). One place for the CLI, the HTTP API and `fly` alike.
//!
//! May import: `mission`, `plan`, `scenario`, `geometry`, `ids`, `input`.

pub mod apart;
pub mod build;
pub mod doc;
pub mod export;
pub mod limits;
pub mod report;
pub mod steep;

pub use build::{
    KError, PlanDocError, Planned, attach_missions, mission_inputs, plan_doc, plan_scenario, plan_with_missions,
    resolve_k, timed_missions, transition_docs,
};
pub use doc::{PlanDoc, PlanFileError, UavPlan};
