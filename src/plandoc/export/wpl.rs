//! The `QGC WPL 110` text format (Mission Planner, MAVProxy `wp load`).

use crate::geometry::frames::{deg_to_e7, e7_to_deg};
use crate::mission::items::{MissionItem, frame};
use std::fmt::Write as _;

/// Lat/lon in degrees with 8 decimals (finer than MISSION_ITEM_INT's 1e-7), as the
/// non-INT frame numbers these tools write.
pub fn render(items: &[MissionItem]) -> String {
    let mut out = String::from("QGC WPL 110\n");
    for it in items {
        let global = is_global(it.frame);
        let (x, y) = if global { (e7_to_deg(it.x), e7_to_deg(it.y)) } else { (it.x as f64, it.y as f64) };
        let _ = writeln!(
            out,
            "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{:.8}\t{:.8}\t{}\t{}",
            it.seq,
            u8::from(it.seq == 0),
            frame::canonical(it.frame),
            it.command,
            num(it.param1),
            num(it.param2),
            num(it.param3),
            num(it.param4),
            x,
            y,
            num(it.z),
            it.autocontinue
        );
    }
    out
}

fn is_global(f: u8) -> bool {
    matches!(frame::canonical(f), frame::GLOBAL | frame::GLOBAL_RELATIVE_ALT | frame::GLOBAL_TERRAIN_ALT)
}

fn num(v: f32) -> String {
    if v.is_nan() { "nan".to_string() } else { format!("{:.8}", v) }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WplError {
    #[error("line 1: expected the header \"QGC WPL 110\"")]
    Header,
    #[error("line {line}: expected 12 tab-separated fields, got {got}")]
    Fields { line: usize, got: usize },
    #[error("line {line}: field {field} is not a number: {text:?}")]
    Number { line: usize, field: usize, text: String },
}

/// Parse a WPL file back into items (frames as written: the non-INT numbers).
pub fn parse(text: &str) -> Result<Vec<MissionItem>, WplError> {
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some("QGC WPL 110") {
        return Err(WplError::Header);
    }
    let mut items = Vec::new();
    for (i, line) in lines.enumerate() {
        let line_no = i + 2;
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() != 12 {
            return Err(WplError::Fields { line: line_no, got: f.len() });
        }
        let n = |k: usize| -> Result<f64, WplError> {
            f[k].trim().parse::<f64>().map_err(|_| WplError::Number {
                line: line_no,
                field: k + 1,
                text: f[k].to_string(),
            })
        };
        let fr = n(2)? as u8;
        let global = is_global(fr);
        let (x, y) = if global { (deg_to_e7(n(8)?), deg_to_e7(n(9)?)) } else { (n(8)? as i32, n(9)? as i32) };
        items.push(MissionItem {
            seq: n(0)? as u16,
            frame: fr,
            command: n(3)? as u16,
            current: n(1)? as u8,
            autocontinue: n(11)? as u8,
            param1: n(4)? as f32,
            param2: n(5)? as f32,
            param3: n(6)? as f32,
            param4: n(7)? as f32,
            x,
            y,
            z: n(10)? as f32,
            planned_time_s: None,
        });
    }
    Ok(items)
}
