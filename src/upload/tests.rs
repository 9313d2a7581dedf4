//! Deterministic tests of the protocol machines against the simulated vehicle on a virtual
//! network: every message dropped, duplicated and delayed in turn, NACKs, silence.

use super::*;
use crate::ids::{ComponentId, SystemId};
use crate::mission::MissionItem;
use crate::testkit::{Dir, Fate, SimConfig, SimNet, SimVehicle};
use mavlink::dialects::common::{MavMessage, MavMissionResult, MavResult};
use std::time::Duration;

const LAT: Duration = Duration::from_millis(10);

fn peer() -> Peer {
    Peer { gcs_system: SystemId(255), gcs_component: ComponentId(190), system: SystemId(7), component: ComponentId(1) }
}

fn items(n: usize) -> Vec<MissionItem> {
    (0..n)
        .map(|i| MissionItem {
            param2: 10.0,
            param4: f32::NAN,
            ..MissionItem::nav_waypoint(
                i as u16,
                6,
                223_000_000 + i as i32 * 100,
                873_000_000 - i as i32 * 100,
                100.0 + i as f32,
            )
        })
        .collect()
}

fn quiet(mut c: SimConfig) -> SimConfig {
    c.system = SystemId(7);
    c.heartbeat = None;
    c
}

fn vehicle(cfg: SimConfig, net: &SimNet) -> SimVehicle {
    SimVehicle::new(quiet(cfg), net.now)
}

fn upload(net: &mut SimNet, v: &mut SimVehicle, its: &[MissionItem]) -> Result<UploadStats, MissionError> {
    let mut up = Uploader::new(peer(), its, MissionTiming::default(), RttEstimator::default());
    net.run(&mut up, v, Duration::from_secs(60))
}

fn download(net: &mut SimNet, v: &mut SimVehicle) -> Result<Vec<MissionItem>, MissionError> {
    let mut d = Downloader::new(peer(), MissionTiming::default(), RttEstimator::default());
    net.run(&mut d, v, Duration::from_secs(60)).map(|r| r.items)
}

/// The read-back check as the vehicle handle does it for this kind of vehicle.
fn check(its: &[MissionItem], got: &[MissionItem], cfg: &SimConfig) -> Result<(), MissionError> {
    let item0 = if cfg.home_as_item0 { Item0::Loose } else { Item0::Strict };
    let storage = if cfg.ardupilot_storage { Storage::ArduPlane } else { Storage::Exact };
    verify_stored(its, got, item0, storage)
}

fn assert_stored(v: &SimVehicle, its: &[MissionItem]) {
    assert_eq!(v.mission().len(), its.len());
    for (a, b) in v.mission().iter().zip(its) {
        assert!(a.same_on_vehicle(b), "{a:?} != {b:?}");
    }
}

#[test]
fn upload_without_loss_takes_one_round_trip_per_item() {
    for cfg in [SimConfig::ardupilot(7), SimConfig::px4(7)] {
        let mut net = SimNet::new(LAT);
        let mut v = vehicle(cfg, &net);
        let its = items(20);
        let st = upload(&mut net, &mut v, &its).unwrap();
        assert_stored(&v, &its);
        assert_eq!(st.retries, 0);
        // COUNT + 20 items, 2 x 10 ms each.
        assert_eq!(st.elapsed, LAT * 2 * 21);
        assert_eq!(st.srtt, Some(LAT * 2));
    }
}

#[test]
fn upload_survives_each_message_dropped_in_turn_faster_than_the_vehicle_timeout() {
    for cfg in [SimConfig::ardupilot(7), SimConfig::px4(7)] {
        for dir in [Dir::ToVehicle, Dir::ToGcs] {
            for k in 0..8u64 {
                let mut net = SimNet::new(LAT)
                    .with_fate(move |d, i, _| if d == dir && i == k { Fate::Drop } else { Fate::Deliver });
                let mut v = vehicle(cfg.clone(), &net);
                let its = items(6);
                let st = upload(&mut net, &mut v, &its).unwrap_or_else(|e| panic!("{dir:?} #{k}: {e}"));
                assert_stored(&v, &its);
                // Lossless: 7 round trips = 140 ms. A lost COUNT costs the initial 250 ms
                // timeout, a lost last item or ACK the 700 ms final-ACK wait, any other
                // loss a few measured round trips: all below the vehicle's 1 s.
                assert!(st.elapsed < Duration::from_millis(1000), "{dir:?} #{k}: {:?}", st.elapsed);
                if cfg.rerequest >= Duration::from_secs(1) {
                    // (A PX4-like vehicle re-requests a lost last item after 250 ms, before
                    // our 700 ms final-ACK wait; that is fine.)
                    assert_eq!(v.stats.rerequests, 0, "{dir:?} #{k}: recovered by the vehicle, not by us");
                }
            }
        }
    }
}

