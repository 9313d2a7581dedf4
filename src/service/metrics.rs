//! What `/metrics` shows, in the OpenMetrics text format (which Prometheus scrapes), built
//! with `prometheus-client`: the counters and histograms the service keeps itself (uploads,
//! planning) in one registry, and what is read afresh at each scrape (each link's
//! [`crate::link::LinkStatus`], its vehicles, the flights in the store) in another. Link
//! counters are never copied: the link tasks own them.

use crate::link::LinkStatus;
use crate::store::FlightStatus;
use prometheus_client::encoding::{EncodeLabelSet, text};
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::Registry;
use std::time::Duration;

/// Upper bounds of the planning-time histogram, seconds.
const PLAN_BUCKETS_S: &[f64] = &[0.001, 0.005, 0.01, 0.05, 0.1, 0.5, 1.0, 5.0];
/// Upper bounds of the upload-time histogram (upload + read-back + check), seconds.
const UPLOAD_BUCKETS_S: &[f64] = &[0.05, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0];

/// The content type of [`Metrics::render`]'s text.
pub const CONTENT_TYPE: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct ResultLabel {
    result: &'static str,
}

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct LinkLabel {
    link: String,
}

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct LinkReason {
    link: String,
    reason: &'static str,
}

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct StatusLabel {
    status: &'static str,
}

/// The service's own counters.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    uploads: Family<ResultLabel, Counter>,
    upload_retries: Counter,
    plan_seconds: Histogram,
    upload_seconds: Histogram,
}

impl Default for Metrics {
    fn default() -> Self {
        let mut registry = Registry::default();
        let uploads = Family::<ResultLabel, Counter>::default();
        let upload_retries = Counter::default();
        let plan_seconds = Histogram::new(PLAN_BUCKETS_S.iter().copied());
        let upload_seconds = Histogram::new(UPLOAD_BUCKETS_S.iter().copied());
        registry.register("rendezvous_uploads", "Mission uploads by flights, by result.", uploads.clone());
        registry.register(
            "rendezvous_upload_retries",
            "Retransmissions during uploads and read-backs.",
            upload_retries.clone(),
        );
        registry.register(
            "rendezvous_plan_duration_seconds",
            "Time to plan a mission (graph, paths, missions).",
            plan_seconds.clone(),
        );
        registry.register(
            "rendezvous_upload_duration_seconds",
            "Upload, read-back and check of one mission.",
            upload_seconds.clone(),
        );
        // Both results are shown from the start (a family with no member is left out).
        for result in ["verified", "failed"] {
            let _ = uploads.get_or_create(&ResultLabel { result });
        }
        Metrics { registry, uploads, upload_retries, plan_seconds, upload_seconds }
    }
}

/// What one link contributes: its status and how many vehicles (and stale ones) it has.
pub struct LinkSample {
    pub status: LinkStatus,
    pub vehicles: usize,
    pub stale: usize,
}

impl Metrics {
    /// A mission uploaded and verified, with its retries and duration.
    pub fn upload_verified(&self, retries: u64, took: Duration) {
        self.uploads.get_or_create(&ResultLabel { result: "verified" }).inc();
        self.upload_retries.inc_by(retries);
        self.upload_seconds.observe(took.as_secs_f64());
    }

    pub fn upload_failed(&self) {
        self.uploads.get_or_create(&ResultLabel { result: "failed" }).inc();
    }

    /// A mission planned in `took`.
    pub fn planned(&self, took: Duration) {
        self.plan_seconds.observe(took.as_secs_f64());
    }

    /// The text exposition: the service's counters, then the links and flights as they
    /// are now.
    pub fn render(&self, links: &[LinkSample], flights: &[(FlightStatus, u64)]) -> String {
        let mut out = String::with_capacity(4096);
        let now = scrape_registry(links, flights);
        // Writing to a String cannot fail.
        let _ = text::encode_registry(&mut out, &self.registry);
        let _ = text::encode_registry(&mut out, &now);
        let _ = text::encode_eof(&mut out);
        out
    }
}

