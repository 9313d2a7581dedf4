//! MAVLink framing: an incremental parser for byte streams and datagrams (MAVLink 1 and 2,
//! signed or not) and a MAVLink 2 encoder. The link owns its sockets and only uses these
//! functions.
//!
//! The parser owns its resynchronisation loop instead of the `mavlink` crate's reader, for
//! two reasons:
//!
//! * **Linear time on garbage.** Refuting a start byte that is not a frame costs a checksum
//!   over up to 280 bytes; done at every 0xFD of a 65 KB datagram of 0xFD that is 18 MB of
//!   checksum per datagram (tens of milliseconds: a cheap denial of service). Here a
//!   candidate is first checked against what a header must look like (MAVLink 2
//!   incompatibility flags other than "signed" are refused, as the specification asks; a
//!   MAVLink 1 payload cannot be longer than its message), and the checksums a datagram
//!   or stream may cost are budgeted at [`RESYNC_BUDGET_FACTOR`] times its length: past
//!   that the rest of the datagram (or the stream's candidates until more bytes arrive)
//!   is skipped as garbage. Valid frames cost one checksum each, so they never reach the
//!   budget. `cargo bench --bench parse` measures it.
//! * **Lenient decoding.** The crate refuses a whole message when one enum field holds a
//!   value its dialect does not know (a newer MAV_TYPE, say). For the messages this GCS
//!   relies on ([`LENIENT`]) such a frame is decoded anyway: the unknown values are kept,
//!   as numbers, in [`Frame::unknown`], and the message carries a neutral stand-in.
//!
//! Message ids the dialect does not know (ArduPilot sends many of its own) cannot be
//! checksummed (their CRC_EXTRA is unknown); a well-formed one, followed by another start
//! byte or the end of the datagram, is skipped whole and counted in
//! [`FramerStats::unknown_messages`] instead of being scanned for start bytes.

use super::signing::Signing;
use crate::wire::UnknownEnum;
use mavlink::dialects::common::*;
use mavlink::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message};
use num_traits::FromPrimitive;
use std::sync::LazyLock;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const IFLAG_SIGNED: u8 = 0x01;
/// MAVLink 1 header: STX, len, seq, sysid, compid, msgid.
const V1_HEADER: usize = 6;
/// MAVLink 2 header: STX, len, incompat, compat, seq, sysid, compid, msgid (3 bytes).
const V2_HEADER: usize = 10;
const CHECKSUM_LEN: usize = 2;
const SIGNATURE_LEN: usize = 13;
/// The largest MAVLink frame: a signed MAVLink 2 frame with a 255-byte payload.
pub const MAX_FRAME_LEN: usize = V2_HEADER + 255 + CHECKSUM_LEN + SIGNATURE_LEN;
/// Checksum bytes a datagram (or a stream, per byte received) may cost, as a multiple of
/// its length. A valid frame costs its own length once; only resynchronising on garbage
/// can exhaust it.
pub const RESYNC_BUDGET_FACTOR: usize = 4;
/// A stream's unused budget is kept up to this many bytes (a long run of good frames does
/// not buy an unbounded burst of garbage later).
const STREAM_CREDIT_CAP: usize = RESYNC_BUDGET_FACTOR * 65_536;

/// A decoded frame.
#[derive(Debug, Clone)]
pub struct Frame {
    pub header: MavHeader,
    pub version: MavlinkVersion,
    /// MAVLink 2 signature present (and, if the link has a key, verified).
    pub signed: bool,
    /// The message. Where [`Frame::unknown`] lists a field, `msg` holds a stand-in
    /// (`MAV_TYPE_GENERIC`, `MAV_RESULT_FAILED`, ...) and the real number is there.
    pub msg: MavMessage,
    /// Enum values the dialect does not know (empty unless the frame was decoded
    /// leniently).
    pub unknown: Vec<UnknownEnum>,
}

impl Frame {
    /// The number sent in `field` if the dialect did not know it.
    pub fn unknown_value(&self, field: &str) -> Option<u32> {
        self.unknown.iter().find(|u| u.field == field).map(|u| u.value)
    }
}

