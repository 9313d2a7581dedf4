//! Fuzzing the receive side of a link (part of `cargo test`, bounded by the number of
//! cases): arbitrary datagrams, mutated valid frames and frame soups, from random source
//! addresses, through the codec and the peer table ([`Ingress`]), as datagrams and as a
//! byte stream, with and without signing. Nothing may panic, and what is delivered must
//! obey the identity rules: a frame of a system is only delivered from the address the
//! system is routed to.

use mavlink::MavHeader;
use mavlink::dialects::common::*;
use proptest::prelude::*;
use rendezvous::ids::SystemId;
use rendezvous::link::codec::{Decoded, Framer, encode_raw_v2, encode_v1, encode_v2};
use rendezvous::link::ingress::{DEFAULT_MAX_DATAGRAM, Ingress, IngressConfig, IngressEvent};
use rendezvous::link::{LinkStatus, Signing, SigningKey};
use std::net::SocketAddr;
use std::time::{Duration, Instant};

fn messages() -> Vec<MavMessage> {
    vec![
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_FIXED_WING,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            ..HEARTBEAT_DATA::DEFAULT
        }),
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            ..HEARTBEAT_DATA::DEFAULT
        }),
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA { lat: 1, lon: 2, hdg: 7, ..Default::default() }),
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA { seq: 3, ..Default::default() }),
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA::DEFAULT),
        MavMessage::STATUSTEXT(STATUSTEXT_DATA { text: "fuzz".into(), ..Default::default() }),
    ]
}

/// One datagram's bytes: random, a valid frame (possibly mutated, signed, MAVLink 1, or of
/// a payload the dialect would refuse), or several of those glued together.
fn datagram() -> impl Strategy<Value = Vec<u8>> {
    let frame = (0usize..6, 0u8..=255, 0u8..4, any::<u8>(), proptest::collection::vec(any::<u8>(), 0..40)).prop_map(
        |(m, sys, kind, comp, payload)| {
            let header = MavHeader { system_id: sys as u32, component_id: comp % 3, sequence: 0 };
            let mut out = Vec::new();
            match kind {
                0 => encode_v2(header, &messages()[m], None, &mut out),
                1 => encode_v1(header, &messages()[m], &mut out),
                2 => {
                    let s = Signing::new(SigningKey::from_bytes([5; 32]), 0, false);
                    encode_v2(header, &messages()[m], Some(&s), &mut out)
                }
                _ => encode_raw_v2(header, [0, 24, 42, 47, 77, 253][m] as u32, &payload, &mut out),
            }
            out
        },
    );
    let mutated = (frame.clone(), proptest::collection::vec((any::<u16>(), any::<u8>()), 0..4), any::<u16>()).prop_map(
        |(mut f, flips, cut)| {
            for (at, x) in flips {
                let n = f.len();
                f[at as usize % n] ^= x;
            }
            let keep = f.len() - (cut as usize % 3).min(f.len());
            f.truncate(keep);
            f
        },
    );
    prop_oneof![
        proptest::collection::vec(any::<u8>(), 0..600),
        proptest::collection::vec(prop_oneof![Just(0xFDu8), Just(0xFE), any::<u8>()], 0..600),
        frame.clone(),
        mutated.clone(),
        proptest::collection::vec(prop_oneof![frame, mutated], 1..6).prop_map(|v| v.concat()),
    ]
}

fn addr(i: u8) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], 40_000 + i as u16))
}

fn config() -> IngressConfig {
    IngressConfig {
        name: "fuzz".into(),
        gcs_system: SystemId(255),
        gcs_component: rendezvous::ids::ComponentId(190),
        conflict_silence: Duration::from_millis(300),
        max_datagram: DEFAULT_MAX_DATAGRAM,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn datagrams_from_random_addresses_never_panic_and_obey_identity(
        input in proptest::collection::vec((0u8..4, datagram(), 0u16..400), 1..40),
        with_key in any::<bool>(),
        require in any::<bool>(),
    ) {
        let signing = with_key.then(|| Signing::new(SigningKey::from_bytes([5; 32]), 1, require));
        let mut ing = Ingress::new(config());
        let mut stats = LinkStatus::default();
        let mut now = Instant::now();
        let mut out = Vec::new();
        for (who, bytes, dt) in &input {
            now += Duration::from_millis(*dt as u64);
            let from = addr(*who);
            ing.datagram(now, from, bytes, signing.as_ref(), &mut stats, &mut out);
            for ev in out.drain(..) {
                match ev {
                    IngressEvent::Frame(f) => {
                        let sys = SystemId(f.header.system_id as u8);
                        prop_assert_ne!(sys, SystemId::BROADCAST);
                        prop_assert_eq!(ing.route(sys), Some(from), "delivered from an address it is not routed to");
                    }
                    IngressEvent::Identity { identity, .. } => {
                        if let Some(c) = identity.conflict {
                            prop_assert_ne!(c.kept, c.rival);
                            prop_assert_eq!(identity.address, Some(c.kept));
                        }
                    }
                    IngressEvent::NewVehicle { system, .. } => prop_assert!(system.is_vehicle_id()),
                }
            }
            ing.tick(now, &mut out);
            out.clear();
        }
        prop_assert!(stats.frames_in <= input.iter().map(|(_, b, _)| b.len() as u64 / 8 + 1).sum::<u64>());
    }

    #[test]
    fn the_same_bytes_as_a_stream_never_panic(
        input in proptest::collection::vec(datagram(), 1..30),
        chunk in 1usize..300,
    ) {
        let mut ing = Ingress::new(config());
        let mut stats = LinkStatus::default();
        let mut out = Vec::new();
        let bytes = input.concat();
        for c in bytes.chunks(chunk) {
            ing.stream(Instant::now(), c, None, &mut stats, &mut out);
        }
        prop_assert!(out.iter().all(|e| !matches!(e, IngressEvent::Frame(f) if f.header.system_id == 0)));
        // What a stream carries is accounted for: frames, garbage, unknown messages.
        let mut f = Framer::new();
        f.push(&bytes);
        while f.next(None).is_some() {}
        prop_assert!(f.stats.garbage_bytes <= bytes.len() as u64);
    }

    #[test]
    fn valid_frames_survive_garbage_around_them(
        before in proptest::collection::vec(any::<u8>(), 0..300),
        after in proptest::collection::vec(any::<u8>(), 0..300),
        m in 0usize..6,
        sys in 1u8..=254,
    ) {
        // A frame after garbage is found as long as no false candidate swallows it; with
        // the garbage free of start bytes that is certain.
        let clean = |v: &Vec<u8>| v.iter().map(|&b| if b == 0xFD || b == 0xFE { 0 } else { b }).collect::<Vec<u8>>();
        let mut frame = Vec::new();
        encode_v2(MavHeader { system_id: sys as u32, component_id: 1, sequence: 0 }, &messages()[m], None, &mut frame);
        let dgram = [clean(&before), frame, clean(&after)].concat();
        let mut f = Framer::new();
        let mut n = 0;
        f.decode_datagram(&dgram, None, |d| n += matches!(d, Decoded::Frame(_)) as usize);
        prop_assert_eq!(n, 1);
    }
}
