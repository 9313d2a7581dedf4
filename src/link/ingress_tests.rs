//! Tests of the ingress: the peer table, identity conflicts, moves, signing, datagram sizes.

use super::*;
use crate::link::codec::{encode_v1, encode_v2};
use crate::link::signing::SigningKey;
use mavlink::MavHeader;
use mavlink::dialects::common::*;

const SILENCE: Duration = Duration::from_secs(3);

fn ingress() -> Ingress {
    Ingress::new(IngressConfig {
        name: "test".into(),
        gcs_system: SystemId(255),
        gcs_component: ComponentId(190),
        conflict_silence: SILENCE,
        max_datagram: DEFAULT_MAX_DATAGRAM,
    })
}

fn addr(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

fn heartbeat(autopilot: MavAutopilot, mavtype: MavType) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype,
        autopilot,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn vehicle_hb() -> MavMessage {
    heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, MavType::MAV_TYPE_FIXED_WING)
}

fn position(lat: i32) -> MavMessage {
    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA { lat, ..GLOBAL_POSITION_INT_DATA::DEFAULT })
}

struct Rig {
    ing: Ingress,
    stats: LinkStatus,
    t0: Instant,
    signing: Option<Signing>,
}

impl Rig {
    fn new() -> Self {
        Rig { ing: ingress(), stats: LinkStatus::default(), t0: Instant::now(), signing: None }
    }
    /// Feed one frame of (sys, comp) from `port` at `t` seconds; return the events.
    fn feed(&mut self, t: f64, port: u16, sys: u8, comp: u8, msg: &MavMessage) -> Vec<IngressEvent> {
        self.feed_with(t, port, sys, comp, msg, None)
    }
    fn feed_with(
        &mut self,
        t: f64,
        port: u16,
        sys: u8,
        comp: u8,
        msg: &MavMessage,
        sign: Option<&Signing>,
    ) -> Vec<IngressEvent> {
        let mut bytes = Vec::new();
        encode_v2(MavHeader { system_id: sys as u32, component_id: comp, sequence: 0 }, msg, sign, &mut bytes);
        let mut out = Vec::new();
        let now = self.t0 + Duration::from_secs_f64(t);
        self.ing.datagram(now, addr(port), &bytes, self.signing.as_ref(), &mut self.stats, &mut out);
        out
    }
    fn tick(&mut self, t: f64) -> Vec<IngressEvent> {
        let mut out = Vec::new();
        self.ing.tick(self.t0 + Duration::from_secs_f64(t), &mut out);
        out
    }
}

fn delivered(ev: &[IngressEvent]) -> usize {
    ev.iter().filter(|e| matches!(e, IngressEvent::Frame(_))).count()
}

fn conflict_of(ev: &[IngressEvent]) -> Option<Option<IdentityConflict>> {
    ev.iter().rev().find_map(|e| match e {
        IngressEvent::Identity { identity, .. } => Some(identity.conflict.clone()),
        _ => None,
    })
}

#[test]
fn a_second_address_while_the_first_is_alive_is_a_conflict_until_one_is_silent() {
    let mut r = Rig::new();
    let ev = r.feed(0.0, 1000, 7, 1, &vehicle_hb());
    assert!(matches!(ev[0], IngressEvent::NewVehicle { mav_type: 1, autopilot: 3, .. }), "{ev:?}");
    assert_eq!(delivered(&ev), 1);
    // The spoofer at :2000, heartbeat and position: nothing delivered, conflict published.
    let ev = r.feed(0.5, 2000, 7, 1, &vehicle_hb());
    assert_eq!(delivered(&ev), 0);
    assert_eq!(conflict_of(&ev), Some(Some(IdentityConflict { kept: addr(1000), rival: addr(2000) })));
    assert_eq!(delivered(&r.feed(0.6, 2000, 7, 1, &position(100))), 0);
    assert_eq!((r.stats.identity_conflicts, r.stats.foreign_frames), (1, 2));
    // The real vehicle goes on and is delivered; the mission is routed to it.
    assert_eq!(delivered(&r.feed(1.0, 1000, 7, 1, &position(5))), 1);
    assert_eq!(r.ing.route(SystemId(7)), Some(addr(1000)));
    // Both alive: the conflict stays.
    r.feed(2.9, 2000, 7, 1, &vehicle_hb());
    r.feed(3.0, 1000, 7, 1, &vehicle_hb());
    assert!(r.tick(3.5).is_empty());
    // The spoofer stops: 3 s after its last frame the conflict is over.
    r.feed(5.0, 1000, 7, 1, &vehicle_hb());
    assert!(r.tick(5.8).is_empty());
    assert_eq!(conflict_of(&r.tick(5.95)), Some(None));
    assert_eq!(r.stats.identity_conflicts, 1);
    assert_eq!(r.ing.route(SystemId(7)), Some(addr(1000)));
}

#[test]
fn a_vehicle_silent_for_the_period_is_followed_to_its_new_address() {
    let mut r = Rig::new();
    r.feed(0.0, 1000, 7, 1, &vehicle_hb());
    // Not yet silent long enough: conflict, not a move.
    assert_eq!(delivered(&r.feed(2.0, 3000, 7, 1, &vehicle_hb())), 0);
    assert_eq!(conflict_of(&r.tick(5.1)), Some(None), "both quiet by now");
    // A position alone from the new address does not move it; a heartbeat does.
    assert_eq!(delivered(&r.feed(6.0, 3000, 7, 1, &position(1))), 0);
    let ev = r.feed(6.1, 3000, 7, 1, &vehicle_hb());
    assert_eq!(delivered(&ev), 1);
    let IngressEvent::Identity { identity, .. } = &ev[0] else { panic!("{ev:?}") };
    assert_eq!((identity.address, identity.address_changes, identity.conflict.clone()), (Some(addr(3000)), 1, None));
    assert_eq!(r.ing.route(SystemId(7)), Some(addr(3000)));
    // The old address now is the foreign one.
    assert_eq!(delivered(&r.feed(6.5, 1000, 7, 1, &position(1))), 0);
}