/// Why a frame was not delivered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// A candidate with a plausible header and a known message id whose checksum is wrong.
    Crc,
    /// Checksum fine but the payload does not decode (an enum value out of range in a
    /// message that is not decoded leniently).
    Decode,
    /// Unsigned frame on a link that requires signing (MAVLink 1 frames included).
    Unsigned,
    /// Signature present but wrong, replayed, or too old.
    BadSignature,
}

/// Result of feeding bytes: frames and rejections, in arrival order.
// Frames are the common case; boxing them would cost an allocation per frame.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum Decoded {
    Frame(Frame),
    Rejected(Reject),
}

/// What the parser skipped, cumulative over its life.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FramerStats {
    /// Bytes that belong to no frame (skipped while resynchronising).
    pub garbage_bytes: u64,
    /// Well-formed frames of message ids the dialect does not know, skipped whole.
    pub unknown_messages: u64,
    /// Frames decoded leniently (unknown enum values kept as numbers).
    pub lenient: u64,
    /// Times the resynchronisation budget ran out (the rest of a datagram, or a stream's
    /// candidates until more bytes came, were skipped unchecked).
    pub budget_exhausted: u64,
}

/// Incremental parser. Feed a byte stream with [`Framer::push`] and take results with
/// [`Framer::next`], or parse one datagram with [`Framer::decode_datagram`].
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
    start: usize,
    credit: usize,
    pub stats: FramerStats,
}

/// One step of the parser at a start byte.
// Like `Decoded`: a frame is the common outcome, boxing it would cost an allocation.
#[allow(clippy::large_enum_variant)]
enum Step {
    /// The candidate is not complete yet (streams only).
    Need,
    /// Not a frame here: skip this many bytes as garbage.
    Garbage(usize),
    /// A frame of a message the dialect does not know: skip it whole.
    Unknown(usize),
    /// A frame (delivered or rejected) of this many bytes.
    Out(Decoded, usize),
    /// A plausible candidate whose checksum is wrong: reported, then skipped one byte
    /// (a frame may start inside it).
    BadCrc,
    /// A checksum would exceed the budget.
    Exhausted,
}

impl Framer {
    pub fn new() -> Self {
        Self::default()
    }

    /// Append bytes of a stream (TCP, serial).
    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 && self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        } else if self.start > 4096 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
        self.credit = (self.credit + RESYNC_BUDGET_FACTOR * bytes.len()).min(STREAM_CREDIT_CAP);
    }

    /// Drop whatever stream bytes are buffered.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.start = 0;
    }

    /// The next frame or rejection of the stream, or `None` when more bytes are needed.
    pub fn next(&mut self, signing: Option<&Signing>) -> Option<Decoded> {
        loop {
            let data = &self.buf[self.start..];
            let Some(pos) = find_stx(data) else {
                self.stats.garbage_bytes += data.len() as u64;
                self.start = self.buf.len();
                return None;
            };
            self.stats.garbage_bytes += pos as u64;
            self.start += pos;
            let data = &self.buf[self.start..];
            match step(data, false, &mut self.credit, signing, &mut self.stats) {
                Step::Need => return None,
                Step::Garbage(n) => {
                    self.stats.garbage_bytes += n as u64;
                    self.start += n;
                }
                Step::Unknown(n) => {
                    self.stats.unknown_messages += 1;
                    self.start += n;
                }
                Step::Out(d, n) => {
                    self.start += n;
                    return Some(d);
                }
                Step::BadCrc => {
                    self.stats.garbage_bytes += 1;
                    self.start += 1;
                    return Some(Decoded::Rejected(Reject::Crc));
                }
                Step::Exhausted => {
                    // Skip this start byte unchecked; later ones are checked again as
                    // soon as more bytes (and with them more budget) arrive.
                    self.stats.budget_exhausted += 1;
                    self.stats.garbage_bytes += 1;
                    self.start += 1;
                }
            }
        }
    }

    /// Decode every frame of one datagram (frames never span datagrams; several may
    /// follow each other, with or without garbage between them).
    pub fn decode_datagram(&mut self, bytes: &[u8], signing: Option<&Signing>, mut f: impl FnMut(Decoded)) {
        let mut credit = RESYNC_BUDGET_FACTOR * bytes.len();
        let mut at = 0;
        while at < bytes.len() {
            let Some(pos) = find_stx(&bytes[at..]) else {
                self.stats.garbage_bytes += (bytes.len() - at) as u64;
                return;
            };
            self.stats.garbage_bytes += pos as u64;
            at += pos;
            match step(&bytes[at..], true, &mut credit, signing, &mut self.stats) {
                // A complete datagram never needs more bytes; were it to, what is left is garbage.
                Step::Need => {
                    self.stats.garbage_bytes += (bytes.len() - at) as u64;
                    return;
                }
                Step::Garbage(n) => {
                    self.stats.garbage_bytes += n as u64;
                    at += n;
                }
                Step::Unknown(n) => {
                    self.stats.unknown_messages += 1;
                    at += n;
                }
                Step::Out(d, n) => {
                    at += n;
                    f(d);
                }
                Step::BadCrc => {
                    self.stats.garbage_bytes += 1;
                    at += 1;
                    f(Decoded::Rejected(Reject::Crc));
                }
                Step::Exhausted => {
                    self.stats.budget_exhausted += 1;
                    self.stats.garbage_bytes += (bytes.len() - at) as u64;
                    return;
                }
            }
        }
    }
}

