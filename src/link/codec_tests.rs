//! Tests of the codec: framing, lenient decoding, garbage, signing.

use super::*;
use crate::link::signing::{Signing, SigningKey};

fn hb() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 10,
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn header(sys: u32) -> MavHeader {
    MavHeader { system_id: sys, component_id: 1, sequence: 7 }
}

fn decode_all(f: &mut Framer, s: Option<&Signing>) -> Vec<Decoded> {
    std::iter::from_fn(|| f.next(s)).collect()
}

fn frames_of_datagram(bytes: &[u8]) -> (Vec<Frame>, Vec<Reject>, FramerStats) {
    let mut f = Framer::new();
    let (mut frames, mut rejects) = (Vec::new(), Vec::new());
    f.decode_datagram(bytes, None, |d| match d {
        Decoded::Frame(fr) => frames.push(fr),
        Decoded::Rejected(r) => rejects.push(r),
    });
    (frames, rejects, f.stats)
}

#[test]
fn checksum_is_mavlinks() {
    let mut x = 12345u32;
    for n in [0usize, 1, 9, 100, 255] {
        let data: Vec<u8> = (0..n)
            .map(|_| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                (x >> 16) as u8
            })
            .collect();
        assert_eq!(checksum(&data, 50), mavlink::calculate_crc(&data, 50));
    }
}

#[test]
fn message_table_knows_lengths_and_crc_extras() {
    let hb = message_info(0).unwrap();
    assert_eq!((hb.crc_extra, hb.max_len), (50, 9));
    assert_eq!(message_info(1).unwrap().max_len, 43, "SYS_STATUS with its extensions");
    assert_eq!(message_info(42).unwrap().max_len, 18, "MISSION_CURRENT with its extensions");
    assert_eq!(message_info(254).unwrap().max_len, 9, "DEBUG");
    assert!(message_info(0xFDFDFD).is_none() && message_info(150).is_none());
}

#[test]
fn v1_and_v2_frames_split_across_pushes_with_garbage() {
    let mut a = Vec::new();
    encode_v2(header(3), &hb(), None, &mut a);
    let mut b = Vec::new();
    encode_v1(header(4), &hb(), &mut b);
    let mut stream = vec![0x00, 0x11, 0x42];
    stream.extend_from_slice(&a);
    stream.extend_from_slice(&b);
    let mut f = Framer::new();
    let mut got = Vec::new();
    for chunk in stream.chunks(5) {
        f.push(chunk);
        got.extend(decode_all(&mut f, None));
    }
    let frames: Vec<_> = got
        .iter()
        .filter_map(|d| match d {
            Decoded::Frame(fr) => Some((fr.header.system_id, fr.version)),
            _ => None,
        })
        .collect();
    assert_eq!(frames, vec![(3, MavlinkVersion::V2), (4, MavlinkVersion::V1)]);
    assert_eq!(f.stats.garbage_bytes, 3);
}

#[test]
fn datagram_with_truncated_candidate_still_yields_later_frames() {
    let mut a = Vec::new();
    encode_v2(header(3), &hb(), None, &mut a);
    let mut dgram = vec![0xFD, 0xFF];
    dgram.extend_from_slice(&a);
    dgram.extend_from_slice(&a);
    let (frames, _, stats) = frames_of_datagram(&dgram);
    assert_eq!(frames.len(), 2);
    assert_eq!(stats.garbage_bytes, 2);
}

#[test]
fn corrupted_frame_is_rejected_not_delivered() {
    let mut a = Vec::new();
    encode_v2(header(3), &hb(), None, &mut a);
    a[12] ^= 0xFF;
    let mut f = Framer::new();
    f.push(&a);
    let got = decode_all(&mut f, None);
    assert!(got.iter().all(|d| matches!(d, Decoded::Rejected(Reject::Crc))), "{got:?}");
}

