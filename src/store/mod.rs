//! The service's store: one SQLite file holding plans, flights, their events and arrival
//! reports.
//!
//! Every write is one transaction, so after a SIGKILL at any moment the file holds either
//! all of a change or none of it (WAL journal, `synchronous = FULL`: a committed change is
//! on disk before the call returns). The schema is versioned with `PRAGMA user_version` and
//! migrated forward on open; a file written by a newer binary is refused rather than
//! misread. On open, a flight that was running when the last process stopped is marked
//! [`FlightStatus::Interrupted`], never left looking alive.
//!
//! Calls are synchronous and short (single rows by primary key, small transactions): the
//! daemon makes them from async handlers directly, under one mutex, which is simpler than
//! a thread hop and well under a millisecond.
//!
//! May import: nothing of the crate (`rusqlite`, `serde`).

pub mod model;

pub use model::{FlightEvent, FlightStatus, FlightView, PlanSummary, UavStatus, UavView, UploadView, unix_now};
use rusqlite::{Connection, OptionalExtension, params};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

/// Service events kept for clients that resume a stream (`Last-Event-ID`).
pub const SERVICE_EVENT_WINDOW: i64 = 10_000;

/// Schema migrations, in order; `user_version` is how many have been applied.
const MIGRATIONS: &[&str] = &[
    r#"
CREATE TABLE plans (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    created_unix_s REAL NOT NULL,
    mission TEXT NOT NULL,
    source TEXT NOT NULL CHECK (source IN ('file', 'live', 'flight')),
    flight_id INTEGER REFERENCES flights(id),
    arrival_time_s REAL,
    uavs TEXT NOT NULL,
    plan_json TEXT NOT NULL,
    mission_toml TEXT NOT NULL
);
CREATE TABLE flights (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    created_unix_s REAL NOT NULL,
    updated_unix_s REAL NOT NULL,
    status TEXT NOT NULL,
    mission TEXT NOT NULL,
    mission_toml TEXT NOT NULL,
    view_json TEXT NOT NULL,
    report_json TEXT
);
CREATE INDEX flights_by_status ON flights(status);
CREATE TABLE flight_events (
    flight_id INTEGER NOT NULL REFERENCES flights(id),
    seq INTEGER NOT NULL,
    at_unix_s REAL NOT NULL,
    kind TEXT NOT NULL,
    message TEXT NOT NULL,
    PRIMARY KEY (flight_id, seq)
);
CREATE TABLE arrivals (
    flight_id INTEGER NOT NULL REFERENCES flights(id),
    uav TEXT NOT NULL,
    sysid INTEGER NOT NULL,
    arrival_s REAL,
    planned_arrival_s REAL,
    upload_json TEXT,
    PRIMARY KEY (flight_id, uav)
);
"#,
    r#"
CREATE TABLE service_events (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    at_unix_s REAL NOT NULL,
    kind TEXT NOT NULL,
    json TEXT NOT NULL
);
"#,
];

/// What a delete did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Deleted {
    Done,
    NotFound,
    /// Not deleted, and why (a running flight, a flight's plan).
    Refused(String),
}

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("store {path}: {source}")]
    Open { path: PathBuf, source: rusqlite::Error },
    #[error("store {path}: cannot create its directory: {source}")]
    Dir { path: PathBuf, source: std::io::Error },
    #[error("store {path}: schema version {found} is newer than this binary's ({known}); use a newer rendezvous")]
    TooNew { path: PathBuf, found: i64, known: i64 },
    #[error("store: {0}")]
    Sql(#[from] rusqlite::Error),
    #[error("store: stored JSON does not read back: {0}")]
    Json(#[from] serde_json::Error),
}

/// A plan to store.
#[derive(Debug, Clone)]
pub struct NewPlan<'a> {
    pub mission: &'a str,
    pub source: &'a str,
    pub flight_id: Option<i64>,
    pub arrival_time_s: Option<f64>,
    pub uavs: Vec<String>,
    pub plan_json: &'a str,
    pub mission_toml: &'a str,
}

/// A stored plan with its JSON.
#[derive(Debug, Clone)]
pub struct StoredPlan {
    pub summary: PlanSummary,
    pub plan_json: String,
}

/// An event to append to a flight.
#[derive(Debug, Clone)]
pub struct NewEvent {
    pub kind: &'static str,
    pub message: String,
}

impl NewEvent {
    pub fn new(kind: &'static str, message: impl Into<String>) -> NewEvent {
        NewEvent { kind, message: message.into() }
    }
}

