//! What `/metrics` shows, in the OpenMetrics text format (which Prometheus scrapes), built
//! with `prometheus-client`: the counters and histograms the service keeps itself (uploads,
//! planning, HTTP requests per route) in one registry, and what is read afresh at each
//! scrape (each link's [`crate::link::LinkStatus`], its vehicles, the flights in the store,
//! the store's size, the process's memory, CPU and files, the build) in another. Link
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

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RouteLabel {
    method: String,
    route: String,
}

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RouteStatus {
    method: String,
    route: String,
    status: String,
}

#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
struct BuildLabel {
    version: &'static str,
}

/// Upper bounds of the HTTP request-time histogram, seconds.
const HTTP_BUCKETS_S: &[f64] = &[0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.5, 1.0, 5.0];

/// The service's own counters.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    uploads: Family<ResultLabel, Counter>,
    upload_retries: Counter,
    plan_seconds: Histogram,
    upload_seconds: Histogram,
    http_requests: Family<RouteStatus, Counter>,
    http_seconds: Family<RouteLabel, Histogram>,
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
        let http_requests = Family::<RouteStatus, Counter>::default();
        let http_seconds =
            Family::<RouteLabel, Histogram>::new_with_constructor(|| Histogram::new(HTTP_BUCKETS_S.iter().copied()));
        registry.register(
            "rendezvous_http_requests",
            "HTTP requests answered, by method, route (its template) and status.",
            http_requests.clone(),
        );
        registry.register(
            "rendezvous_http_request_duration_seconds",
            "Time to answer an HTTP request (to its headers; a stream's life is not counted), by method and route.",
            http_seconds.clone(),
        );
        // Both results are shown from the start (a family with no member is left out).
        for result in ["verified", "failed"] {
            let _ = uploads.get_or_create(&ResultLabel { result });
        }
        Metrics { registry, uploads, upload_retries, plan_seconds, upload_seconds, http_requests, http_seconds }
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

    /// An HTTP request answered: its method, route template (`/v1/flights/{id}`, or
    /// `unmatched`), status code and time to its response's headers.
    pub fn http_request(&self, method: &str, route: &str, status: u16, took: Duration) {
        let (method, route) = (method.to_string(), route.to_string());
        let labels = RouteStatus { method: method.clone(), route: route.clone(), status: status.to_string() };
        self.http_requests.get_or_create(&labels).inc();
        self.http_seconds.get_or_create(&RouteLabel { method, route }).observe(took.as_secs_f64());
    }

    /// The text exposition: the service's counters, then the links, flights, store and
    /// process as they are now.
    pub fn render(&self, links: &[LinkSample], flights: &[(FlightStatus, u64)], store_bytes: Option<u64>) -> String {
        let mut out = String::with_capacity(4096);
        let mut now = scrape_registry(links, flights);
        register_scrape_extras(&mut now, store_bytes);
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
                ("sysid", s.rejected_sysid),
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
    for (name, help, f) in LINK_COUNTERS {
        register_counters(&mut r, name, help, counters(f));
    }
    let drops: Vec<(LinkLabel, u64)> =
        links.iter().filter_map(|l| Some((LinkLabel { link: l.status.url.clone() }, l.status.kernel_drops?))).collect();
    register_counters(
        &mut r,
        "rendezvous_link_kernel_drops",
        "UDP datagrams the OS dropped for a full receive buffer (links whose OS says).",
        drops,
    );
    let buffers: Vec<(LinkLabel, i64)> = links
        .iter()
        .filter_map(|l| Some((LinkLabel { link: l.status.url.clone() }, l.status.recv_buffer_bytes? as i64)))
        .collect();
    register_gauges(&mut r, "rendezvous_link_receive_buffer_bytes", "UDP receive buffer the OS granted.", buffers);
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

/// A link counter: its name, help and field.
type LinkCounter = (&'static str, &'static str, &'static dyn Fn(&LinkStatus) -> u64);

/// The links' counters of what they skipped, dropped and reopened, beside the frames and
/// the rejections ([`crate::link::LinkStatus`]; `docs/links.md` says when each moves).
const LINK_COUNTERS: &[LinkCounter] = &[
    ("rendezvous_link_garbage_bytes", "Bytes that belong to no frame, skipped.", &|s| s.garbage_bytes),
    (
        "rendezvous_link_unknown_messages",
        "Well-formed frames of message ids the dialect does not know, skipped.",
        &|s| s.unknown_messages,
    ),
    ("rendezvous_link_lenient_decodes", "Frames decoded with enum values the dialect does not know.", &|s| {
        s.lenient_decodes
    }),
    (
        "rendezvous_link_resync_budget_exhausted",
        "Times resynchronising on garbage used up its checksum budget.",
        &|s| s.resync_budget_exhausted,
    ),
    ("rendezvous_link_oversize_datagrams", "Datagrams longer than the link's max_datagram, dropped unparsed.", &|s| {
        s.oversize_datagrams
    }),
    (
        "rendezvous_link_identity_conflicts",
        "Times a system id was heard from a second address while its first was alive.",
        &|s| s.identity_conflicts,
    ),
    ("rendezvous_link_foreign_frames", "Frames claiming a known system id from another address (dropped).", &|s| {
        s.foreign_frames
    }),
    ("rendezvous_link_reopens", "Times the link's transport was opened again.", &|s| s.reopens),
];

/// The build, the store's size and the process (Linux `/proc/self`; left out where it
/// cannot be read).
fn register_scrape_extras(r: &mut Registry, store_bytes: Option<u64>) {
    register_gauges(
        r,
        "rendezvous_build_info",
        "The running build (1).",
        vec![(BuildLabel { version: env!("CARGO_PKG_VERSION") }, 1)],
    );
    if let Some(b) = store_bytes {
        r.register(
            "rendezvous_store_bytes",
            "Size of the SQLite store (with its write-ahead log).",
            gauge_of(b as i64),
        );
    }
    let p = ProcessSample::read();
    if let Some(rss) = p.resident_bytes {
        r.register("process_resident_memory_bytes", "Resident memory size.", gauge_of(rss as i64));
    }
    if let Some(v) = p.virtual_bytes {
        r.register("process_virtual_memory_bytes", "Virtual memory size.", gauge_of(v as i64));
    }
    if let Some(cpu) = p.cpu_seconds {
        let c = prometheus_client::metrics::counter::Counter::<f64, std::sync::atomic::AtomicU64>::default();
        c.inc_by(cpu);
        r.register("process_cpu_seconds", "User and system CPU time.", c);
    }
    if let Some(fds) = p.open_fds {
        r.register("process_open_fds", "Open file descriptors.", gauge_of(fds as i64));
    }
    if let Some(t) = p.threads {
        r.register("process_threads", "Threads of the process.", gauge_of(t as i64));
    }
}

fn gauge_of(v: i64) -> Gauge {
    let g = Gauge::default();
    g.set(v);
    g
}

/// The process's own figures, from `/proc/self` (Linux); `None` where they cannot be read.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct ProcessSample {
    pub resident_bytes: Option<u64>,
    pub virtual_bytes: Option<u64>,
    pub cpu_seconds: Option<f64>,
    pub open_fds: Option<u64>,
    pub threads: Option<u64>,
}

impl ProcessSample {
    pub fn read() -> ProcessSample {
        // SAFETY: sysconf only reads configuration values.
        let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
        let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
        let mut out = ProcessSample {
            open_fds: std::fs::read_dir("/proc/self/fd").ok().map(|d| d.count() as u64),
            ..ProcessSample::default()
        };
        if let Ok(statm) = std::fs::read_to_string("/proc/self/statm") {
            let f: Vec<u64> = statm.split_whitespace().filter_map(|x| x.parse().ok()).collect();
            if page > 0 && f.len() >= 2 {
                out.virtual_bytes = Some(f[0] * page as u64);
                out.resident_bytes = Some(f[1] * page as u64);
            }
        }
        if let Ok(stat) = std::fs::read_to_string("/proc/self/stat") {
            // Fields after the command (in parentheses, which may hold spaces): state is
            // field 3; utime 14, stime 15, num_threads 20.
            if let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) {
                let f: Vec<&str> = rest.split_whitespace().collect();
                let num = |i: usize| f.get(i - 3).and_then(|x| x.parse::<u64>().ok());
                if let (Some(u), Some(s), true) = (num(14), num(15), ticks > 0) {
                    out.cpu_seconds = Some((u + s) as f64 / ticks as f64);
                }
                out.threads = num(20);
            }
        }
        out
    }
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
        let text = m.render(&[link], &[(FlightStatus::Arrived, 2)], Some(4096));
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
