//! MAVLink framing: an incremental parser for byte streams and datagrams (MAVLink 1 and 2,
//! signed or not) and a MAVLink 2 encoder, built on the `mavlink` crate's raw-frame and
//! message (de)serialisation. The link owns its sockets and only uses these functions.

use super::signing::Signing;
use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message};

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const IFLAG_SIGNED: u8 = 0x01;
const IFLAG_SYSID32: u8 = 0x02;
const SIGNATURE_LEN: usize = 13;

/// A decoded frame.
#[derive(Debug, Clone)]
pub struct Frame {
    pub header: MavHeader,
    pub version: MavlinkVersion,
    /// MAVLink 2 signature present (and, if the link has a key, verified).
    pub signed: bool,
    pub msg: MavMessage,
}

/// Why a frame was not delivered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// Bad CRC or a message id this dialect does not know (its CRC_EXTRA is unknown).
    Crc,
    /// CRC fine but the payload does not decode (e.g. an enum value out of range).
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

/// Incremental parser. Feed bytes with [`Framer::push`], take results with [`Framer::next`].
/// Garbage between frames is skipped; a bad frame costs one byte of resynchronisation.
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
    start: usize,
}

impl Framer {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 && self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        } else if self.start > 4096 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Drop whatever is buffered (used per UDP datagram: frames never span datagrams).
    pub fn clear(&mut self) {
        self.buf.clear();
        self.start = 0;
    }

    /// The next frame or rejection, or `None` when more bytes are needed.
    pub fn next(&mut self, signing: Option<&Signing>) -> Option<Decoded> {
        self.next_inner(signing, false)
    }

    /// Like [`Framer::next`] but the buffer is complete (one datagram): a truncated
    /// candidate is skipped instead of waited for.
    fn next_inner(&mut self, signing: Option<&Signing>, complete: bool) -> Option<Decoded> {
        loop {
            let data = &self.buf[self.start..];
            let pos = data.iter().position(|&b| b == STX_V1 || b == STX_V2)?;
            self.start += pos;
            let data = &self.buf[self.start..];
            if data.len() < 2 {
                return self.skip_if(complete);
            }
            let len = data[1] as usize;
            let total = if data[0] == STX_V1 {
                6 + len + 2
            } else {
                if data.len() < 3 {
                    return self.skip_if(complete);
                }
                let iflags = data[2];
                let hdr = if iflags & IFLAG_SYSID32 != 0 { 13 } else { 10 };
                hdr + len + 2 + if iflags & IFLAG_SIGNED != 0 { SIGNATURE_LEN } else { 0 }
            };
            if data.len() < total {
                if complete {
                    self.start += 1;
                    continue;
                }
                return None;
            }
            match decode_one(&data[..total], signing) {
                Some(d) => {
                    self.start += total;
                    return Some(d);
                }
                None => {
                    // Not a frame at this STX (CRC mismatch): resynchronise one byte later,
                    // but report the CRC failure once a full candidate has been seen.
                    self.start += 1;
                    return Some(Decoded::Rejected(Reject::Crc));
                }
            }
        }
    }
}

impl Framer {
    fn skip_if(&mut self, complete: bool) -> Option<Decoded> {
        if complete {
            self.start = self.buf.len();
        }
        None
    }

    /// Decode every frame of one datagram (frames never span datagrams).
    pub fn decode_datagram(&mut self, bytes: &[u8], signing: Option<&Signing>, mut f: impl FnMut(Decoded)) {
        self.clear();
        self.buf.extend_from_slice(bytes);
        while let Some(d) = self.next_inner(signing, true) {
            f(d);
        }
    }
}

/// Decode one complete candidate frame. `None` = CRC mismatch (maybe not a frame at all).
fn decode_one(bytes: &[u8], signing: Option<&Signing>) -> Option<Decoded> {
    if bytes[0] == STX_V1 {
        let mut raw = MAVLinkV1MessageRaw::new();
        raw.as_mut_slice()[..bytes.len()].copy_from_slice(bytes);
        if !raw.has_valid_crc::<MavMessage>() {
            return None;
        }
        if signing.is_some_and(|s| s.require) {
            return Some(Decoded::Rejected(Reject::Unsigned));
        }
        let header =
            MavHeader { system_id: raw.system_id() as u32, component_id: raw.component_id(), sequence: raw.sequence() };
        return Some(match MavMessage::parse(MavlinkVersion::V1, raw.message_id() as u32, raw.payload()) {
            Ok(msg) => Decoded::Frame(Frame { header, version: MavlinkVersion::V1, signed: false, msg }),
            Err(_) => Decoded::Rejected(Reject::Decode),
        });
    }
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.as_mut_slice()[..bytes.len()].copy_from_slice(bytes);
    if !raw.has_valid_crc::<MavMessage>() {
        return None;
    }
    let signed = raw.incompatibility_flags() & IFLAG_SIGNED != 0;
    if let Some(s) = signing {
        if signed {
            if !s.verify(&raw) {
                return Some(Decoded::Rejected(Reject::BadSignature));
            }
        } else if s.require {
            return Some(Decoded::Rejected(Reject::Unsigned));
        }
    }
    let header = MavHeader { system_id: raw.system_id(), component_id: raw.component_id(), sequence: raw.sequence() };
    Some(match MavMessage::parse(MavlinkVersion::V2, raw.message_id(), raw.payload()) {
        Ok(msg) => Decoded::Frame(Frame { header, version: MavlinkVersion::V2, signed, msg }),
        Err(_) => Decoded::Rejected(Reject::Decode),
    })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::signing::{Signing, SigningKey};
    use mavlink::dialects::common::*;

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
    }

    #[test]
    fn datagram_with_truncated_candidate_still_yields_later_frames() {
        let mut a = Vec::new();
        encode_v2(header(3), &hb(), None, &mut a);
        let mut dgram = vec![0xFD, 0xFF];
        dgram.extend_from_slice(&a);
        dgram.extend_from_slice(&a);
        let mut f = Framer::new();
        let mut n = 0;
        f.decode_datagram(&dgram, None, |d| n += matches!(d, Decoded::Frame(_)) as usize);
        assert_eq!(n, 2);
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
}