fn find_stx(data: &[u8]) -> Option<usize> {
    data.iter().position(|&b| b == STX_V1 || b == STX_V2)
}

/// Parse at a start byte (`data[0]` is 0xFD or 0xFE). `complete`: no more bytes will come
/// (a datagram), so a truncated candidate is garbage rather than something to wait for.
fn step(data: &[u8], complete: bool, credit: &mut usize, signing: Option<&Signing>, stats: &mut FramerStats) -> Step {
    let v2 = data[0] == STX_V2;
    let header = if v2 { V2_HEADER } else { V1_HEADER };
    if data.len() < header {
        return if complete { Step::Garbage(1) } else { Step::Need };
    }
    let len = data[1] as usize;
    let (msgid, signed) = if v2 {
        let flags = data[2];
        if flags & !IFLAG_SIGNED != 0 {
            // An incompatibility flag we do not understand: the specification says to
            // drop the frame; in practice it is garbage.
            return Step::Garbage(1);
        }
        (u32::from_le_bytes([data[7], data[8], data[9], 0]), flags & IFLAG_SIGNED != 0)
    } else {
        (data[5] as u32, false)
    };
    let total = header + len + CHECKSUM_LEN + if signed { SIGNATURE_LEN } else { 0 };
    if data.len() < total {
        return if complete { Step::Garbage(1) } else { Step::Need };
    }
    let Some(info) = message_info(msgid) else {
        // A message of another dialect, if the next byte starts a frame too.
        return match data.get(total) {
            None if complete => Step::Unknown(total),
            None => Step::Need,
            Some(&b) if b == STX_V1 || b == STX_V2 => Step::Unknown(total),
            Some(_) => Step::Garbage(1),
        };
    };
    if !v2 && len > info.max_len as usize {
        // MAVLink 1 has no extensions a newer dialect could add: too long is not a frame.
        return Step::Garbage(1);
    }
    if *credit < total {
        return Step::Exhausted;
    }
    *credit -= total;
    let crc_end = header + len;
    let crc = u16::from_le_bytes([data[crc_end], data[crc_end + 1]]);
    if crc != checksum(&data[1..crc_end], info.crc_extra) {
        return Step::BadCrc;
    }
    let bytes = &data[..total];
    let payload = &data[header..crc_end];
    let (version, header) = if v2 {
        if let Some(s) = signing {
            if signed {
                let mut raw = MAVLinkV2MessageRaw::new();
                raw.as_mut_slice()[..total].copy_from_slice(bytes);
                if !s.verify(&raw) {
                    return Step::Out(Decoded::Rejected(Reject::BadSignature), total);
                }
            } else if s.require {
                return Step::Out(Decoded::Rejected(Reject::Unsigned), total);
            }
        }
        (MavlinkVersion::V2, MavHeader { sequence: data[4], system_id: data[5] as u32, component_id: data[6] })
    } else {
        if signing.is_some_and(|s| s.require) {
            return Step::Out(Decoded::Rejected(Reject::Unsigned), total);
        }
        (MavlinkVersion::V1, MavHeader { sequence: data[2], system_id: data[3] as u32, component_id: data[4] })
    };
    let decoded = match MavMessage::parse(version, msgid, payload) {
        Ok(msg) => Decoded::Frame(Frame { header, version, signed, msg, unknown: Vec::new() }),
        Err(_) => match lenient(version, msgid, payload) {
            Some((msg, unknown)) => {
                stats.lenient += 1;
                Decoded::Frame(Frame { header, version, signed, msg, unknown })
            }
            None => Decoded::Rejected(Reject::Decode),
        },
    };
    Step::Out(decoded, total)
}