pub struct Store {
    conn: Mutex<Connection>,
    path: PathBuf,
}

impl std::fmt::Debug for Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Store").field("path", &self.path).finish()
    }
}

impl Store {
    /// Bytes the store at `path` takes on disk: its file and SQLite's write-ahead log and
    /// shared-memory files beside it; `None` when the file cannot be read.
    pub fn size_on_disk(path: &Path) -> Option<u64> {
        let main = std::fs::metadata(path).ok()?.len();
        let beside = ["-wal", "-shm"].iter().filter_map(|suffix| {
            let mut p = path.as_os_str().to_owned();
            p.push(suffix);
            std::fs::metadata(std::path::PathBuf::from(p)).ok().map(|m| m.len())
        });
        Some(main + beside.sum::<u64>())
    }

    /// Open (creating it and its directory if needed) and migrate the store, then mark
    /// every flight that was still running as interrupted. Returns the store and the ids
    /// of the flights it marked.
    pub fn open(path: &Path) -> Result<(Store, Vec<i64>), StoreError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| StoreError::Dir { path: path.to_path_buf(), source })?;
        }
        let open_err = |source| StoreError::Open { path: path.to_path_buf(), source };
        let mut conn = Connection::open(path).map_err(open_err)?;
        conn.busy_timeout(std::time::Duration::from_secs(5)).map_err(open_err)?;
        conn.pragma_update(None, "journal_mode", "WAL").map_err(open_err)?;
        conn.pragma_update(None, "synchronous", "FULL").map_err(open_err)?;
        conn.pragma_update(None, "foreign_keys", "ON").map_err(open_err)?;
        migrate(&mut conn, path)?;
        let store = Store { conn: Mutex::new(conn), path: path.to_path_buf() };
        let interrupted = store.mark_interrupted()?;
        Ok((store, interrupted))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn conn(&self) -> MutexGuard<'_, Connection> {
        // A panic while holding the lock leaves no half transaction (it rolls back on
        // drop), so the connection is still good.
        self.conn.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Cheap liveness check for the watchdog: the file answers a query.
    pub fn ping(&self) -> Result<(), StoreError> {
        self.conn().query_row("SELECT count(*) FROM flights", [], |_| Ok(()))?;
        Ok(())
    }

    fn mark_interrupted(&self) -> Result<Vec<i64>, StoreError> {
        let mut conn = self.conn();
        let tx = conn.transaction()?;
        let running: Vec<(i64, String)> = {
            let mut q = tx.prepare(
                "SELECT id, view_json FROM flights WHERE status NOT IN ('arrived', 'failed', 'aborted', 'interrupted')",
            )?;
            q.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect::<Result<_, _>>()?
        };
        let now = unix_now();
        let mut ids = Vec::new();
        for (id, json) in running {
            let mut view: FlightView = serde_json::from_str(&json)?;
            view.interrupt(now);
            write_view(&tx, &view)?;
            append_events(&tx, id, now, &[NewEvent::new("status", view.error.clone().unwrap_or_default())])?;
            ids.push(id);
        }
        tx.commit()?;
        Ok(ids)
    }

    pub fn insert_plan(&self, p: &NewPlan<'_>) -> Result<PlanSummary, StoreError> {
        let conn = self.conn();
        let now = unix_now();
        conn.execute(
            "INSERT INTO plans (created_unix_s, mission, source, flight_id, arrival_time_s, uavs, plan_json, mission_toml)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
            params![
                now,
                p.mission,
                p.source,
                p.flight_id,
                p.arrival_time_s,
                serde_json::to_string(&p.uavs)?,
                p.plan_json,
                p.mission_toml
            ],
        )?;
        Ok(PlanSummary {
            id: conn.last_insert_rowid(),
            status: "planned".into(),
            mission: p.mission.to_string(),
            source: p.source.to_string(),
            flight_id: p.flight_id,
            arrival_time_s: p.arrival_time_s,
            uavs: p.uavs.clone(),
            created_unix_s: now,
        })
    }

    pub fn plan(&self, id: i64) -> Result<Option<StoredPlan>, StoreError> {
        let conn = self.conn();
        let row = conn
            .query_row(
                "SELECT id, created_unix_s, mission, source, flight_id, arrival_time_s, uavs, plan_json
                 FROM plans WHERE id = ?1",
                [id],
                |r| Ok((plan_summary(r)?, r.get::<_, String>(7)?)),
            )
            .optional()?;
        match row {
            Some((summary, plan_json)) => Ok(Some(StoredPlan { summary: summary?, plan_json })),
            None => Ok(None),
        }
    }

    /// Newest first.
    pub fn plans(&self, limit: usize) -> Result<Vec<PlanSummary>, StoreError> {
        self.plans_before(limit, None)
    }

    /// Newest first, only those with an id below `before` (the next page after the one
    /// whose last id it is).
    pub fn plans_before(&self, limit: usize, before: Option<i64>) -> Result<Vec<PlanSummary>, StoreError> {
        let conn = self.conn();
        let mut q = conn.prepare(
            "SELECT id, created_unix_s, mission, source, flight_id, arrival_time_s, uavs
             FROM plans WHERE (?2 IS NULL OR id < ?2) ORDER BY id DESC LIMIT ?1",
        )?;
        let rows = q.query_map(params![limit as i64, before], plan_summary)?.collect::<Result<Vec<_>, _>>()?;
        rows.into_iter().map(|r| r.map_err(StoreError::from)).collect()
    }

    /// Delete what is older than `before_unix_s`: finished flights (with their events,
    /// arrival reports and plans) and plans of no flight. Running flights stay, whatever
    /// their age. Returns how many plans and flights went.
    pub fn prune(&self, before_unix_s: f64) -> Result<(usize, usize), StoreError> {
        let mut conn = self.conn();
        let tx = conn.transaction()?;
        let finished: Vec<&str> = FlightStatus::ALL.iter().filter(|s| s.is_final()).map(|s| s.as_str()).collect();
        let list = finished.iter().map(|s| format!("'{s}'")).collect::<Vec<_>>().join(",");
        let old = format!("SELECT id FROM flights WHERE created_unix_s < ?1 AND status IN ({list})");
        for table in ["flight_events", "arrivals"] {
            tx.execute(&format!("DELETE FROM {table} WHERE flight_id IN ({old})"), [before_unix_s])?;
        }
        let mut plans = tx.execute(&format!("DELETE FROM plans WHERE flight_id IN ({old})"), [before_unix_s])?;
        let flights = tx.execute(&format!("DELETE FROM flights WHERE id IN ({old})"), [before_unix_s])?;
        plans += tx.execute("DELETE FROM plans WHERE flight_id IS NULL AND created_unix_s < ?1", [before_unix_s])?;
        tx.commit()?;
        Ok((plans, flights))
    }

    /// Delete plan `id`, unless it is a flight's (then the flight is deleted with it).
    pub fn delete_plan(&self, id: i64) -> Result<Deleted, StoreError> {
        let conn = self.conn();
        let owner: Option<Option<i64>> =
            conn.query_row("SELECT flight_id FROM plans WHERE id = ?1", [id], |r| r.get(0)).optional()?;
        match owner {
            None => Ok(Deleted::NotFound),
            Some(Some(flight)) => Ok(Deleted::Refused(format!(
                "plan {id} is flight {flight}'s: delete the flight (DELETE /v1/flights/{flight}) to delete it"
            ))),
            Some(None) => {
                conn.execute("DELETE FROM plans WHERE id = ?1", [id])?;
                Ok(Deleted::Done)
            }
        }
    }

    /// Delete flight `id` with its events, arrival reports and plans, unless it is still
    /// running (its stored status not final).
    pub fn delete_flight(&self, id: i64) -> Result<Deleted, StoreError> {
        let mut conn = self.conn();
        let tx = conn.transaction()?;
        let status: Option<String> =
            tx.query_row("SELECT status FROM flights WHERE id = ?1", [id], |r| r.get(0)).optional()?;
        let Some(status) = status else { return Ok(Deleted::NotFound) };
        if !FlightStatus::parse(&status).is_some_and(FlightStatus::is_final) {
            return Ok(Deleted::Refused(format!(
                "flight {id} is {status}: abort it (POST /v1/flights/{id}/abort) before deleting it"
            )));
        }
        for sql in [
            "DELETE FROM flight_events WHERE flight_id = ?1",
            "DELETE FROM arrivals WHERE flight_id = ?1",
            "DELETE FROM plans WHERE flight_id = ?1",
            "DELETE FROM flights WHERE id = ?1",
        ] {
            tx.execute(sql, [id])?;
        }
        tx.commit()?;
        Ok(Deleted::Done)
    }

    /// A new flight; its id is filled into `view`.
    pub fn insert_flight(&self, view: &mut FlightView, mission_toml: &str) -> Result<i64, StoreError> {
        let mut conn = self.conn();
        let tx = conn.transaction()?;
        tx.execute(
            "INSERT INTO flights (created_unix_s, updated_unix_s, status, mission, mission_toml, view_json)
             VALUES (?1, ?1, ?2, ?3, ?4, '{}')",
            params![view.created_unix_s, view.status.as_str(), view.mission, mission_toml],
        )?;
        view.id = tx.last_insert_rowid();
        write_view(&tx, view)?;
        append_events(&tx, view.id, view.created_unix_s, &[NewEvent::new("status", view.status.as_str())])?;
        tx.commit()?;
        Ok(view.id)
    }

    /// Write a flight's state and append its events, in one transaction.
    pub fn update_flight(&self, view: &FlightView, events: &[NewEvent]) -> Result<(), StoreError> {
        let mut conn = self.conn();
        let tx = conn.transaction()?;
        write_view(&tx, view)?;
        append_events(&tx, view.id, view.updated_unix_s, events)?;
        tx.commit()?;
        Ok(())
    }

    /// The end of a flight: its final state, the arrival report of every UAV and the
    /// flow's report (if it finished), with its events, in one transaction.
    pub fn finish_flight(
        &self,
        view: &FlightView,
        report_json: Option<&str>,
        events: &[NewEvent],
    ) -> Result<(), StoreError> {
        let mut conn = self.conn();
        let tx = conn.transaction()?;
        write_view(&tx, view)?;
        tx.execute("UPDATE flights SET report_json = ?2 WHERE id = ?1", params![view.id, report_json])?;
        for u in &view.uavs {
            tx.execute(
                "INSERT OR REPLACE INTO arrivals (flight_id, uav, sysid, arrival_s, planned_arrival_s, upload_json)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                params![
                    view.id,
                    u.id,
                    u.sysid,
                    u.arrival_s,
                    view.planned_arrival_s,
                    u.upload.as_ref().map(serde_json::to_string).transpose()?
                ],
            )?;
        }
        append_events(&tx, view.id, view.updated_unix_s, events)?;
        tx.commit()?;
        Ok(())
    }

    pub fn flight(&self, id: i64) -> Result<Option<FlightView>, StoreError> {
        let conn = self.conn();
        let json: Option<String> =
            conn.query_row("SELECT view_json FROM flights WHERE id = ?1", [id], |r| r.get(0)).optional()?;
        Ok(json.map(|j| serde_json::from_str(&j)).transpose()?)
    }

    /// Newest first.
    pub fn flights(&self, limit: usize) -> Result<Vec<FlightView>, StoreError> {
        self.flights_before(limit, None, None)
    }

    /// Newest first, only those with an id below `before` and, if given, in `status`.
    pub fn flights_before(
        &self,
        limit: usize,
        before: Option<i64>,
        status: Option<FlightStatus>,
    ) -> Result<Vec<FlightView>, StoreError> {
        let conn = self.conn();
        let mut q = conn.prepare(
            "SELECT view_json FROM flights WHERE (?2 IS NULL OR id < ?2) AND (?3 IS NULL OR status = ?3)
             ORDER BY id DESC LIMIT ?1",
        )?;
        let rows = q
            .query_map(params![limit as i64, before, status.map(FlightStatus::as_str)], |r| r.get::<_, String>(0))?
            .collect::<Result<Vec<_>, _>>()?;
        Ok(rows.iter().map(|j| serde_json::from_str(j)).collect::<Result<_, _>>()?)
    }

    /// The flow's report of a finished flight (JSON), if it finished.
    pub fn flight_report(&self, id: i64) -> Result<Option<String>, StoreError> {
        let conn = self.conn();
        Ok(conn
            .query_row("SELECT report_json FROM flights WHERE id = ?1", [id], |r| r.get::<_, Option<String>>(0))
            .optional()?
            .flatten())
    }

    pub fn flight_events(&self, id: i64) -> Result<Vec<FlightEvent>, StoreError> {
        let conn = self.conn();
        let mut q =
            conn.prepare("SELECT seq, at_unix_s, kind, message FROM flight_events WHERE flight_id = ?1 ORDER BY seq")?;
        let rows = q
            .query_map([id], |r| {
                Ok(FlightEvent { seq: r.get(0)?, at_unix_s: r.get(1)?, kind: r.get(2)?, message: r.get(3)? })
            })?
            .collect::<Result<_, _>>()?;
        Ok(rows)
    }

    /// Arrival report rows of a flight: (uav, sysid, arrival_s).
    pub fn arrivals(&self, id: i64) -> Result<Vec<(String, u8, Option<f64>)>, StoreError> {
        let conn = self.conn();
        let mut q = conn.prepare("SELECT uav, sysid, arrival_s FROM arrivals WHERE flight_id = ?1 ORDER BY uav")?;
        let rows = q.query_map([id], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?.collect::<Result<_, _>>()?;
        Ok(rows)
    }

    /// Append a service event (its SSE name and JSON) and return its id, which grows by one
    /// per event across restarts; only the last [`SERVICE_EVENT_WINDOW`] are kept.
    pub fn append_service_event(&self, kind: &str, json: &str) -> Result<i64, StoreError> {
        let mut conn = self.conn();
        let tx = conn.transaction()?;
        tx.execute(
            "INSERT INTO service_events (at_unix_s, kind, json) VALUES (?1, ?2, ?3)",
            params![unix_now(), kind, json],
        )?;
        let id = tx.last_insert_rowid();
        tx.execute("DELETE FROM service_events WHERE id <= ?1", [id - SERVICE_EVENT_WINDOW])?;
        tx.commit()?;
        Ok(id)
    }

    /// The kept service events after id `after`, oldest first, at most `limit`: (id, kind,
    /// JSON).
    pub fn service_events_after(&self, after: i64, limit: usize) -> Result<Vec<(i64, String, String)>, StoreError> {
        let conn = self.conn();
        let mut q = conn.prepare("SELECT id, kind, json FROM service_events WHERE id > ?1 ORDER BY id LIMIT ?2")?;
        let rows = q
            .query_map(params![after, limit as i64], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))?
            .collect::<Result<_, _>>()?;
        Ok(rows)
    }

    /// How many flights are in each status (for `/metrics`).
    pub fn flight_counts(&self) -> Result<Vec<(FlightStatus, u64)>, StoreError> {
        let conn = self.conn();
        let mut q = conn.prepare("SELECT status, count(*) FROM flights GROUP BY status")?;
        let rows: Vec<(String, i64)> = q.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect::<Result<_, _>>()?;
        Ok(rows.into_iter().filter_map(|(s, n)| FlightStatus::parse(&s).map(|s| (s, n as u64))).collect())
    }
}