#[test]
fn a_lost_final_ack_is_survived_on_ardupilot_and_px4() {
    // ArduPilot answers the re-sent last item with MAV_MISSION_ERROR (not receiving): the
    // upload ends unconfirmed and the read-back decides. PX4 repeats the ACK.
    for (cfg, confirmed) in [(SimConfig::ardupilot(7), false), (SimConfig::px4(7), true)] {
        let mut net = SimNet::new(LAT).with_fate(|d, _, m| {
            let final_ack =
                matches!(m, MavMessage::MISSION_ACK(a) if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED);
            if d == Dir::ToGcs && final_ack && !ACK_DROPPED.replace(true) { Fate::Drop } else { Fate::Deliver }
        });
        ACK_DROPPED.set(false);
        let mut v = vehicle(cfg, &net);
        let its = items(4);
        let st = upload(&mut net, &mut v, &its).unwrap();
        assert_eq!(st.ack_confirmed, confirmed);
        assert_stored(&v, &its);
        assert!(st.elapsed < Duration::from_secs(1), "{:?}", st.elapsed);
    }
}

thread_local! {
    static ACK_DROPPED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

#[test]
fn a_stray_error_from_the_previous_upload_does_not_fail_the_next_exchange() {
    // The last item is duplicated: ArduPilot completes on the first copy and answers the
    // second with MAV_MISSION_ERROR, which arrives after the upload has ended.
    for next in ["download", "upload", "clear"] {
        let mut net = SimNet::new(LAT)
            .with_fate(|d, i, _| if d == Dir::ToVehicle && i == 4 { Fate::Duplicate } else { Fate::Deliver });
        let mut v = vehicle(SimConfig::ardupilot(7), &net);
        let its = items(4);
        upload(&mut net, &mut v, &its).unwrap();
        match next {
            "download" => check(&its, &download(&mut net, &mut v).unwrap(), &v.cfg).unwrap(),
            "upload" => {
                upload(&mut net, &mut v, &items(3)).unwrap();
                assert_stored(&v, &items(3));
            }
            _ => {
                let mut c = Clearer::new(peer(), MissionTiming::default(), RttEstimator::default());
                net.run(&mut c, &mut v, Duration::from_secs(10)).unwrap();
                assert!(v.mission().is_empty());
            }
        }
    }
}

#[test]
fn a_vehicle_that_stores_duplicates_needs_the_conservative_mode() {
    // MAVSDK's MissionRawServer appends every item it receives. A lost request makes us
    // re-send the last item, which it stores twice: the read-back shows it. Without
    // proactive re-sends (the vehicle's 0.5 s re-request drives recovery) it is right.
    let lose_request_2 =
        |d: Dir, i: u64, _: &MavMessage| if d == Dir::ToGcs && i == 2 { Fate::Drop } else { Fate::Deliver };
    let its = items(6);
    let mut net = SimNet::new(LAT).with_fate(lose_request_2);
    let mut v = vehicle(SimConfig::mavsdk(7), &net);
    upload(&mut net, &mut v, &its).unwrap();
    let back = download(&mut SimNet::new(LAT), &mut v).unwrap();
    assert!(verify(&its, &back, Item0::Strict).is_err());

    let mut net = SimNet::new(LAT).with_fate(lose_request_2);
    let mut v = vehicle(SimConfig::mavsdk(7), &net);
    let mut up = Uploader::new(peer(), &its, MissionTiming::default().conservative(), RttEstimator::default());
    let st = net.run(&mut up, &mut v, Duration::from_secs(60)).unwrap();
    assert_eq!(st.retries, 0);
    assert_eq!(v.stats.rerequests, 1);
    verify(&its, &download(&mut SimNet::new(LAT), &mut v).unwrap(), Item0::Strict).unwrap();
}

#[test]
fn upload_survives_duplicates_and_reordering() {
    for cfg in [SimConfig::ardupilot(7), SimConfig::px4(7)] {
        for dir in [Dir::ToVehicle, Dir::ToGcs] {
            for k in 0..8u64 {
                for fate in [Fate::Duplicate, Fate::Delay(Duration::from_millis(15))] {
                    let mut net = SimNet::new(LAT)
                        .with_fate(move |d, i, _| if d == dir && i == k { fate } else { Fate::Deliver });
                    let mut v = vehicle(cfg.clone(), &net);
                    let its = items(6);
                    upload(&mut net, &mut v, &its).unwrap_or_else(|e| panic!("{dir:?} #{k} {fate:?}: {e}"));
                    assert_stored(&v, &its);
                }
            }
        }
    }
}

#[test]
fn upload_under_heavy_random_loss_beats_the_vehicle_rerequest_by_far() {
    for seed in 1..6u64 {
        let mut rng = fastrand::Rng::with_seed(seed);
        let mut net =
            SimNet::new(LAT).with_fate(move |_, _, _| if rng.f64() < 0.2 { Fate::Drop } else { Fate::Deliver });
        let mut v = vehicle(SimConfig::ardupilot(7), &net);
        let its = items(200);
        let st = upload(&mut net, &mut v, &its).unwrap();
        assert_stored(&v, &its);
        // ~72 lost exchanges; a plain uploader would wait ~72 s for ArduPilot's re-requests.
        assert!(st.elapsed < Duration::from_secs(15), "seed {seed}: {:?} {st:?}", st.elapsed);
    }
}

#[test]
fn nack_on_count_or_item_is_a_clear_error() {
    let mut net = SimNet::new(LAT);
    let mut cfg = SimConfig::ardupilot(7);
    cfg.reject_count = Some(MavMissionResult::MAV_MISSION_NO_SPACE);
    let mut v = vehicle(cfg, &net);
    let e = upload(&mut net, &mut v, &items(5)).unwrap_err();
    assert_eq!(e, MissionError::Rejected { stage: Stage::Upload, result: MavMissionResult::MAV_MISSION_NO_SPACE });
    assert!(e.to_string().contains("MAV_MISSION_NO_SPACE"), "{e}");

    let mut cfg = SimConfig::ardupilot(7);
    cfg.reject_item = Some((3, MavMissionResult::MAV_MISSION_INVALID_PARAM5_X));
    let mut v = vehicle(cfg, &net);
    let e = upload(&mut net, &mut v, &items(5)).unwrap_err();
    assert!(e.to_string().contains("x / latitude"), "{e}");
}

#[test]
fn silent_vehicle_fails_with_a_timeout_in_bounded_time() {
    let mut net = SimNet::new(LAT);
    let mut cfg = SimConfig::ardupilot(7);
    cfg.silent_after_items = Some(3);
    let mut v = vehicle(cfg, &net);
    let t0 = net.now;
    let e = upload(&mut net, &mut v, &items(10)).unwrap_err();
    let took = net.now - t0;
    assert!(matches!(e, MissionError::Timeout { stage: Stage::Upload, .. }), "{e}");
    assert!(e.to_string().contains("item 3"), "{e}");
    // Silent for the 2.5 s alive window, then 5 misses at the full 250 ms item timeout.
    assert!(took > Duration::from_millis(2500) && took < Duration::from_secs(5), "{took:?}");

    let mut v = vehicle(SimConfig::ardupilot(7), &net);
    v.set_silent(true);
    let e = upload(&mut net, &mut v, &items(2)).unwrap_err();
    assert!(e.to_string().contains("MISSION_COUNT"), "{e}");
}

#[test]
fn an_accepted_ack_before_the_last_item_does_not_end_the_upload() {
    // A stale ACCEPTED (e.g. of an earlier clear) arrives right after our COUNT.
    let mut up = Uploader::new(peer(), &items(3), MissionTiming::default(), RttEstimator::default());
    let now = std::time::Instant::now();
    up.start(now);
    let h = mavlink::MavHeader { system_id: 7, component_id: 1, sequence: 0 };
    let ack = wire::ack(
        &Peer {
            gcs_system: SystemId(7),
            gcs_component: ComponentId(1),
            system: SystemId(255),
            component: ComponentId(190),
        },
        MavMissionResult::MAV_MISSION_ACCEPTED,
    );
    up.handle_message(now, &h, &ack);
    assert!(up.take_result().is_none());
    // Messages from another system are ignored entirely.
    let other = mavlink::MavHeader { system_id: 8, component_id: 1, sequence: 0 };
    let nack = wire::ack(
        &Peer {
            gcs_system: SystemId(8),
            gcs_component: ComponentId(1),
            system: SystemId(255),
            component: ComponentId(190),
        },
        MavMissionResult::MAV_MISSION_DENIED,
    );
    up.handle_message(now, &other, &nack);
    assert!(up.take_result().is_none());
}

#[test]
fn download_and_verify_ardupilot_readback() {
    for cfg in [SimConfig::ardupilot(7), SimConfig::px4(7)] {
        for dir in [Dir::ToVehicle, Dir::ToGcs] {
            for k in 0..8u64 {
                let mut net = SimNet::new(LAT);
                let mut v = vehicle(cfg.clone(), &net);
                let its = items(6);
                upload(&mut net, &mut v, &its).unwrap();
                let mut net = SimNet::new(LAT)
                    .with_fate(move |d, i, _| if d == dir && i == k { Fate::Drop } else { Fate::Deliver });
                let got = download(&mut net, &mut v).unwrap();
                check(&its, &got, &cfg).unwrap();
                if cfg.home_as_item0 {
                    let strict = verify_stored(&its, &got, Item0::Strict, Storage::ArduPlane);
                    assert!(strict.is_err(), "item 0 is home on ArduPilot");
                    assert!(verify(&its, &got, Item0::Loose).is_err(), "ArduPlane drops param4 = NaN");
                }
            }
        }
    }
}

#[test]
fn verify_reports_a_changed_item_and_a_wrong_count() {
    let mut net = SimNet::new(LAT);
    let mut cfg = SimConfig::ardupilot(7);
    cfg.corrupt_readback = Some(4);
    let mut v = vehicle(cfg, &net);
    let its = items(6);
    upload(&mut net, &mut v, &its).unwrap();
    let got = download(&mut net, &mut v).unwrap();
    let e = check(&its, &got, &v.cfg).unwrap_err();
    assert!(matches!(e, MissionError::Mismatch { seq: 4, .. }), "{e}");
    let e = check(&its[..5], &got, &v.cfg).unwrap_err();
    assert!(matches!(e, MissionError::CountMismatch { .. }), "{e}");
}

#[test]
fn download_of_an_empty_mission_and_clear() {
    let mut net = SimNet::new(LAT);
    let mut v = vehicle(SimConfig::ardupilot(7), &net);
    assert!(download(&mut net, &mut v).unwrap().is_empty());
    upload(&mut net, &mut v, &items(3)).unwrap();
    let mut c = Clearer::new(peer(), MissionTiming::default(), RttEstimator::default());
    let mut net =
        SimNet::new(LAT).with_fate(|d, i, _| if d == Dir::ToGcs && i == 0 { Fate::Drop } else { Fate::Deliver });
    net.run(&mut c, &mut v, Duration::from_secs(10)).unwrap();
    assert!(v.mission().is_empty());
    // An empty upload is a clear too.
    upload(&mut net, &mut v, &items(3)).unwrap();
    upload(&mut net, &mut v, &[]).unwrap();
    assert!(v.mission().is_empty());
}

#[test]
fn commands_are_retried_and_rejections_reported() {
    let mut net =
        SimNet::new(LAT).with_fate(|d, i, _| if d == Dir::ToGcs && i == 0 { Fate::Drop } else { Fate::Deliver });
    let mut v = vehicle(SimConfig::ardupilot(7), &net);
    let mut c =
        CommandSender::new(peer(), Command::arm(true, false), MissionTiming::default(), RttEstimator::default());
    let r = net.run(&mut c, &mut v, Duration::from_secs(10)).unwrap();
    assert_eq!(r.retries, 1);
    assert!(v.armed());
    let mut c = CommandSender::new(peer(), Command::set_mode_auto(), MissionTiming::default(), RttEstimator::default());
    net.run(&mut c, &mut v, Duration::from_secs(10)).unwrap();
    assert_eq!(v.custom_mode(), 10);
    let unsupported =
        Command { command: mavlink::dialects::common::MavCmd::MAV_CMD_DO_FLIGHTTERMINATION as u16, params: [1.0; 7] };
    let mut c = CommandSender::new(peer(), unsupported, MissionTiming::default(), RttEstimator::default());
    let e = net.run(&mut c, &mut v, Duration::from_secs(10)).unwrap_err();
    assert!(matches!(e, MissionError::CommandRejected { result: MavResult::MAV_RESULT_UNSUPPORTED, .. }), "{e}");
    let mut v2 = vehicle(SimConfig::ardupilot(7), &net);
    v2.set_silent(true);
    let mut c = CommandSender::new(peer(), Command::mission_start(), MissionTiming::default(), RttEstimator::default());
    let e = net.run(&mut c, &mut v2, Duration::from_secs(20)).unwrap_err();
    assert!(matches!(e, MissionError::Timeout { stage: Stage::Command, .. }), "{e}");
}

#[test]
fn set_current_needs_the_ack_and_mission_current_and_survives_a_lost_ack() {
    // Drop the first COMMAND_ACK: the command is re-sent (nothing said it was accepted),
    // ACKed, and MISSION_CURRENT (which arrived in between) confirms.
    let mut net = SimNet::new(LAT).with_fate(|d, i, m| {
        if d == Dir::ToGcs && i == 0 {
            assert!(matches!(m, MavMessage::COMMAND_ACK(_)));
            Fate::Drop
        } else {
            Fate::Deliver
        }
    });
    let mut v = vehicle(SimConfig::ardupilot(7), &net);
    v.set_mission(items(5));
    let mut c = CommandSender::set_current(peer(), 3, 3, MissionTiming::default(), RttEstimator::default());
    let r = net.run(&mut c, &mut v, Duration::from_secs(10)).unwrap();
    assert_eq!(v.current(), 3);
    assert_eq!(r.retries, 1);
    // Out of range: the vehicle denies.
    let mut c = CommandSender::set_current(peer(), 9, 9, MissionTiming::default(), RttEstimator::default());
    let e = net.run(&mut c, &mut v, Duration::from_secs(10)).unwrap_err();
    assert!(matches!(e, MissionError::CommandRejected { result: MavResult::MAV_RESULT_DENIED, .. }), "{e}");
}

/// A mission as `fly` uploads it: home, the start waypoint, DO_CHANGE_SPEED, waypoints.
fn mission_with_speed_change() -> Vec<MissionItem> {
    let mut its = items(5);
    its[2] =
        MissionItem { command: 178, frame: 2, param1: 0.0, param2: 20.0, param3: -1.0, x: 0, y: 0, z: 0.0, ..its[2] };
    its
}

#[test]
fn set_current_to_a_do_item_is_confirmed_by_the_next_nav_item() {
    // ArduPlane runs the DO item and reports the NAV item after it: waiting for the DO
    // item's seq would never end (the hang of issue 10).
    let mut net = SimNet::new(LAT);
    let mut v = vehicle(SimConfig::ardupilot(7), &net);
    v.set_mission(mission_with_speed_change());
    let mut c = CommandSender::set_current(peer(), 2, 3, MissionTiming::default(), RttEstimator::default());
    net.run(&mut c, &mut v, Duration::from_secs(10)).unwrap();
    assert_eq!(v.current(), 3);
    assert_eq!(v.stats.set_current_accepted, 1);
    // Expecting the DO item itself fails clearly, after one accepted command: it is never
    // re-sent once accepted (every accepted one restarts the mission).
    let mut c = CommandSender::set_current(peer(), 2, 2, MissionTiming::default(), RttEstimator::default());
    let e = net.run(&mut c, &mut v, Duration::from_secs(30)).unwrap_err();
    assert_eq!(v.stats.set_current_accepted, 2, "{e}");
    let text = e.to_string();
    assert!(text.contains("MISSION_CURRENT = 2") && text.contains("last reported: 3"), "{text}");
}

#[test]
fn set_current_is_never_resent_once_accepted_even_when_mission_current_is_lost() {
    // Every MISSION_CURRENT is lost for a while: the accepted command must not be sent
    // again; a later streamed MISSION_CURRENT confirms it.
    let mut lost = 0;
    let mut net = SimNet::new(LAT).with_fate(move |d, _, m| {
        if d == Dir::ToGcs && matches!(m, MavMessage::MISSION_CURRENT(_)) && lost < 3 {
            lost += 1;
            Fate::Drop
        } else {
            Fate::Deliver
        }
    });
    // The vehicle streams MISSION_CURRENT with its telemetry, every 400 ms here.
    let cfg = SimConfig { heartbeat: Some(Duration::from_millis(400)), ..SimConfig::ardupilot(7) };
    let mut v = SimVehicle::new(cfg, net.now);
    v.set_mission(items(5));
    let mut c = CommandSender::set_current(peer(), 1, 1, MissionTiming::default(), RttEstimator::default());
    let r = net.run(&mut c, &mut v, Duration::from_secs(10)).unwrap();
    assert_eq!(v.stats.set_current_accepted, 1);
    assert_eq!(r.retries, 0);
}

#[test]
fn parameters_are_read_by_name_and_unknown_ones_are_reported_missing() {
    for loss in [0.0, 0.3] {
        let mut rng = fastrand::Rng::with_seed(11);
        let mut net =
            SimNet::new(LAT).with_fate(move |_, _, _| if rng.f64() < loss { Fate::Drop } else { Fate::Deliver });
        let mut v = vehicle(SimConfig::ardupilot(7), &net);
        let names = ["AIRSPEED_MIN", "ROLL_LIMIT_DEG", "NO_SUCH_PARAM", "AIRSPEED_MIN"];
        let mut r = ParamReader::new(peer(), &names, MissionTiming::default(), RttEstimator::default()).unwrap();
        let rep = net.run(&mut r, &mut v, Duration::from_secs(30)).unwrap();
        assert_eq!(rep.values.get("AIRSPEED_MIN"), Some(&10.0), "loss {loss}: {rep:?}");
        assert_eq!(rep.values.get("ROLL_LIMIT_DEG"), Some(&65.0));
        assert_eq!(rep.missing, ["NO_SUCH_PARAM"]);
        if loss == 0.0 {
            // One request per distinct name, then re-requests of the unknown one only.
            let t = MissionTiming::default();
            assert_eq!(v.stats.param_requests, 3 + t.max_retries);
        }
    }
    let e = ParamReader::new(peer(), &["A_NAME_LONGER_THAN_16"], MissionTiming::default(), RttEstimator::default())
        .unwrap_err();
    assert!(e.to_string().contains("A_NAME_LONGER_THAN_16"), "{e}");
}

#[test]
fn items_that_cannot_be_encoded_fail_before_sending() {
    let mut its = items(3);
    its[1].command = 60000;
    let mut net = SimNet::new(LAT);
    let mut v = vehicle(SimConfig::ardupilot(7), &net);
    let e = upload(&mut net, &mut v, &its).unwrap_err();
    assert!(matches!(e, MissionError::Unencodable { seq: 1, .. }), "{e}");
    assert_eq!(net.delivered, [0, 0]);
}

#[test]
fn random_drops_duplicates_and_reordering_never_corrupt_or_fail_an_upload() {
    // 300 runs of upload + read-back, every message dropped (10 %), duplicated (5 %) or
    // delayed behind later ones (5 %), against ArduPilot- and PX4-like vehicles.
    for seed in 1..=150u64 {
        for cfg in [SimConfig::ardupilot(7), SimConfig::px4(7)] {
            let mut rng = fastrand::Rng::with_seed(seed);
            let fate = move |_: Dir, _: u64, _: &MavMessage| {
                let r = rng.f64();
                if r < 0.10 {
                    Fate::Drop
                } else if r < 0.15 {
                    Fate::Duplicate
                } else if r < 0.20 {
                    Fate::Delay(Duration::from_millis(25))
                } else {
                    Fate::Deliver
                }
            };
            let mut net = SimNet::new(LAT).with_fate(fate);
            // With its 1 Hz heartbeat, as a real vehicle: a live vehicle is retried longer.
            let cfg = SimConfig { heartbeat: Some(Duration::from_secs(1)), ..quiet(cfg) };
            let mut v = SimVehicle::new(cfg.clone(), net.now);
            let its = items(30);
            upload(&mut net, &mut v, &its).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
            assert_stored(&v, &its);
            let back = download(&mut net, &mut v).unwrap_or_else(|e| panic!("seed {seed}: read-back: {e}"));
            check(&its, &back, &cfg).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        }
    }
}