/// What the parser needs to know about a message id of the dialect.
#[derive(Debug, Clone, Copy)]
struct MessageInfo {
    id: u32,
    crc_extra: u8,
    /// Payload bytes of the message with every extension field.
    max_len: u8,
}

/// Every message of the dialect, indexed by id (up to the largest id the dialect has);
/// derived once from the dialect itself. A direct index: this lookup runs at every start
/// byte of garbage.
static MESSAGES: LazyLock<Vec<Option<MessageInfo>>> = LazyLock::new(|| {
    let known: Vec<MessageInfo> = (0..=u16::MAX as u32)
        .filter_map(|id| {
            let msg = MavMessage::default_message_from_id(id)?;
            Some(MessageInfo { id, crc_extra: MavMessage::extra_crc(id), max_len: encoded_len(&msg) })
        })
        .collect();
    let mut table = vec![None; known.last().map_or(0, |m| m.id as usize + 1)];
    for m in known {
        table[m.id as usize] = Some(m);
    }
    table
});

/// The full payload length of a message (base and extension fields). The generated
/// serialiser writes every field in MAVLink 2 and then reports the length without trailing
/// zeros; what it overwrote in two differently filled buffers is the full length.
fn encoded_len(msg: &MavMessage) -> u8 {
    let mut a = [0xAAu8; 255];
    let mut b = [0x55u8; 255];
    msg.ser(MavlinkVersion::V2, &mut a);
    msg.ser(MavlinkVersion::V2, &mut b);
    let untouched = (0..255).rev().take_while(|&i| a[i] == 0xAA && b[i] == 0x55).count();
    (255 - untouched) as u8
}

fn message_info(id: u32) -> Option<MessageInfo> {
    MESSAGES.get(id as usize).copied().flatten()
}

/// CRC-16/MCRF4XX (MAVLink's X.25 checksum), table-driven.
fn checksum(bytes: &[u8], crc_extra: u8) -> u16 {
    #[inline(always)]
    fn add(crc: u16, b: u8) -> u16 {
        (crc >> 8) ^ CRC_TABLE[(crc as u8 ^ b) as usize]
    }
    let crc = bytes.iter().fold(0xFFFFu16, |crc, &b| add(crc, b));
    add(crc, crc_extra)
}

static CRC_TABLE: [u16; 256] = {
    let mut t = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u16;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { (c >> 1) ^ 0x8408 } else { c >> 1 };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// An enum field that a lenient decode may replace: payload offset, XML name, whether the
/// dialect knows a value, and the stand-in written instead of an unknown one.
struct EnumField {
    offset: usize,
    name: &'static str,
    known: fn(u8) -> bool,
    stand_in: u8,
}

/// The messages decoded even when an enum field holds a value the dialect does not know:
/// those the vehicle state and the mission and command exchanges rely on. Messages of
/// the state without enum fields (GLOBAL_POSITION_INT, VFR_HUD, HOME_POSITION,
/// SYS_STATUS, whose sensor bits are kept as they are) always decode. Not listed, and
/// refused as before: a COMMAND_ACK for a command the dialect does not know, and mission
/// messages of an unknown `mission_type` (neither can be about anything we sent).
pub const LENIENT: &[(&str, u32)] = &[
    ("HEARTBEAT", 0),
    ("GPS_RAW_INT", 24),
    ("MISSION_CURRENT", 42),
    ("MISSION_ACK", 47),
    ("COMMAND_ACK", 77),
    ("STATUSTEXT", 253),
];

fn lenient_fields(msgid: u32) -> &'static [EnumField] {
    match msgid {
        0 => &[
            EnumField { offset: 4, name: "type", known: |v| MavType::from_u8(v).is_some(), stand_in: 0 },
            EnumField { offset: 5, name: "autopilot", known: |v| MavAutopilot::from_u8(v).is_some(), stand_in: 0 },
            EnumField { offset: 7, name: "system_status", known: |v| MavState::from_u8(v).is_some(), stand_in: 0 },
        ],
        24 => &[EnumField { offset: 28, name: "fix_type", known: |v| GpsFixType::from_u8(v).is_some(), stand_in: 0 }],
        42 => &[EnumField {
            offset: 4,
            name: "mission_state",
            known: |v| MissionState::from_u8(v).is_some(),
            stand_in: 0,
        }],
        47 => &[EnumField {
            offset: 2,
            name: "type",
            known: |v| MavMissionResult::from_u8(v).is_some(),
            stand_in: MavMissionResult::MAV_MISSION_ERROR as u8,
        }],
        77 => &[EnumField {
            offset: 2,
            name: "result",
            known: |v| MavResult::from_u8(v).is_some(),
            stand_in: MavResult::MAV_RESULT_FAILED as u8,
        }],
        253 => &[EnumField {
            offset: 0,
            name: "severity",
            known: |v| MavSeverity::from_u8(v).is_some(),
            stand_in: MavSeverity::MAV_SEVERITY_DEBUG as u8,
        }],
        _ => &[],
    }
}