fn migrate(conn: &mut Connection, path: &Path) -> Result<(), StoreError> {
    let known = MIGRATIONS.len() as i64;
    let found: i64 = conn.pragma_query_value(None, "user_version", |r| r.get(0))?;
    if found > known {
        return Err(StoreError::TooNew { path: path.to_path_buf(), found, known });
    }
    for (i, sql) in MIGRATIONS.iter().enumerate().skip(found as usize) {
        let tx = conn.transaction()?;
        tx.execute_batch(sql)?;
        tx.pragma_update(None, "user_version", i as i64 + 1)?;
        tx.commit()?;
        tracing::info!("store {}: schema migrated to version {}", path.display(), i + 1);
    }
    Ok(())
}

type SummaryRow = Result<PlanSummary, serde_json::Error>;

fn plan_summary(r: &rusqlite::Row<'_>) -> rusqlite::Result<SummaryRow> {
    let uavs: String = r.get(6)?;
    let base = PlanSummary {
        id: r.get(0)?,
        status: "planned".into(),
        created_unix_s: r.get(1)?,
        mission: r.get(2)?,
        source: r.get(3)?,
        flight_id: r.get(4)?,
        arrival_time_s: r.get(5)?,
        uavs: Vec::new(),
    };
    Ok(serde_json::from_str(&uavs).map(|uavs| PlanSummary { uavs, ..base }))
}

fn write_view(tx: &rusqlite::Transaction<'_>, view: &FlightView) -> Result<(), StoreError> {
    let n = tx.execute(
        "UPDATE flights SET status = ?2, updated_unix_s = ?3, view_json = ?4 WHERE id = ?1",
        params![view.id, view.status.as_str(), view.updated_unix_s, serde_json::to_string(view)?],
    )?;
    if n != 1 {
        return Err(StoreError::Sql(rusqlite::Error::QueryReturnedNoRows));
    }
    Ok(())
}

fn append_events(tx: &rusqlite::Transaction<'_>, flight: i64, at: f64, events: &[NewEvent]) -> Result<(), StoreError> {
    if events.is_empty() {
        return Ok(());
    }
    let mut seq: i64 =
        tx.query_row("SELECT COALESCE(MAX(seq), 0) FROM flight_events WHERE flight_id = ?1", [flight], |r| r.get(0))?;
    for e in events {
        seq += 1;
        tx.execute(
            "INSERT INTO flight_events (flight_id, seq, at_unix_s, kind, message) VALUES (?1, ?2, ?3, ?4, ?5)",
            params![flight, seq, at, e.kind, e.message],
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests;
