//! `rendezvous serve` on ephemeral ports, through HTTP only: every route, the errors
//! (401, 400 naming field and line, 404, 405, 409, 413, 415, 422), the OpenAPI document,
//! configuration errors, signals and sd_notify, restarts. No aircraft here (flights wait
//! for theirs); the flights with the SITL stubs are in `service_e2e.rs`.

mod common;

use common::*;
use std::os::unix::net::UnixDatagram;
use std::sync::mpsc;
use std::time::Duration;

/// Every route the service serves: the OpenAPI document must list exactly these.
const ROUTES: &[(&str, &str)] = &[
    ("get", "/"),
    ("get", "/metrics"),
    ("get", "/v1/health"),
    ("get", "/v1/openapi.json"),
    ("get", "/v1/events"),
    ("get", "/v1/vehicles"),
    ("get", "/v1/vehicles/{sysid}"),
    ("get", "/v1/plans"),
    ("post", "/v1/plans"),
    ("get", "/v1/plans/{id}"),
    ("delete", "/v1/plans/{id}"),
    ("get", "/v1/plans/{id}/export"),
    ("get", "/v1/flights"),
    ("post", "/v1/flights"),
    ("get", "/v1/flights/{id}"),
    ("delete", "/v1/flights/{id}"),
    ("get", "/v1/flights/{id}/events"),
    ("post", "/v1/flights/{id}/abort"),
];

/// Equal JSON, numbers within 1e-9 relative (the planner's last bits differ between a
/// planning in the CLI's main thread and one in the service's worker thread).
fn same_json(a: &serde_json::Value, b: &serde_json::Value, at: &str) {
    use serde_json::Value::*;
    match (a, b) {
        (Object(x), Object(y)) => {
            let (mut kx, mut ky): (Vec<_>, Vec<_>) = (x.keys().collect(), y.keys().collect());
            kx.sort();
            ky.sort();
            assert_eq!(kx, ky, "keys of {at}");
            for (k, v) in x {
                same_json(v, &y[k], &format!("{at}.{k}"));
            }
        }
        (Array(x), Array(y)) => {
            assert_eq!(x.len(), y.len(), "length of {at}");
            for (i, (u, v)) in x.iter().zip(y).enumerate() {
                same_json(u, v, &format!("{at}[{i}]"));
            }
        }
        (Number(x), Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!((x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1.0), "{at}: {x} != {y}");
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

fn paper() -> std::path::PathBuf {
    mission("paper-3uav.toml")
}

/// The API's contract as a client sees it: the OpenAPI document the service serves passes a
/// real validator (openapi-spec-validator), and a Python client generated from it
/// (openapi-python-client, both in `sitl/.venv` from `sitl/requirements-api.txt`) calls the
/// running service: its health, and the flights listed with a query parameter.
#[test]
fn the_openapi_document_validates_and_a_client_generated_from_it_calls_the_service() {
    let dir = tempfile::tempdir().unwrap();
    let s = start(ServerOpts::new(dir.path()));
    let doc = s.get("/v1/openapi.json");
    assert_eq!(doc.status, 200);
    let spec = dir.path().join("openapi.json");
    std::fs::write(&spec, doc.text()).unwrap();
    let py = python();
    let bin = py.parent().unwrap();
    let run = |cmd: &mut std::process::Command, what: &str| {
        let out = cmd.output().unwrap_or_else(|e| panic!("{what}: {e} (run `bash deploy/bootstrap.sh`)"));
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success(), "{what} failed:\n{text}");
        text
    };
    let checked = run(
        std::process::Command::new(&py).args(["-m", "openapi_spec_validator"]).arg(&spec),
        "openapi-spec-validator",
    );
    assert!(checked.contains(": OK"), "{checked}");
    // Every query parameter is declared in the query, every path parameter in the path.
    let doc: serde_json::Value = serde_json::from_str(&doc.text()).unwrap();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            for p in op["parameters"].as_array().into_iter().flatten() {
                let (name, place) = (p["name"].as_str().unwrap(), p["in"].as_str().unwrap());
                let in_path = path.contains(&format!("{{{name}}}"));
                assert_eq!(place == "path", in_path, "{method} {path}: parameter {name} is declared in {place}");
            }
        }
    }
    // The bounds and defaults it states are the service's own.
    let param = |op: &str, name: &str| -> serde_json::Value {
        let ops = doc["paths"].as_object().unwrap().values().flat_map(|i| i.as_object().unwrap().values());
        let op = ops.into_iter().find(|o| o["operationId"] == op).unwrap_or_else(|| panic!("no operation {op}"));
        op["parameters"].as_array().unwrap().iter().find(|p| p["name"] == name).unwrap()["schema"].clone()
    };
    for op in ["create_plan", "create_flight"] {
        assert_eq!(param(op, "k")["maximum"].as_f64(), Some(rendezvous::scenario::MAX_K as f64), "{op} k");
    }
    for op in ["list_plans", "list_flights"] {
        assert_eq!(param(op, "limit")["default"].as_u64(), Some(rendezvous::api::DEFAULT_LIMIT as u64), "{op}");
    }
    let out = dir.path().join("client");
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
    run(
        std::process::Command::new(bin.join("openapi-python-client"))
            .args(["generate", "--path"])
            .arg(&spec)
            .arg("--output-path")
            .arg(&out)
            .env("PATH", path),
        "openapi-python-client generate",
    );
    let script = format!(
        r#"
from rendezvous_client import Client
from rendezvous_client.api.service import get_health
from rendezvous_client.api.flights import list_flights
c = Client(base_url="http://{addr}")
h = get_health.sync(client=c)
print("health", h.status, h.version)
r = list_flights.sync_detailed(client=c, limit=1)
print("flights", r.status_code, len(r.parsed))
"#,
        addr = s.addr
    );
    let said =
        run(std::process::Command::new(&py).arg("-c").arg(script).env("PYTHONPATH", &out), "the generated client");
    assert!(said.contains(&format!("health ok {}", env!("CARGO_PKG_VERSION"))), "{said}");
    assert!(said.contains("flights 200 0"), "{said}");
}