/// Decode a payload the dialect refused, with stand-ins for unknown enum values.
fn lenient(version: MavlinkVersion, msgid: u32, payload: &[u8]) -> Option<(MavMessage, Vec<UnknownEnum>)> {
    let fields = lenient_fields(msgid);
    if fields.is_empty() {
        return None;
    }
    // MAVLink 2 truncates trailing zeros: pad back to the full length.
    let mut buf = [0u8; 255];
    buf[..payload.len()].copy_from_slice(payload);
    let mut unknown = Vec::new();
    for f in fields {
        let v = buf[f.offset];
        if !(f.known)(v) {
            unknown.push(UnknownEnum { field: f.name, value: v as u32 });
            buf[f.offset] = f.stand_in;
        }
    }
    if unknown.is_empty() {
        return None;
    }
    // Zero (the padding) is a known value of every listed field, so nothing was written
    // past the payload.
    MavMessage::parse(version, msgid, &buf[..payload.len()]).ok().map(|m| (m, unknown))
}

/// Serialise `msg` as a MAVLink 2 frame, signed when the link has a key.
pub fn encode_v2(header: MavHeader, msg: &MavMessage, signing: Option<&Signing>, out: &mut Vec<u8>) {
    let mut raw = MAVLinkV2MessageRaw::new();
    match signing {
        Some(s) if s.sign_outgoing => {
            raw.serialize_message_for_signing(header, msg);
            s.sign(&mut raw);
        }
        _ => raw.serialize_message(header, msg),
    }
    out.clear();
    out.extend_from_slice(raw.raw_bytes());
}

/// Serialise as MAVLink 1 (only for test peers that emulate old autopilots).
pub fn encode_v1(header: MavHeader, msg: &MavMessage, out: &mut Vec<u8>) {
    let mut raw = MAVLinkV1MessageRaw::new();
    raw.serialize_message(header, msg);
    out.clear();
    out.extend_from_slice(raw.raw_bytes());
}

/// An unsigned MAVLink 2 frame of any payload, checksummed with the dialect's CRC_EXTRA of
/// `msgid` (0 if unknown): for tests and tools that need frames the dialect would refuse
/// to build, such as enum values it does not know.
pub fn encode_raw_v2(header: MavHeader, msgid: u32, payload: &[u8], out: &mut Vec<u8>) {
    assert!(payload.len() <= 255, "a MAVLink payload is at most 255 bytes");
    out.clear();
    out.push(STX_V2);
    out.push(payload.len() as u8);
    out.extend_from_slice(&[0, 0, header.sequence, header.system_id as u8, header.component_id]);
    out.extend_from_slice(&msgid.to_le_bytes()[..3]);
    out.extend_from_slice(payload);
    let extra = message_info(msgid).map_or(0, |i| i.crc_extra);
    let crc = checksum(&out[1..], extra);
    out.extend_from_slice(&crc.to_le_bytes());
}

#[cfg(test)]
#[path = "codec_tests.rs"]
pub(crate) mod tests;