/// A registry of what is read at this scrape.
fn scrape_registry(links: &[LinkSample], flights: &[(FlightStatus, u64)]) -> Registry {
    let mut r = Registry::default();
    let gauge = |f: &dyn Fn(&LinkSample) -> i64| {
        links.iter().map(|l| (LinkLabel { link: l.status.url.clone() }, f(l))).collect::<Vec<_>>()
    };
    register_gauges(&mut r, "rendezvous_vehicles", "Vehicles heard, per link.", gauge(&|l| l.vehicles as i64));
    register_gauges(
        &mut r,
        "rendezvous_vehicles_stale",
        "Vehicles without a heartbeat for the stale period.",
        gauge(&|l| l.stale as i64),
    );
    register_gauges(
        &mut r,
        "rendezvous_link_open",
        "1 if the link's transport is open.",
        gauge(&|l| l.status.open as i64),
    );
    let counters = |f: &dyn Fn(&LinkStatus) -> u64| {
        links.iter().map(|l| (LinkLabel { link: l.status.url.clone() }, f(&l.status))).collect::<Vec<_>>()
    };
    register_counters(&mut r, "rendezvous_link_messages_in", "MAVLink frames received.", counters(&|s| s.frames_in));
    register_counters(&mut r, "rendezvous_link_messages_out", "MAVLink frames sent.", counters(&|s| s.frames_out));
    let bad: Vec<(LinkReason, u64)> = links
        .iter()
        .flat_map(|l| {
            let s = &l.status;
            [
                ("crc", s.rejected_crc),
                ("decode", s.rejected_decode),
                ("unsigned", s.rejected_unsigned),
                ("bad_signature", s.rejected_bad_signature),
            ]
            .map(|(reason, n)| (LinkReason { link: s.url.clone(), reason }, n))
        })
        .collect();
    register_counters(&mut r, "rendezvous_link_bad_frames", "Frames rejected, by reason.", bad);
    register_counters(
        &mut r,
        "rendezvous_link_dropped",
        "Frames dropped (vehicle queue full or no route).",
        counters(&|s| s.dropped_overflow + s.unroutable),
    );
    let by_status: Vec<(StatusLabel, i64)> = FlightStatus::ALL
        .iter()
        .map(|s| {
            let n = flights.iter().find(|(f, _)| f == s).map_or(0, |x| x.1);
            (StatusLabel { status: s.as_str() }, n as i64)
        })
        .collect();
    register_gauges(&mut r, "rendezvous_flights", "Flights in the store, by status.", by_status);
    r
}

/// A gauge family whose members are these values.
fn register_gauges<L: EncodeLabelSet + Clone + std::hash::Hash + Eq + std::fmt::Debug + Send + Sync + 'static>(
    r: &mut Registry,
    name: &str,
    help: &str,
    values: Vec<(L, i64)>,
) {
    let family = Family::<L, Gauge>::default();
    for (l, v) in values {
        family.get_or_create(&l).set(v);
    }
    r.register(name, help, family);
}

/// A counter family whose members are these totals.
fn register_counters<L: EncodeLabelSet + Clone + std::hash::Hash + Eq + std::fmt::Debug + Send + Sync + 'static>(
    r: &mut Registry,
    name: &str,
    help: &str,
    values: Vec<(L, u64)>,
) {
    let family = Family::<L, Counter>::default();
    for (l, v) in values {
        family.get_or_create(&l).inc_by(v);
    }
    r.register(name, help, family);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exposition_has_every_family_with_labels_and_cumulative_buckets() {
        let m = Metrics::default();
        m.planned(Duration::from_millis(3));
        m.planned(Duration::from_millis(300));
        m.upload_verified(4, Duration::from_millis(80));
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
            "rendezvous_uploads_total{result=\"verified\"} 1",
            "rendezvous_uploads_total{result=\"failed\"} 0",
            "rendezvous_plan_duration_seconds_bucket{le=\"0.005\"} 1",
            "rendezvous_plan_duration_seconds_bucket{le=\"0.5\"} 2",
            "rendezvous_plan_duration_seconds_bucket{le=\"+Inf\"} 2",
            "rendezvous_plan_duration_seconds_count 2",
            "rendezvous_flights{status=\"arrived\"} 2",
            "rendezvous_flights{status=\"flying\"} 0",
            "# EOF",
        ] {
            assert!(text.lines().any(|l| l == line), "missing {line}:\n{text}");
        }
        // Every sample line belongs to a family declared by a TYPE line.
        for l in text.lines().filter(|l| !l.starts_with('#')) {
            let name = l.split(['{', ' ']).next().unwrap();
            let family = ["_bucket", "_sum", "_count", "_total", "_created"]
                .iter()
                .fold(name, |n, s| n.strip_suffix(s).unwrap_or(n));
            assert!(text.contains(&format!("# TYPE {family} ")), "{l}");
        }
    }
}
