//! Counters the service keeps itself (uploads, planning) and the Prometheus text format of
//! everything `/metrics` shows. Link counters are not duplicated here: they are read from
//! each link's [`crate::link::LinkStatus`] when scraped.

use crate::link::LinkStatus;
use crate::store::FlightStatus;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Upper bounds of the planning-time histogram, seconds.
const PLAN_BUCKETS_S: &[f64] = &[0.001, 0.005, 0.01, 0.05, 0.1, 0.5, 1.0, 5.0];
/// Upper bounds of the upload-time histogram (upload + read-back + check), seconds.
const UPLOAD_BUCKETS_S: &[f64] = &[0.05, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0];

#[derive(Debug)]
pub struct Histogram {
    bounds: &'static [f64],
    counts: Vec<AtomicU64>,
    sum_us: AtomicU64,
    count: AtomicU64,
}

impl Histogram {
    fn new(bounds: &'static [f64]) -> Histogram {
        Histogram {
            bounds,
            counts: bounds.iter().map(|_| AtomicU64::new(0)).collect(),
            sum_us: AtomicU64::new(0),
            count: AtomicU64::new(0),
        }
    }

    pub fn observe(&self, d: Duration) {
        let s = d.as_secs_f64();
        for (b, c) in self.bounds.iter().zip(&self.counts) {
            if s <= *b {
                c.fetch_add(1, Ordering::Relaxed);
            }
        }
        self.sum_us.fetch_add(d.as_micros() as u64, Ordering::Relaxed);
        self.count.fetch_add(1, Ordering::Relaxed);
    }

    fn write(&self, out: &mut String, name: &str, help: &str) {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} histogram");
        for (b, c) in self.bounds.iter().zip(&self.counts) {
            let _ = writeln!(out, "{name}_bucket{{le=\"{b}\"}} {}", c.load(Ordering::Relaxed));
        }
        let n = self.count.load(Ordering::Relaxed);
        let _ = writeln!(out, "{name}_bucket{{le=\"+Inf\"}} {n}");
        let _ = writeln!(out, "{name}_sum {}", self.sum_us.load(Ordering::Relaxed) as f64 / 1e6);
        let _ = writeln!(out, "{name}_count {n}");
    }
}

#[derive(Debug)]
pub struct Metrics {
    pub uploads_verified: AtomicU64,
    pub uploads_failed: AtomicU64,
    pub upload_retries: AtomicU64,
    pub plan_seconds: Histogram,
    pub upload_seconds: Histogram,
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics {
            uploads_verified: AtomicU64::new(0),
            uploads_failed: AtomicU64::new(0),
            upload_retries: AtomicU64::new(0),
            plan_seconds: Histogram::new(PLAN_BUCKETS_S),
            upload_seconds: Histogram::new(UPLOAD_BUCKETS_S),
        }
    }
}

/// What one link contributes: its status and how many vehicles (and stale ones) it has.
pub struct LinkSample {
    pub status: LinkStatus,
    pub vehicles: usize,
    pub stale: usize,
}

fn escape(v: &str) -> String {
    v.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n")
}

