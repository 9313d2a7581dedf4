//! The store's tests: survival across reopening, refusals, retention, deletes.
use super::*;

fn view(status: FlightStatus) -> FlightView {
    FlightView {
        id: 0,
        status,
        mission: "m".into(),
        plan_id: None,
        planned_arrival_s: None,
        spread_s: None,
        error: None,
        created_unix_s: unix_now(),
        updated_unix_s: unix_now(),
        uavs: vec![UavView {
            id: "uav1".into(),
            sysid: 1,
            status: UavStatus::Flying,
            item: 3,
            items: 10,
            distance_to_target_m: Some(100.0),
            predicted_arrival_s: None,
            arrival_s: None,
            nearest_m: None,
            upload: None,
        }],
    }
}

#[test]
fn plans_and_flights_survive_reopening_and_running_flights_become_interrupted() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sub/dir/r.db");
    let (store, marked) = Store::open(&path).unwrap();
    assert!(marked.is_empty());
    let plan = NewPlan {
        mission: "m",
        source: "file",
        flight_id: None,
        arrival_time_s: Some(12.5),
        uavs: vec!["uav1".into()],
        plan_json: "{\"schema\":1}",
        mission_toml: "name = \"m\"",
    };
    let p1 = store.insert_plan(&plan).unwrap();
    let p2 = store.insert_plan(&plan).unwrap();
    let mut done = view(FlightStatus::Arrived);
    store.insert_flight(&mut done, "toml").unwrap();
    done.uavs[0].status = UavStatus::Arrived;
    done.uavs[0].arrival_s = Some(40.0);
    store.finish_flight(&done, Some("{}"), &[NewEvent::new("status", "arrived")]).unwrap();
    let mut running = view(FlightStatus::Flying);
    store.insert_flight(&mut running, "toml").unwrap();
    store.update_flight(&running, &[NewEvent::new("info", "all UAVs started")]).unwrap();
    drop(store);

    let (store, marked) = Store::open(&path).unwrap();
    assert_eq!(marked, vec![running.id]);
    let list = store.plans(10).unwrap();
    assert_eq!(list.iter().map(|p| p.id).collect::<Vec<_>>(), vec![p2.id, p1.id], "newest first");
    assert_eq!(store.plans(1).unwrap().len(), 1);
    let got = store.plan(p1.id).unwrap().unwrap();
    assert_eq!(got.plan_json, "{\"schema\":1}");
    assert_eq!(got.summary.uavs, vec!["uav1".to_string()]);
    assert!(store.plan(999).unwrap().is_none());
    assert_eq!(store.flight(done.id).unwrap().unwrap(), done);
    let r = store.flight(running.id).unwrap().unwrap();
    assert_eq!(r.status, FlightStatus::Interrupted);
    assert_eq!(r.uavs[0].status, UavStatus::Interrupted);
    assert!(r.error.unwrap().contains("flying"));
    let ev = store.flight_events(running.id).unwrap();
    assert_eq!(ev.iter().map(|e| e.kind.as_str()).collect::<Vec<_>>(), ["status", "info", "status"]);
    assert_eq!(store.arrivals(done.id).unwrap(), vec![("uav1".to_string(), 1, Some(40.0))]);
    let counts = store.flight_counts().unwrap();
    assert!(counts.contains(&(FlightStatus::Arrived, 1)) && counts.contains(&(FlightStatus::Interrupted, 1)));
    // Opening again marks nothing more.
    drop(store);
    assert!(Store::open(&path).unwrap().1.is_empty());
}

/// Retention deletes what is old and finished, with what belongs to it, and keeps a
/// running flight whatever its age and what is new; a flight's plan is deleted with its
/// flight only.
#[test]
fn pruning_keeps_running_flights_and_new_things_and_plans_go_with_their_flights() {
    let dir = tempfile::tempdir().unwrap();
    let (store, _) = Store::open(&dir.path().join("r.db")).unwrap();
    let mut old_done = view(FlightStatus::Arrived);
    old_done.created_unix_s = 1000.0;
    store.insert_flight(&mut old_done, "toml").unwrap();
    store.finish_flight(&old_done, Some("{}"), &[NewEvent::new("status", "arrived")]).unwrap();
    let mut old_running = view(FlightStatus::Flying);
    old_running.created_unix_s = 1000.0;
    store.insert_flight(&mut old_running, "toml").unwrap();
    let mut new_done = view(FlightStatus::Failed);
    new_done.created_unix_s = 5000.0;
    store.insert_flight(&mut new_done, "toml").unwrap();
    let plan = |flight_id: Option<i64>| NewPlan {
        mission: "m",
        source: if flight_id.is_some() { "flight" } else { "file" },
        flight_id,
        arrival_time_s: None,
        uavs: vec!["uav1".into()],
        plan_json: "{}",
        mission_toml: "",
    };
    let of_flight = store.insert_plan(&plan(Some(old_done.id))).unwrap();
    let of_running = store.insert_plan(&plan(Some(old_running.id))).unwrap();
    assert_eq!(
        store.delete_plan(of_flight.id).unwrap(),
        Deleted::Refused(format!(
            "plan {} is flight {}'s: delete the flight (DELETE /v1/flights/{}) to delete it",
            of_flight.id, old_done.id, old_done.id
        ))
    );
    // Plans get the insert's time: age them by hand.
    let standalone = store.insert_plan(&plan(None)).unwrap();
    let fresh = store.insert_plan(&plan(None)).unwrap();
    store.conn().execute("UPDATE plans SET created_unix_s = 1000 WHERE id = ?1", [standalone.id]).unwrap();
    assert_eq!(store.prune(2000.0).unwrap(), (2, 1), "the finished flight's plan and the old plan; one flight");
    assert!(store.flight(old_done.id).unwrap().is_none());
    assert!(store.flight_events(old_done.id).unwrap().is_empty() && store.arrivals(old_done.id).unwrap().is_empty());
    assert!(store.plan(of_flight.id).unwrap().is_none() && store.plan(standalone.id).unwrap().is_none());
    assert!(store.flight(old_running.id).unwrap().is_some() && store.plan(of_running.id).unwrap().is_some());
    assert!(store.flight(new_done.id).unwrap().is_some() && store.plan(fresh.id).unwrap().is_some());
    assert_eq!(store.prune(2000.0).unwrap(), (0, 0));
    assert!(matches!(store.delete_flight(old_running.id).unwrap(), Deleted::Refused(_)));
    assert_eq!(store.delete_flight(new_done.id).unwrap(), Deleted::Done);
    assert_eq!(store.delete_flight(new_done.id).unwrap(), Deleted::NotFound);
}

#[test]
fn a_store_from_a_newer_binary_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.db");
    drop(Store::open(&path).unwrap());
    let c = Connection::open(&path).unwrap();
    c.pragma_update(None, "user_version", 99).unwrap();
    drop(c);
    let e = Store::open(&path).unwrap_err();
    assert!(matches!(e, StoreError::TooNew { found: 99, .. }), "{e}");
    assert!(e.to_string().contains("newer"), "{e}");
}

#[test]
fn a_failed_transaction_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (store, _) = Store::open(&dir.path().join("r.db")).unwrap();
    let mut v = view(FlightStatus::Waiting);
    store.insert_flight(&mut v, "t").unwrap();
    let mut ghost = v.clone();
    ghost.id = 4242; // no such row: the update fails, and its events must not land
    assert!(store.update_flight(&ghost, &[NewEvent::new("info", "x")]).is_err());
    assert!(store.flight_events(4242).unwrap().is_empty());
    assert_eq!(store.flight_events(v.id).unwrap().len(), 1);
}