#[test]
fn runs_of_start_bytes_are_garbage_without_checksums() {
    for stx in [0xFD, 0xFE] {
        let (frames, rejects, stats) = frames_of_datagram(&vec![stx; 65_000]);
        assert!(frames.is_empty() && rejects.is_empty(), "{rejects:?}");
        assert_eq!(stats.garbage_bytes, 65_000);
        assert_eq!(stats.budget_exhausted, 0);
    }
}

#[test]
fn crafted_candidates_run_out_of_budget_and_later_frames_are_still_found_in_streams() {
    // A plausible header (GLOBAL_POSITION_INT, 255-byte payload) every 10 bytes.
    let unit = [0xFD, 0xFF, 0x00, 0x00, 0x01, 0x01, 0x01, 33, 0x00, 0x00];
    let garbage: Vec<u8> = unit.iter().copied().cycle().take(20_000).collect();
    let (_, rejects, stats) = frames_of_datagram(&garbage);
    assert!(stats.budget_exhausted == 1 && !rejects.is_empty());
    // At most the budget was spent on checksums: rejected candidates x frame length.
    assert!(rejects.len() * (10 + 255 + 2) <= RESYNC_BUDGET_FACTOR * garbage.len());
    assert_eq!(stats.garbage_bytes as usize, garbage.len());
    // On a stream, the budget comes back with new bytes: a frame after the burst is read.
    let mut f = Framer::new();
    f.push(&garbage);
    let _ = decode_all(&mut f, None);
    assert!(f.stats.budget_exhausted > 0);
    // The last crafted candidates wait for bytes; enough zeros refute them.
    f.push(&[0u8; MAX_FRAME_LEN]);
    let _ = decode_all(&mut f, None);
    let mut a = Vec::new();
    encode_v2(header(3), &hb(), None, &mut a);
    f.push(&a);
    let got = decode_all(&mut f, None);
    assert!(got.iter().any(|d| matches!(d, Decoded::Frame(_))), "{got:?}");
}

#[test]
fn unknown_message_ids_are_skipped_whole() {
    // A message id of another dialect (ArduPilot's 150) with 0xFD bytes in its payload,
    // then a heartbeat in the same datagram.
    let mut other = Vec::new();
    encode_raw_v2(header(3), 150, &[0xFD; 40], &mut other);
    let mut a = Vec::new();
    encode_v2(header(3), &hb(), None, &mut a);
    let dgram = [other.clone(), a.clone()].concat();
    let (frames, rejects, stats) = frames_of_datagram(&dgram);
    assert_eq!((frames.len(), rejects.len()), (1, 0));
    assert_eq!((stats.unknown_messages, stats.garbage_bytes), (1, 0));
    let (frames, _, stats) = frames_of_datagram(&other);
    assert_eq!((frames.len(), stats.unknown_messages), (0, 1));
}

#[test]
fn unknown_incompatibility_flags_are_not_frames() {
    let mut a = Vec::new();
    encode_v2(header(3), &hb(), None, &mut a);
    a[2] = 0x02; // the `mavlink` crate's 32-bit sysid extension: not MAVLink
    let (frames, rejects, _) = frames_of_datagram(&a);
    assert!(frames.is_empty() && rejects.is_empty());
}

/// HEARTBEAT of system 7 with `type` 99 and `system_status` 255 (custom_mode 10,
/// autopilot 3, base_mode 0x81), exactly as pymavlink 2.4 packs it.
pub(crate) const HEARTBEAT_TYPE_99: [u8; 21] = [
    0xFD, 0x09, 0x00, 0x00, 0x00, 0x07, 0x01, 0x00, 0x00, 0x00, 0x0A, 0x00, 0x00, 0x00, 0x63, 0x03, 0x81, 0xFF, 0x03,
    0x1D, 0x49,
];