#[test]
fn other_components_elsewhere_are_dropped_without_a_conflict() {
    let mut r = Rig::new();
    r.feed(0.0, 1000, 7, 1, &vehicle_hb());
    let companion = heartbeat(MavAutopilot::MAV_AUTOPILOT_INVALID, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
    let ev = r.feed(0.1, 4000, 7, 191, &companion);
    assert!(ev.is_empty(), "{ev:?}");
    assert_eq!((r.stats.identity_conflicts, r.stats.foreign_frames), (0, 1));
    // Other components at the vehicle's own address are delivered.
    assert_eq!(delivered(&r.feed(0.2, 1000, 7, 191, &companion)), 1);
    // A vehicle heartbeat outranks an address learned from a companion.
    let mut r = Rig::new();
    r.feed(0.0, 4000, 8, 191, &companion);
    let ev = r.feed(0.1, 1000, 8, 1, &vehicle_hb());
    assert!(matches!(ev[0], IngressEvent::NewVehicle { .. }), "{ev:?}");
    assert_eq!(r.ing.route(SystemId(8)), Some(addr(1000)));
}

#[test]
fn sysid_0_and_ground_station_ids_are_never_vehicles() {
    let mut r = Rig::new();
    let ev = r.feed(0.0, 1000, 0, 1, &vehicle_hb());
    assert!(ev.is_empty());
    assert_eq!(r.stats.rejected_sysid, 1);
    let ev = r.feed(0.0, 1001, 255, 1, &vehicle_hb());
    assert!(!ev.iter().any(|e| matches!(e, IngressEvent::NewVehicle { .. })), "{ev:?}");
    let gcs = heartbeat(MavAutopilot::MAV_AUTOPILOT_INVALID, MavType::MAV_TYPE_GCS);
    let ev = r.feed(0.0, 1002, 200, 190, &gcs);
    assert!(!ev.iter().any(|e| matches!(e, IngressEvent::NewVehicle { .. })), "{ev:?}");
    // Our own frames echoed back are ignored.
    assert!(r.feed(0.0, 1003, 255, 190, &gcs).is_empty());
    // GCS peers still get our heartbeat.
    assert_eq!(r.ing.addresses(), vec![addr(1001), addr(1002)]);
}

#[test]
fn once_signed_a_system_is_only_accepted_signed() {
    let key = SigningKey::from_bytes([3; 32]);
    let mut r = Rig::new();
    r.signing = Some(Signing::new(key.clone(), 1, false));
    let vehicle = Signing::new(key, 0, false);
    // Unsigned first is fine (signing is not required) ...
    assert_eq!(delivered(&r.feed(0.0, 1000, 7, 1, &vehicle_hb())), 1);
    // ... until the system was heard signed.
    assert_eq!(delivered(&r.feed_with(0.1, 1000, 7, 1, &vehicle_hb(), Some(&vehicle))), 1);
    assert_eq!(delivered(&r.feed(0.2, 1000, 7, 1, &position(1))), 0);
    assert_eq!(r.stats.rejected_unsigned, 1);
    // An unsigned spoofer from elsewhere does not even raise a conflict.
    assert_eq!(delivered(&r.feed(0.3, 2000, 7, 1, &vehicle_hb())), 0);
    assert_eq!((r.stats.rejected_unsigned, r.stats.identity_conflicts), (2, 0));
}

#[test]
fn oversize_datagrams_are_dropped_unparsed_and_mavlink1_is_accepted() {
    let mut r = Rig::new();
    let mut out = Vec::new();
    let mut one = Vec::new();
    encode_v2(MavHeader { system_id: 7, component_id: 1, sequence: 0 }, &vehicle_hb(), None, &mut one);
    let big: Vec<u8> = one.iter().copied().cycle().take(DEFAULT_MAX_DATAGRAM + 1).collect();
    r.ing.datagram(r.t0, addr(1), &big, None, &mut r.stats, &mut out);
    assert!(out.is_empty());
    assert_eq!((r.stats.oversize_datagrams, r.stats.frames_in), (1, 0));
    // Several frames in one datagram up to the limit are fine.
    let packed: Vec<u8> = one.iter().copied().cycle().take(one.len() * 10).collect();
    r.ing.datagram(r.t0, addr(1), &packed, None, &mut r.stats, &mut out);
    assert_eq!(delivered(&out), 10);
    let mut v1 = Vec::new();
    encode_v1(MavHeader { system_id: 9, component_id: 1, sequence: 0 }, &vehicle_hb(), &mut v1);
    out.clear();
    r.ing.datagram(r.t0, addr(2), &v1, None, &mut r.stats, &mut out);
    assert!(matches!(out[0], IngressEvent::NewVehicle { .. }));
}

#[test]
fn unknown_enum_heartbeat_identifies_the_vehicle_with_its_numbers() {
    let mut r = Rig::new();
    let mut out = Vec::new();
    let bytes = crate::link::codec::tests::HEARTBEAT_TYPE_99;
    r.ing.datagram(r.t0, addr(1), &bytes, None, &mut r.stats, &mut out);
    assert!(
        matches!(out[0], IngressEvent::NewVehicle { system: SystemId(7), mav_type: 99, autopilot: 3, .. }),
        "{out:?}"
    );
    assert_eq!(r.stats.lenient_decodes, 1);
}