/// `/metrics` as Prometheus reads it: the OpenMetrics parser of the Prometheus Python client
/// takes the whole exposition, and it holds the HTTP requests per route (with their
/// latency), the build, the store's size, the process, and every link counter.
#[test]
fn metrics_parse_as_openmetrics_with_requests_per_route_links_store_and_process() {
    let dir = tempfile::tempdir().unwrap();
    let s = start(ServerOpts::new(dir.path()));
    for _ in 0..3 {
        assert_eq!(s.get("/v1/health").status, 200);
    }
    assert_eq!(s.get("/v1/flights/12345").status, 404);
    assert_eq!(s.get("/v1/nothing").status, 404);
    assert_eq!(request(s.addr, "POST", "/v1/plans", &[], b"").status, 401);
    let m = s.get("/metrics");
    assert_eq!(m.status, 200);
    let file = dir.path().join("metrics.txt");
    std::fs::write(&file, m.text()).unwrap();
    let script = r#"
import sys
from prometheus_client.openmetrics.parser import text_string_to_metric_families
for fam in text_string_to_metric_families(open(sys.argv[1]).read()):
    for s in fam.samples:
        labels = ",".join(f"{k}={v}" for k, v in sorted(s.labels.items()))
        print(f"{fam.type} {s.name} {{{labels}}} {s.value}")
"#;
    let out = std::process::Command::new(python()).arg("-c").arg(script).arg(&file).output().unwrap();
    let parsed = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "the OpenMetrics parser refused /metrics:\n{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        m.text()
    );
    let value = |prefix: &str| -> f64 {
        let line = parsed.lines().find(|l| l.starts_with(prefix)).unwrap_or_else(|| panic!("no {prefix}:\n{parsed}"));
        line.rsplit(' ').next().unwrap().parse().unwrap()
    };
    assert_eq!(value("counter rendezvous_http_requests_total {method=GET,route=/v1/health,status=200}"), 3.0);
    assert_eq!(value("counter rendezvous_http_requests_total {method=GET,route=/v1/flights/{id},status=404}"), 1.0);
    assert_eq!(value("counter rendezvous_http_requests_total {method=GET,route=unmatched,status=404}"), 1.0);
    assert_eq!(value("counter rendezvous_http_requests_total {method=POST,route=/v1/plans,status=401}"), 1.0);
    assert_eq!(value("histogram rendezvous_http_request_duration_seconds_count {method=GET,route=/v1/health}"), 3.0);
    assert_eq!(value(&format!("gauge rendezvous_build_info {{version={}}}", env!("CARGO_PKG_VERSION"))), 1.0);
    assert!(value("gauge rendezvous_store_bytes {}") > 0.0);
    assert!(value("gauge process_resident_memory_bytes {}") > 1e6);
    assert!(value("gauge process_open_fds {}") > 3.0);
    assert!(value("counter process_cpu_seconds_total {}") >= 0.0);
    let link = format!("link=udpin:127.0.0.1:{}", s.udp_port.unwrap());
    for name in [
        "garbage_bytes",
        "unknown_messages",
        "oversize_datagrams",
        "identity_conflicts",
        "foreign_frames",
        "reopens",
        "messages_in",
    ] {
        assert_eq!(value(&format!("counter rendezvous_link_{name}_total {{{link}}}")), 0.0, "{name}");
    }
    assert_eq!(value(&format!("counter rendezvous_link_bad_frames_total {{{link},reason=sysid}}")), 0.0);
}