#[test]
fn heartbeat_with_unknown_enum_values_is_decoded_leniently() {
    let bytes = HEARTBEAT_TYPE_99;
    let mut ours = Vec::new();
    encode_raw_v2(MavHeader { system_id: 7, component_id: 1, sequence: 0 }, 0, &bytes[10..19], &mut ours);
    assert_eq!(ours, bytes, "our raw encoder agrees with pymavlink");
    // The crate itself refuses it.
    assert!(MavMessage::parse(MavlinkVersion::V2, 0, &bytes[10..19]).is_err());
    let (frames, rejects, stats) = frames_of_datagram(&bytes);
    assert!(rejects.is_empty(), "{rejects:?}");
    let f = &frames[0];
    assert_eq!(f.header.system_id, 7);
    assert_eq!(f.unknown_value("type"), Some(99));
    assert_eq!(f.unknown_value("system_status"), Some(255));
    assert_eq!(f.unknown_value("autopilot"), None);
    let MavMessage::HEARTBEAT(h) = &f.msg else { panic!("{:?}", f.msg) };
    assert_eq!((h.custom_mode, h.autopilot), (10, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA));
    assert_eq!(h.mavtype, MavType::MAV_TYPE_GENERIC, "stand-in");
    assert_eq!(stats.lenient, 1);
}

#[test]
fn lenient_decoding_of_truncated_payloads_and_refusals() {
    // GPS_RAW_INT with fix_type 42; MAVLink 2 trims trailing zeros, so the payload ends there.
    let mut p = vec![0u8; 29];
    p[8..12].copy_from_slice(&(-353_632_620i32).to_le_bytes());
    p[28] = 42;
    let mut b = Vec::new();
    encode_raw_v2(header(3), 24, &p, &mut b);
    let (frames, _, _) = frames_of_datagram(&b);
    assert_eq!(frames[0].unknown_value("fix_type"), Some(42));
    let MavMessage::GPS_RAW_INT(g) = &frames[0].msg else { panic!() };
    assert_eq!(g.lat, -353_632_620);
    // STATUSTEXT of severity 9, COMMAND_ACK result 200 for a known command.
    let mut t = vec![9u8];
    t.extend_from_slice(b"hello");
    encode_raw_v2(header(3), 253, &t, &mut b);
    let (frames, _, _) = frames_of_datagram(&b);
    assert_eq!(frames[0].unknown_value("severity"), Some(9));
    encode_raw_v2(header(3), 77, &[176, 0, 200], &mut b);
    let (frames, _, _) = frames_of_datagram(&b);
    let MavMessage::COMMAND_ACK(a) = &frames[0].msg else { panic!() };
    assert_eq!((a.command, a.result), (MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_FAILED));
    assert_eq!(frames[0].unknown_value("result"), Some(200));
    // A COMMAND_ACK for a command the dialect does not know is still refused.
    encode_raw_v2(header(3), 77, &[0xFF, 0xFF, 0], &mut b);
    let (frames, rejects, _) = frames_of_datagram(&b);
    assert!(frames.is_empty() && rejects == [Reject::Decode]);
}

#[test]
fn signing_accepts_good_rejects_unsigned_bad_and_replayed() {
    let key = SigningKey::from_bytes([7; 32]);
    let tx = Signing::new(key.clone(), 1, true);
    let rx = Signing::new(key, 2, true);
    let other = Signing::new(SigningKey::from_bytes([8; 32]), 1, true);
    let mut good = Vec::new();
    encode_v2(header(3), &hb(), Some(&tx), &mut good);
    let mut unsigned = Vec::new();
    encode_v2(header(3), &hb(), None, &mut unsigned);
    let mut bad = Vec::new();
    encode_v2(header(3), &hb(), Some(&other), &mut bad);
    let mut v1 = Vec::new();
    encode_v1(header(3), &hb(), &mut v1);
    let mut f = Framer::new();
    for bytes in [&good, &unsigned, &bad, &v1, &good] {
        f.push(bytes);
    }
    let got: Vec<_> = decode_all(&mut f, Some(&rx))
        .into_iter()
        .map(|d| match d {
            Decoded::Frame(fr) => Ok(fr.signed),
            Decoded::Rejected(r) => Err(r),
        })
        .collect();
    assert_eq!(
        got,
        vec![
            Ok(true),
            Err(Reject::Unsigned),
            Err(Reject::BadSignature),
            Err(Reject::Unsigned),
            Err(Reject::BadSignature)
        ]
    );
}