impl Metrics {
    /// The Prometheus text exposition (version 0.0.4).
    pub fn render(&self, links: &[LinkSample], flights: &[(FlightStatus, u64)]) -> String {
        let mut out = String::with_capacity(4096);
        let gauge = |out: &mut String, name: &str, help: &str, kind: &str| {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}");
        };
        gauge(&mut out, "rendezvous_vehicles", "Vehicles heard, per link.", "gauge");
        for l in links {
            let _ = writeln!(out, "rendezvous_vehicles{{link=\"{}\"}} {}", escape(&l.status.url), l.vehicles);
        }
        gauge(&mut out, "rendezvous_vehicles_stale", "Vehicles without a heartbeat for the stale period.", "gauge");
        for l in links {
            let _ = writeln!(out, "rendezvous_vehicles_stale{{link=\"{}\"}} {}", escape(&l.status.url), l.stale);
        }
        gauge(&mut out, "rendezvous_link_open", "1 if the link's transport is open.", "gauge");
        for l in links {
            let _ =
                writeln!(out, "rendezvous_link_open{{link=\"{}\"}} {}", escape(&l.status.url), u8::from(l.status.open));
        }
        gauge(&mut out, "rendezvous_link_messages_in_total", "MAVLink frames received.", "counter");
        for l in links {
            let _ = writeln!(
                out,
                "rendezvous_link_messages_in_total{{link=\"{}\"}} {}",
                escape(&l.status.url),
                l.status.frames_in
            );
        }
        gauge(&mut out, "rendezvous_link_messages_out_total", "MAVLink frames sent.", "counter");
        for l in links {
            let _ = writeln!(
                out,
                "rendezvous_link_messages_out_total{{link=\"{}\"}} {}",
                escape(&l.status.url),
                l.status.frames_out
            );
        }
        gauge(&mut out, "rendezvous_link_bad_frames_total", "Frames rejected, by reason.", "counter");
        for l in links {
            let s = &l.status;
            for (reason, n) in [
                ("crc", s.rejected_crc),
                ("decode", s.rejected_decode),
                ("unsigned", s.rejected_unsigned),
                ("bad_signature", s.rejected_bad_signature),
            ] {
                let _ = writeln!(
                    out,
                    "rendezvous_link_bad_frames_total{{link=\"{}\",reason=\"{reason}\"}} {n}",
                    escape(&s.url)
                );
            }
        }
        gauge(&mut out, "rendezvous_link_dropped_total", "Frames dropped (vehicle queue full or no route).", "counter");
        for l in links {
            let _ = writeln!(
                out,
                "rendezvous_link_dropped_total{{link=\"{}\"}} {}",
                escape(&l.status.url),
                l.status.dropped_overflow + l.status.unroutable
            );
        }
        gauge(&mut out, "rendezvous_uploads_total", "Mission uploads by flights, by result.", "counter");
        let _ = writeln!(
            out,
            "rendezvous_uploads_total{{result=\"verified\"}} {}",
            self.uploads_verified.load(Ordering::Relaxed)
        );
        let _ = writeln!(
            out,
            "rendezvous_uploads_total{{result=\"failed\"}} {}",
            self.uploads_failed.load(Ordering::Relaxed)
        );
        gauge(&mut out, "rendezvous_upload_retries_total", "Retransmissions during uploads and read-backs.", "counter");
        let _ = writeln!(out, "rendezvous_upload_retries_total {}", self.upload_retries.load(Ordering::Relaxed));
        self.plan_seconds.write(
            &mut out,
            "rendezvous_plan_duration_seconds",
            "Time to plan a mission (graph, paths, missions).",
        );
        self.upload_seconds.write(
            &mut out,
            "rendezvous_upload_duration_seconds",
            "Upload, read-back and check of one mission.",
        );
        gauge(&mut out, "rendezvous_flights", "Flights in the store, by status.", "gauge");
        for s in FlightStatus::ALL {
            let n = flights.iter().find(|(f, _)| *f == s).map_or(0, |x| x.1);
            let _ = writeln!(out, "rendezvous_flights{{status=\"{}\"}} {n}", s.as_str());
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exposition_has_every_family_with_labels_and_cumulative_buckets() {
        let m = Metrics::default();
        m.plan_seconds.observe(Duration::from_millis(3));
        m.plan_seconds.observe(Duration::from_millis(300));
        m.upload_retries.fetch_add(4, Ordering::Relaxed);
        let link = LinkSample {
            status: LinkStatus {
                url: "udpin:0.0.0.0:14550".into(),
                open: true,
                frames_in: 10,
                rejected_crc: 2,
                ..LinkStatus::default()
            },
            vehicles: 3,
            stale: 1,
        };
        let text = m.render(&[link], &[(FlightStatus::Arrived, 2)]);
        for line in [
            "rendezvous_vehicles{link=\"udpin:0.0.0.0:14550\"} 3",
            "rendezvous_vehicles_stale{link=\"udpin:0.0.0.0:14550\"} 1",
            "rendezvous_link_messages_in_total{link=\"udpin:0.0.0.0:14550\"} 10",
            "rendezvous_link_bad_frames_total{link=\"udpin:0.0.0.0:14550\",reason=\"crc\"} 2",
            "rendezvous_upload_retries_total 4",
            "rendezvous_plan_duration_seconds_bucket{le=\"0.005\"} 1",
            "rendezvous_plan_duration_seconds_bucket{le=\"0.5\"} 2",
            "rendezvous_plan_duration_seconds_bucket{le=\"+Inf\"} 2",
            "rendezvous_plan_duration_seconds_count 2",
            "rendezvous_flights{status=\"arrived\"} 2",
            "rendezvous_flights{status=\"flying\"} 0",
        ] {
            assert!(text.lines().any(|l| l == line), "missing {line}:\n{text}");
        }
        // Every sample line belongs to a family declared by a TYPE line.
        for l in text.lines().filter(|l| !l.starts_with('#')) {
            let name = l.split(['{', ' ']).next().unwrap();
            let family = name.trim_end_matches("_bucket").trim_end_matches("_sum").trim_end_matches("_count");
            assert!(text.contains(&format!("# TYPE {family} ")), "{l}");
        }
    }
}
