//! The HTTP API in-process: the router of `api::app` over a real [`Service`] (store in a
//! temporary directory, one `udpin` link on port 0), driven request by request with
//! tower's `oneshot`, no socket for HTTP. The black-box tests of the same routes through a
//! real `rendezvous serve` are in `service_api.rs`; these are their fast companions, and
//! they show that the service and its API can be built and tested apart from the process.

use axum::body::{Body, to_bytes};
use axum::http::{Method, Request, StatusCode, header};
use rendezvous::service::{Config, Overrides, Service};
use std::path::Path;
use std::sync::Arc;
use tower::ServiceExt;

const TOKEN: &str = "in-process-token-0123";

async fn service(dir: &Path) -> Arc<Service> {
    std::fs::write(dir.join("token"), format!("{TOKEN}\n")).unwrap();
    let text = "[http]\nbind = \"127.0.0.1:0\"\ntoken_file = \"token\"\n\n[[link]]\nurl = \"udpin:127.0.0.1:0\"\n\n[store]\npath = \"store.db\"\n";
    let config = Config::parse(text, "config.toml", dir, &Overrides::default()).unwrap();
    Service::open(config).await.unwrap().0
}

struct Answer {
    status: StatusCode,
    content_type: String,
    body: Vec<u8>,
}

impl Answer {
    fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&self.body)))
    }
}

async fn call(svc: &Arc<Service>, method: Method, uri: &str, token: bool, body: &str) -> Answer {
    let mut req = Request::builder().method(method).uri(uri);
    if token {
        req = req.header(header::AUTHORIZATION, format!("Bearer {TOKEN}"));
    }
    if !body.is_empty() {
        req = req.header(header::CONTENT_TYPE, "application/toml");
    }
    let resp =
        rendezvous::api::app(svc.clone()).oneshot(req.body(Body::from(body.to_string())).unwrap()).await.unwrap();
    let status = resp.status();
    let content_type =
        resp.headers().get(header::CONTENT_TYPE).map(|v| v.to_str().unwrap().to_string()).unwrap_or_default();
    let body = to_bytes(resp.into_body(), 64 << 20).await.unwrap().to_vec();
    Answer { status, content_type, body }
}

fn paper() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("missions/paper-3uav.toml")).unwrap()
}

#[tokio::test]
async fn health_openapi_and_the_errors_of_every_kind() {
    let dir = tempfile::tempdir().unwrap();
    let svc = service(dir.path()).await;
    let h = call(&svc, Method::GET, "/v1/health", false, "").await;
    assert_eq!(h.status, StatusCode::OK);
    assert_eq!(h.json()["status"], "ok");
    assert!(h.json()["links"][0]["url"].as_str().unwrap().starts_with("udpin:127.0.0.1:"));
    let doc = call(&svc, Method::GET, "/v1/openapi.json", false, "").await;
    assert_eq!(doc.status, StatusCode::OK);
    assert!(doc.json()["paths"]["/v1/plans"]["post"].is_object());

    // 401 before any handler runs, 404 and 405 as JSON, 400 naming line and field.
    let no_token = call(&svc, Method::POST, "/v1/plans", false, &paper()).await;
    assert_eq!(no_token.status, StatusCode::UNAUTHORIZED);
    assert!(no_token.json()["error"].as_str().unwrap().contains("bearer token"));
    let missing = call(&svc, Method::GET, "/v1/nowhere", false, "").await;
    assert_eq!((missing.status, missing.content_type.as_str()), (StatusCode::NOT_FOUND, "application/json"));
    let wrong = call(&svc, Method::DELETE, "/v1/health", true, "").await;
    assert_eq!(wrong.status, StatusCode::METHOD_NOT_ALLOWED);
    let bad = call(&svc, Method::POST, "/v1/plans", true, &paper().replace("radius = 28.1", "radius = -28.1")).await;
    assert_eq!(bad.status, StatusCode::BAD_REQUEST);
    let problem = &bad.json()["problems"][0];
    assert_eq!(problem["field"], "obstacle[0].radius");
    assert!(problem["line"].as_u64().unwrap() > 0);
    let k = call(&svc, Method::POST, "/v1/plans?k=0", true, &paper()).await;
    assert_eq!(k.status, StatusCode::BAD_REQUEST);
    assert_eq!(k.json()["error"], "k must be within 1..=100, got 0");
    svc.close().await;
}

#[tokio::test]
async fn a_plan_is_made_stored_and_served_as_the_cli_writes_it() {
    let dir = tempfile::tempdir().unwrap();
    let svc = service(dir.path()).await;
    let made = call(&svc, Method::POST, "/v1/plans", true, &paper()).await;
    assert_eq!(made.status, StatusCode::CREATED, "{}", String::from_utf8_lossy(&made.body));
    let record = made.json();
    let id = record["id"].as_i64().unwrap();
    let plan = &record["plan"];
    assert_eq!(plan["mission"], "paper-3uav");
    assert_eq!(plan["uavs"].as_array().unwrap().len(), 3);
    // The same document as `rendezvous plan --json`, built by the same function.
    let scenario = rendezvous::scenario::Scenario::parse(&paper(), "paper").unwrap();
    let doc = rendezvous::plandoc::plan_scenario(&scenario, scenario.k).unwrap().doc;
    assert_eq!(plan["arrival_time_s"].as_f64(), doc.arrival_time_s);
    assert_eq!(plan["uavs"][0]["mission_items"].as_array().unwrap().len(), doc.uavs[0].mission_items.len());

    let one = call(&svc, Method::GET, &format!("/v1/plans/{id}"), false, "").await;
    assert_eq!(one.status, StatusCode::OK);
    assert_eq!(one.json()["plan"], *plan);
    let list = call(&svc, Method::GET, "/v1/plans", false, "").await;
    assert_eq!(list.json()[0]["id"], id);
    let wpl = call(&svc, Method::GET, &format!("/v1/plans/{id}/export?format=wpl&vehicle=uav1"), false, "").await;
    assert_eq!(wpl.status, StatusCode::OK);
    assert!(String::from_utf8_lossy(&wpl.body).starts_with("QGC WPL 110"));
    let none = call(&svc, Method::GET, "/v1/plans/999", false, "").await;
    assert_eq!(none.status, StatusCode::NOT_FOUND);
    svc.close().await;
}
