//! Files people open: QGroundControl `.plan`, `QGC WPL 110`, GeoJSON and an SVG picture.
//!
//! All exporters read the JSON plan only, so a plan can be exported on another machine
//! long after it was made.
//!
//! May import: `plandoc::doc`, `mission` (items), `geometry`.

pub mod geojson;
pub mod qgc;
pub mod svg;
pub mod wpl;

use crate::geometry::frames::{EnuFrame, Geodetic};
use crate::plandoc::doc::{PlanDoc, UavPlan};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    Qgc,
    Wpl,
    Geojson,
    Svg,
}

impl Format {
    /// Whether a file holds one vehicle's mission (QGC and WPL) or the whole plan.
    pub fn single_vehicle(self) -> bool {
        matches!(self, Format::Qgc | Format::Wpl)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("the plan has no vehicle \"{0}\"")]
    NoVehicle(String),
    #[error("vehicle \"{0}\" has no mission items in this plan (plan it with a version that writes mission_items)")]
    NoItems(String),
}

pub(crate) fn enu_frame(plan: &PlanDoc) -> EnuFrame {
    EnuFrame::new(Geodetic::new(plan.origin.lat, plan.origin.lon, plan.origin.alt_m))
}

/// The vehicles an export covers: the one named, or all.
pub fn select<'a>(plan: &'a PlanDoc, vehicle: Option<&str>) -> Result<Vec<&'a UavPlan>, ExportError> {
    match vehicle {
        Some(id) => plan.uav(id).map(|u| vec![u]).ok_or_else(|| ExportError::NoVehicle(id.to_string())),
        None => Ok(plan.uavs.iter().collect()),
    }
}

/// Render one file's content.
pub fn render(plan: &PlanDoc, format: Format, uavs: &[&UavPlan]) -> Result<String, ExportError> {
    if format.single_vehicle() {
        let u = uavs[0];
        if u.mission_items.is_empty() {
            return Err(ExportError::NoItems(u.id.clone()));
        }
        return Ok(match format {
            Format::Qgc => qgc::render(plan, u),
            _ => wpl::render(&u.mission_items),
        });
    }
    Ok(match format {
        Format::Geojson => geojson::render(plan, uavs),
        _ => svg::render(plan, uavs),
    })
}