/// Housekeeping: lists page with `before` and a `Link: rel="next"` header, flights filter by
/// status, and a plan or a finished flight is deleted (with the token; a running flight and
/// a flight's plan are refused with why).
#[test]
fn lists_page_and_filter_and_what_is_finished_is_deleted() {
    let dir = tempfile::tempdir().unwrap();
    let s = start(ServerOpts::new(dir.path()));
    let ids: Vec<i64> = (0..3)
        .map(|_| {
            let r = s.post_mission("/v1/plans", &paper());
            assert_eq!(r.status, 201, "{}", r.text());
            r.json()["id"].as_i64().unwrap()
        })
        .collect();
    let first = s.get("/v1/plans?limit=2");
    let page1: Vec<i64> = first.json().as_array().unwrap().iter().map(|p| p["id"].as_i64().unwrap()).collect();
    assert_eq!(page1, vec![ids[2], ids[1]]);
    let next = first.header("link").expect("a full page links the next one").to_string();
    assert_eq!(next, format!("</v1/plans?limit=2&before={}>; rel=\"next\"", ids[1]));
    let second = s.get(&next[1..next.find('>').unwrap()]);
    let page2: Vec<i64> = second.json().as_array().unwrap().iter().map(|p| p["id"].as_i64().unwrap()).collect();
    assert_eq!(page2, vec![ids[0]]);
    assert!(second.header("link").is_none(), "the last page links nothing");

    // A plan's ETag: the same plan again is 304, without a body.
    let path = format!("/v1/plans/{}", ids[1]);
    let one = s.get(&path);
    let etag = one.header("etag").expect("a plan has an ETag").to_string();
    let again = request(s.addr, "GET", &path, &[("If-None-Match", &etag)], b"");
    assert_eq!((again.status, again.body.len()), (304, 0));
    assert_eq!(request(s.addr, "GET", &path, &[("If-None-Match", "\"plan-0\"")], b"").status, 200);

    // Delete a plan: the token is needed, then 204, then it is gone.
    assert_eq!(request(s.addr, "DELETE", &path, &[], b"").status, 401);
    let auth = format!("Bearer {TOKEN}");
    let del = |p: &str| request(s.addr, "DELETE", p, &[("Authorization", &auth)], b"");
    assert_eq!(del(&path).status, 204);
    assert_eq!(s.get(&path).status, 404);
    assert_eq!(del(&path).status, 404);
    assert_eq!(del("/v1/plans/seven").status, 404);

    // A waiting flight: filtered by status, not deleted while it runs, deleted once aborted.
    let r = s.post_mission("/v1/flights?wait=120", &paper());
    assert_eq!(r.status, 202, "{}", r.text());
    let fid = r.json()["id"].as_i64().unwrap();
    assert_eq!(s.get_json("/v1/flights?status=waiting").as_array().unwrap().len(), 1);
    assert!(s.get_json("/v1/flights?status=arrived").as_array().unwrap().is_empty());
    let bad = s.get("/v1/flights?status=landed");
    assert_eq!(bad.status, 400);
    assert!(bad.error().contains("landed") && bad.error().contains("interrupted"), "{}", bad.text());
    let r = del(&format!("/v1/flights/{fid}"));
    assert_eq!(r.status, 409);
    assert!(r.error().contains("abort it"), "{}", r.text());
    assert_eq!(s.post(&format!("/v1/flights/{fid}/abort"), "application/json", b"").status, 200);
    assert_eq!(s.get_json("/v1/flights?status=aborted")[0]["id"].as_i64(), Some(fid));
    assert_eq!(del(&format!("/v1/flights/{fid}")).status, 204);
    assert_eq!(s.get(&format!("/v1/flights/{fid}")).status, 404);
    assert!(s.get_json("/v1/flights").as_array().unwrap().is_empty());
}

/// A client that drops and resumes with `Last-Event-ID` misses no event and gets none twice:
/// the kept ones after its last come first, then the live ones; `?kind=` keeps only those
/// kinds, and a bad kind or id is 400.
#[test]
fn an_event_stream_resumes_after_its_last_event_id_without_loss_or_repeat() {
    let dir = tempfile::tempdir().unwrap();
    let s = start(ServerOpts::new(dir.path()));
    let plan = || {
        let r = s.post_mission("/v1/plans", &paper());
        assert_eq!(r.status, 201, "{}", r.text());
        r.json()["id"].as_i64().unwrap()
    };
    let next = |rx: &mpsc::Receiver<(String, String, String)>| {
        rx.recv_timeout(Duration::from_secs(10)).expect("an event within 10 s")
    };
    let first = subscribe_with(s.addr, "/v1/events?kind=plan", &[]);
    assert_eq!(next(&first).1, "hello");
    let before: Vec<i64> = (0..2).map(|_| plan()).collect();
    let mut last = String::new();
    for want in &before {
        let (id, name, data) = next(&first);
        assert_eq!(name, "plan", "only plans: {data}");
        assert_eq!(serde_json::from_str::<serde_json::Value>(&data).unwrap()["id"].as_i64(), Some(*want));
        assert!(!id.is_empty(), "every event has an id");
        last = id;
    }
    drop(first);
    // Missed while away.
    let missed: Vec<i64> = (0..2).map(|_| plan()).collect();
    let again = subscribe_with(s.addr, "/v1/events?kind=plan", &[("Last-Event-ID", &last)]);
    assert_eq!(next(&again).1, "hello");
    let mut got = Vec::new();
    let mut ids = vec![last.parse::<i64>().unwrap()];
    for _ in 0..2 {
        let (id, name, data) = next(&again);
        assert_eq!(name, "plan");
        got.push(serde_json::from_str::<serde_json::Value>(&data).unwrap()["id"].as_i64().unwrap());
        ids.push(id.parse().unwrap());
    }
    assert_eq!(got, missed, "the missed plans, in order");
    let live = plan();
    let (id, _, data) = next(&again);
    assert_eq!(serde_json::from_str::<serde_json::Value>(&data).unwrap()["id"].as_i64(), Some(live), "then live");
    ids.push(id.parse().unwrap());
    assert!(ids.windows(2).all(|w| w[1] > w[0]), "ids grow, none twice: {ids:?}");
    assert!(again.recv_timeout(Duration::from_millis(300)).is_err(), "nothing more");

    let bad = s.get("/v1/events?kind=weather");
    assert_eq!(bad.status, 400);
    assert!(bad.error().contains("weather") && bad.error().contains("vehicle_seen"), "{}", bad.text());
    let bad = request(s.addr, "GET", "/v1/events", &[("Last-Event-ID", "yesterday")], b"");
    assert_eq!(bad.status, 400, "{}", bad.text());
}

#[test]
fn every_route_with_its_errors() {
    let dir = tempfile::tempdir().unwrap();
    let s = start(ServerOpts::new(dir.path()));
    let events = subscribe(s.addr);
    wait_event(&events, "hello", Duration::from_secs(5), |_| true);

    // Health, page, metrics, OpenAPI.
    let h = s.get_json("/v1/health");
    assert_eq!(h["status"], "ok");
    assert_eq!(h["version"], env!("CARGO_PKG_VERSION"));
    let link = &h["links"][0];
    assert_eq!(link["url"], format!("udpin:127.0.0.1:{}", s.udp_port.unwrap()));
    assert_eq!((link["open"].as_bool(), link["vehicles"].as_u64()), (Some(true), Some(0)));
    let page = s.get("/");
    assert_eq!(page.status, 200);
    assert!(page.header("content-type").unwrap().starts_with("text/html"));
    assert!(page.text().contains("/v1/events") && !page.text().contains("http://"), "no external assets");
    let m = s.get("/metrics");
    assert_eq!(m.status, 200);
    assert!(m.header("content-type").unwrap().starts_with("application/openmetrics-text"), "OpenMetrics");
    assert!(m.text().ends_with("# EOF\n"));
    assert!(m.text().contains("rendezvous_flights{status=\"waiting\"} 0"), "{}", m.text());
    let doc = s.get_json("/v1/openapi.json");
    assert!(doc["openapi"].as_str().unwrap().starts_with("3."));
    let mut listed: Vec<(String, String)> = Vec::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for method in
            item.as_object().unwrap().keys().filter(|k| ["get", "post", "put", "delete"].contains(&k.as_str()))
        {
            listed.push((method.clone(), path.clone()));
        }
    }
    let mut want: Vec<(String, String)> = ROUTES.iter().map(|(m, p)| (m.to_string(), p.to_string())).collect();
    listed.sort();
    want.sort();
    assert_eq!(listed, want, "the OpenAPI document lists every route, and only those");
    for schema in ["FlightView", "UavView", "PlanSummary", "PlanRecord", "ErrorBody", "ServiceEvent", "Health"] {
        assert!(doc["components"]["schemas"][schema].is_object(), "schema {schema} missing");
    }

    // Vehicles (none heard).
    assert_eq!(s.get_json("/v1/vehicles"), serde_json::json!([]));
    let r = s.get("/v1/vehicles/7");
    assert_eq!(r.status, 404);
    assert!(r.error().contains("system id 7"), "{}", r.text());
    assert_eq!(s.get("/v1/vehicles/seven").status, 404);

    // Unknown route, wrong method.
    let r = s.get("/v1/nothing");
    assert_eq!(r.status, 404);
    assert!(r.error().contains("/v1/nothing"));
    let auth = format!("Bearer {TOKEN}");
    let r = request(s.addr, "PUT", "/v1/health", &[("Authorization", &auth)], b"");
    assert_eq!(r.status, 405, "{}", r.text());
    assert!(r.error().contains("PUT"));

    // 401 changes nothing.
    let body = std::fs::read(paper()).unwrap();
    let r = request(s.addr, "POST", "/v1/plans", &[("Content-Type", "application/toml")], &body);
    assert_eq!(r.status, 401);
    assert_eq!(r.header("www-authenticate"), Some("Bearer"));
    assert!(r.error().contains("Authorization: Bearer"));
    let r = request(
        s.addr,
        "POST",
        "/v1/plans",
        &[("Authorization", "Bearer wrong"), ("Content-Type", "application/toml")],
        &body,
    );
    assert_eq!(r.status, 401);
    let r = request(s.addr, "POST", "/v1/flights", &[("Content-Type", "application/toml")], &body);
    assert_eq!(r.status, 401);
    assert_eq!(s.get_json("/v1/plans"), serde_json::json!([]), "a refused request stores nothing");
    assert_eq!(s.get_json("/v1/flights"), serde_json::json!([]));

    // 400: a bad mission file, every problem with field and line, as the CLI says them.
    let text = String::from_utf8(body.clone()).unwrap();
    let bad = text.replacen("radius = ", "radius = -", 1).replacen("sysid = 2", "sysid = 300", 1);
    let r = s.post("/v1/plans", "application/toml", bad.as_bytes());
    assert_eq!(r.status, 400, "{}", r.text());
    let err = r.error();
    let radius_line = bad.lines().position(|l| l.contains("radius = -")).unwrap() + 1;
    let sysid_line = bad.lines().position(|l| l.contains("sysid = 300")).unwrap() + 1;
    assert!(err.contains(&format!("body:{radius_line}:")) && err.contains("`obstacle[0].radius`"), "{err}");
    assert!(err.contains(&format!("body:{sysid_line}:")) && err.contains("`uav[1].sysid`"), "{err}");
    let problems = r.json()["problems"].as_array().unwrap().clone();
    assert_eq!(problems.len(), 2, "{problems:?}");
    assert_eq!(problems[0]["line"].as_u64(), Some(radius_line as u64));
    let r = s.post("/v1/plans", "application/toml", b"name = \"x\"\nspeed = 3\n");
    assert_eq!(r.status, 400);
    assert!(r.error().contains("body:") && r.error().contains("speed"), "{}", r.text());
    let r = s.post("/v1/plans?k=0", "application/toml", &body);
    assert_eq!(r.status, 400);
    assert!(r.error().contains("k must be within"), "{}", r.text());
    let r = s.post("/v1/plans?live=maybe", "application/toml", &body);
    assert_eq!(r.status, 400, "{}", r.text());
    let r = s.post("/v1/flights", "application/toml", bad.as_bytes());
    assert_eq!(r.status, 400);
    assert!(r.error().contains("`obstacle[0].radius`"));

    // 413, 415, 422.
    let big = vec![b'#'; (1 << 20) + 1];
    let r = s.post("/v1/plans", "application/toml", &big);
    assert_eq!(r.status, 413, "{}", r.text());
    assert!(r.error().contains("1 MiB"));
    let r = s.post("/v1/flights", "application/toml", &big);
    assert_eq!(r.status, 413);
    let r = s.post("/v1/plans", "application/json", &body);
    assert_eq!(r.status, 415);
    assert!(r.error().contains("application/toml"));
    let r = s.post("/v1/plans?live=true", "application/toml", &body);
    assert_eq!(r.status, 422, "{}", r.text());
    assert!(r.error().contains("uav1 (sysid 1): not heard"), "{}", r.text());

    // A plan: 201, the plan JSON of `rendezvous plan --json`, listed, exported.
    let r = s.post_mission("/v1/plans", &paper());
    assert_eq!(r.status, 201, "{}", r.text());
    let created = r.json();
    let id = created["id"].as_i64().unwrap();
    assert_eq!(created["status"], "planned");
    assert_eq!(r.header("location"), Some(format!("/v1/plans/{id}").as_str()));
    wait_event(&events, "plan", Duration::from_secs(5), |v| v["id"].as_i64() == Some(id));
    let cli_json = dir.path().join("cli-plan.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"))
        .arg("plan")
        .arg(paper())
        .arg("--json")
        .arg(&cli_json)
        .output()
        .unwrap();
    assert!(out.status.success());
    let mut cli: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&cli_json).unwrap()).unwrap();
    let mut api = created["plan"].clone();
    cli.as_object_mut().unwrap().remove("timings_ms");
    api.as_object_mut().unwrap().remove("timings_ms");
    // Same structure, same values; floats within 1e-9 relative: planning in another thread
    // of another process differs in the last bits (see same_json).
    same_json(&api, &cli, "plan");
    let second = s.post_mission("/v1/plans", &paper()).json()["id"].as_i64().unwrap();
    let list = s.get_json("/v1/plans");
    assert_eq!(list.as_array().unwrap().iter().map(|p| p["id"].as_i64().unwrap()).collect::<Vec<_>>(), [second, id]);
    assert_eq!(list[0]["uavs"], serde_json::json!(["uav1", "uav2", "uav3"]));
    assert_eq!(s.get_json("/v1/plans?limit=1").as_array().unwrap().len(), 1);
    assert_eq!(s.get("/v1/plans?limit=0").status, 400);
    assert_eq!(s.get("/v1/plans?limit=lots").status, 400);
    let one = s.get_json(&format!("/v1/plans/{id}"));
    assert_eq!(one["plan"]["mission"], "paper-3uav");
    assert_eq!(one["source"], "file");
    assert_eq!(s.get("/v1/plans/999").status, 404);
    assert_eq!(s.get("/v1/plans/abc").status, 404);

    // Exports: the same files as `rendezvous export`, with their content types.
    let plan_file = dir.path().join("api-plan.json");
    std::fs::write(&plan_file, serde_json::to_string(&one["plan"]).unwrap()).unwrap();
    for (format, vehicle, content_type) in [
        ("qgc", Some("uav2"), "application/json"),
        ("wpl", Some("uav1"), "text/plain"),
        ("geojson", None, "application/geo+json"),
        ("svg", None, "image/svg+xml"),
    ] {
        let q = match vehicle {
            Some(v) => format!("/v1/plans/{id}/export?format={format}&vehicle={v}"),
            None => format!("/v1/plans/{id}/export?format={format}"),
        };
        let r = s.get(&q);
        assert_eq!(r.status, 200, "{q}: {}", r.text());
        assert!(r.header("content-type").unwrap().starts_with(content_type), "{q}: {:?}", r.headers);
        let out_file = dir.path().join(format!("cli.{format}"));
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"));
        cmd.arg("export").arg(&plan_file).args(["--format", format]).arg("--out").arg(&out_file);
        if let Some(v) = vehicle {
            cmd.args(["--vehicle", v]);
        }
        assert!(cmd.output().unwrap().status.success());
        assert_eq!(r.text(), std::fs::read_to_string(&out_file).unwrap(), "{q}: the same file as `rendezvous export`");
    }
    let r = s.get(&format!("/v1/plans/{id}/export?format=qgc"));
    assert_eq!(r.status, 400);
    assert!(r.error().contains("uav1, uav2, uav3"), "{}", r.text());
    assert_eq!(s.get(&format!("/v1/plans/{id}/export?format=kml")).status, 400);
    assert_eq!(s.get(&format!("/v1/plans/{id}/export")).status, 400);
    assert_eq!(s.get(&format!("/v1/plans/{id}/export?format=qgc&vehicle=uav9")).status, 404);
    assert_eq!(s.get("/v1/plans/999/export?format=svg").status, 404);

    // Flights: 202 waiting (no aircraft here), 409 for the same aircraft, abort.
    let r = s.post_mission("/v1/flights?wait=120", &paper());
    assert_eq!(r.status, 202, "{}", r.text());
    let f = r.json();
    let fid = f["id"].as_i64().unwrap();
    assert_eq!(f["status"], "waiting");
    assert_eq!(r.header("location"), Some(format!("/v1/flights/{fid}").as_str()));
    wait_event(&events, "flight", Duration::from_secs(5), |v| {
        v["id"].as_i64() == Some(fid) && v["status"] == "waiting"
    });
    let view = s.get_json(&format!("/v1/flights/{fid}"));
    assert_eq!(view["status"], "waiting");
    assert_eq!(view["uavs"].as_array().unwrap().len(), 3);
    for key in ["id", "status", "plan_id", "planned_arrival_s", "spread_s", "error", "uavs"] {
        assert!(view.get(key).is_some(), "flight view has {key}: {view}");
    }
    for key in
        ["id", "sysid", "status", "item", "items", "distance_to_target_m", "predicted_arrival_s", "arrival_s", "upload"]
    {
        assert!(view["uavs"][0].get(key).is_some(), "uav view has {key}: {view}");
    }
    let r = s.post_mission("/v1/flights", &paper());
    assert_eq!(r.status, 409, "{}", r.text());
    assert!(r.error().contains(&format!("uav1 (sysid 1) is in flight {fid}")), "{}", r.text());
    assert_eq!(s.get_json("/v1/flights").as_array().unwrap().len(), 1, "a refused flight is not stored");
    assert_eq!(s.get("/v1/flights/999").status, 404);
    assert_eq!(s.get("/v1/flights/999/events").status, 404);
    let ev = s.get_json(&format!("/v1/flights/{fid}/events"));
    assert_eq!(ev[0]["kind"], "status");
    assert_eq!(ev[0]["message"], "waiting");
    let r = request(s.addr, "POST", &format!("/v1/flights/{fid}/abort"), &[], b"");
    assert_eq!(r.status, 401);
    assert_eq!(s.get_json(&format!("/v1/flights/{fid}"))["status"], "waiting", "a refused abort changes nothing");
    let m = s.get("/metrics").text();
    assert!(m.contains("rendezvous_flights{status=\"waiting\"} 1"), "{m}");
    let r = s.post(&format!("/v1/flights/{fid}/abort"), "application/json", b"");
    assert_eq!(r.status, 200, "{}", r.text());
    let aborted = r.json();
    assert_eq!(aborted["status"], "aborted");
    // Never heard: nothing to command, and the answer says so per UAV.
    assert!(aborted["error"].as_str().unwrap().contains("uav1: never heard"), "{aborted}");
    assert_eq!(aborted["uavs"][0]["status"], "abort_failed");
    wait_event(&events, "flight", Duration::from_secs(5), |v| {
        v["id"].as_i64() == Some(fid) && v["status"] == "aborted"
    });
    assert_eq!(s.post(&format!("/v1/flights/{fid}/abort"), "application/json", b"").status, 409);
    assert_eq!(s.post("/v1/flights/999/abort", "application/json", b"").status, 404);
    // The aircraft are free again.
    let r = s.post_mission("/v1/flights?wait=120", &paper());
    assert_eq!(r.status, 202, "{}", r.text());
    let list = s.get_json("/v1/flights");
    assert_eq!(list[0]["status"], "waiting");
    assert_eq!(list[1]["status"], "aborted");
    assert_eq!(s.get_json("/v1/flights?limit=1").as_array().unwrap().len(), 1);
    let kinds: Vec<String> = s
        .get_json(&format!("/v1/flights/{fid}/events"))
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["kind"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(kinds.last().map(String::as_str), Some("abort"), "{kinds:?}");
}

#[test]
fn reads_need_the_token_when_configured() {
    let dir = tempfile::tempdir().unwrap();
    let s = start(ServerOpts { config: "read_requires_token = true", link: false, ..ServerOpts::new(dir.path()) });
    assert_eq!(s.get("/v1/plans").status, 401);
    assert_eq!(s.get("/v1/flights/1").status, 401);
    assert_eq!(s.get("/metrics").status, 401);
    assert_eq!(s.get("/v1/health").status, 200, "health stays open");
    assert_eq!(s.get("/").status, 200, "the page stays open (it asks for the token)");
    let auth = format!("Bearer {TOKEN}");
    let r = request(s.addr, "GET", "/v1/plans", &[("Authorization", &auth)], b"");
    assert_eq!(r.status, 200);
}

fn serve_output(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_rendezvous"));
    cmd.arg("serve").args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().unwrap()
}

#[test]
fn bad_configuration_exits_2_naming_file_line_column_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(&cfg, "[http]\nbind = \"127.0.0.1:0\"\ncolour = \"red\"\n").unwrap();
    let out = serve_output(&["--config", cfg.to_str().unwrap()], &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&format!("{}:3:1: ", cfg.display())) && err.contains("colour"), "{err}");

    std::fs::write(&cfg, "[http]\nbind = \"here\"\n[flight]\non_abort = \"land\"\n").unwrap();
    let out = serve_output(&["--config", cfg.to_str().unwrap()], &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(":2:1: `http.bind`: `here` is not ADDRESS:PORT"), "{err}");
    assert!(err.contains(":4:1: `flight.on_abort`: must be \"rtl\" or \"loiter\""), "{err}");

    // The token is required; flags and variables override the file.
    std::fs::write(&cfg, "[http]\nbind = \"127.0.0.1:0\"\ntoken_file = \"nope\"\n").unwrap();
    let out = serve_output(&["--config", cfg.to_str().unwrap()], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read the bearer token"));
    let out = serve_output(&["--config", cfg.to_str().unwrap(), "--link", "pigeon:coop"], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--link pigeon:coop"));
    let out = serve_output(&["--config", cfg.to_str().unwrap()], &[("RENDEZVOUS_ON_ABORT", "land")]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let out = serve_output(&["--config", dir.path().join("missing.toml").to_str().unwrap()], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read"));
}

/// `serve --check-config` (what `deploy/install.sh` runs before systemd starts the service):
/// 0 with a summary for a configuration the service would start with, binding nothing (its
/// port may be taken) and creating no store; 2 naming what is wrong, as `serve` would.
#[test]
fn check_config_says_what_the_service_would_start_with_and_touches_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    std::fs::write(dir.path().join("token"), TOKEN).unwrap();
    let store = dir.path().join("store.db");
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        format!(
            "[http]\nbind = \"127.0.0.1:{port}\"\ntoken_file = \"token\"\n[store]\npath = \"{}\"\n[[link]]\nurl = \"udpin:127.0.0.1:0\"\n",
            store.display()
        ),
    )
    .unwrap();
    let out = serve_output(&["--config", cfg.to_str().unwrap(), "--check-config"], &[]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{said}{}", String::from_utf8_lossy(&out.stderr));
    assert!(said.contains(": OK") && said.contains(&format!("127.0.0.1:{port}")), "{said}");
    assert!(said.contains("links: 1") && said.contains("udpin:127.0.0.1:0"), "{said}");
    assert!(said.contains(&format!("({} characters)", TOKEN.len())), "{said}");
    assert!(!store.exists(), "a check creates no store");

    // Bad input: exit 2 naming the field, or the token file.
    std::fs::write(&cfg, "[http]\nbind = \"here\"\n").unwrap();
    let out = serve_output(&["--config", cfg.to_str().unwrap(), "--check-config"], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains(":2:1: `http.bind`"), "{:?}", out);
    std::fs::write(&cfg, "[http]\nbind = \"127.0.0.1:0\"\ntoken_file = \"nope\"\n").unwrap();
    let out = serve_output(&["--config", cfg.to_str().unwrap(), "--check-config"], &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot read the bearer token"), "{:?}", out);
}

#[test]
fn environment_overrides_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let other = dir.path().join("elsewhere.db");
    let s = start(ServerOpts {
        link: false,
        env: vec![("RENDEZVOUS_STORE", other.display().to_string()), ("RENDEZVOUS_LINKS", "udpin:127.0.0.1:0".into())],
        ..ServerOpts::new(dir.path())
    });
    assert!(other.exists(), "the store is where RENDEZVOUS_STORE says");
    assert!(s.get_json("/v1/health")["links"][0]["url"].as_str().unwrap().starts_with("udpin:127.0.0.1:"));
}

#[test]
fn signals_stop_it_cleanly_and_systemd_hears_ready_watchdog_and_stopping() {
    let dir = tempfile::tempdir().unwrap();
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut s = start(ServerOpts {
        env: vec![("NOTIFY_SOCKET", sock_path.display().to_string()), ("WATCHDOG_USEC", "200000".into())],
        ..ServerOpts::new(dir.path())
    });
    let mut buf = [0u8; 256];
    let recv = |buf: &mut [u8]| {
        let n = sock.recv(buf).expect("a notification");
        String::from_utf8_lossy(&buf[..n]).into_owned()
    };
    let first = recv(&mut buf);
    assert!(first.starts_with("READY=1"), "{first}");
    assert!(first.contains(&s.addr.to_string()), "{first}");
    // The HTTP side is up when READY arrives.
    assert_eq!(s.get("/v1/health").status, 200);
    let mut watchdogs = 0;
    while watchdogs < 2 {
        let m = recv(&mut buf);
        assert_eq!(m, "WATCHDOG=1");
        watchdogs += 1;
    }
    // A flight waiting for its aircraft: SIGTERM marks it interrupted, then exits 0.
    let fid = s.post_mission("/v1/flights?wait=120", &mission("paper-3uav.toml")).json()["id"].as_i64().unwrap();
    s.signal("-TERM");
    let status = s.wait_exit(Duration::from_secs(15));
    assert_eq!(status.code(), Some(0), "{}", s.log());
    let mut stopping = false;
    while let Ok(n) = sock.recv(&mut buf) {
        if &buf[..n] == b"STOPPING=1" {
            stopping = true;
            break;
        }
    }
    assert!(stopping, "STOPPING=1 after SIGTERM");
    let log = s.wait_log("stopped", Duration::from_secs(5)).unwrap_or_else(|log| panic!("not stopped:\n{log}"));
    assert!(log.contains("SIGTERM received"), "{log}");
    assert!(!log.contains("\x1b["), "no colour codes without a terminal");

    // Restarted: the flight is interrupted; SIGINT stops it too.
    let mut s = start(ServerOpts::new(dir.path()));
    let f = s.get_json(&format!("/v1/flights/{fid}"));
    assert_eq!(f["status"], "interrupted", "{f}");
    assert!(f["error"].as_str().unwrap().contains("waiting"));
    s.signal("-INT");
    assert_eq!(s.wait_exit(Duration::from_secs(15)).code(), Some(0));
}

#[test]
fn plans_and_flights_survive_a_restart_and_a_kill() {
    let dir = tempfile::tempdir().unwrap();
    let paper = mission("paper-3uav.toml");
    let mut s = start(ServerOpts::new(dir.path()));
    let plan = s.post_mission("/v1/plans", &paper).json();
    let pid = plan["id"].as_i64().unwrap();
    let fid = s.post_mission("/v1/flights?wait=120", &paper).json()["id"].as_i64().unwrap();
    let aborted = s.post(&format!("/v1/flights/{fid}/abort"), "application/json", b"").json();
    s.signal("-TERM");
    assert_eq!(s.wait_exit(Duration::from_secs(15)).code(), Some(0));

    let mut s = start(ServerOpts::new(dir.path()));
    assert_eq!(s.get_json(&format!("/v1/plans/{pid}"))["plan"], plan["plan"], "the plan is there, unchanged");
    assert_eq!(s.get_json(&format!("/v1/flights/{fid}")), aborted, "the finished flight is there, unchanged");
    let running = s.post_mission("/v1/flights?wait=120", &paper).json()["id"].as_i64().unwrap();
    assert_eq!(s.get_json(&format!("/v1/flights/{running}"))["status"], "waiting");
    s.signal("-KILL");
    s.wait_exit(Duration::from_secs(5));

    let s = start(ServerOpts::new(dir.path()));
    let f = s.get_json(&format!("/v1/flights/{running}"));
    assert_eq!(f["status"], "interrupted", "{f}");
    let said = format!("flight {running} was running when the service stopped");
    s.wait_log(&said, Duration::from_secs(5)).unwrap_or_else(|log| panic!("no `{said}` in the log:\n{log}"));
    assert_eq!(s.get_json(&format!("/v1/flights/{fid}")), aborted);
    assert_eq!(s.get_json(&format!("/v1/plans/{pid}"))["plan"], plan["plan"]);
    let kinds: Vec<String> = s
        .get_json(&format!("/v1/flights/{running}/events"))
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["message"].as_str().unwrap().to_string())
        .collect();
    assert!(kinds.last().unwrap().contains("stopped while the flight was waiting"), "{kinds:?}");
    // And it takes new work: the aircraft of the interrupted flight are free.
    assert_eq!(s.post_mission("/v1/flights?wait=120", &paper).status, 202);
}
