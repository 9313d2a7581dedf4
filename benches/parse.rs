//! Parse cost of one UDP datagram through the link's framer, per kind of content: random
//! bytes, all 0xFD (MAVLink 2 start bytes), all 0xFE (MAVLink 1 start bytes), valid
//! frames back to back, and a crafted worst case (a plausible MAVLink 2 header every 10
//! bytes, each announcing a 255-byte payload of a known message). Prints the median time
//! per datagram and per KB.
//!
//! `cargo bench --bench parse` (or `cargo run --release --bench parse`).

use mavlink::MavHeader;
use mavlink::dialects::common::*;
use rendezvous::link::codec::{Decoded, Framer, encode_v2};
use std::hint::black_box;
use std::time::{Duration, Instant};

const SIZE: usize = 65_000;

fn random(n: usize, seed: u64) -> Vec<u8> {
    let mut rng = fastrand::Rng::with_seed(seed);
    (0..n).map(|_| rng.u8(..)).collect()
}

fn valid_frames(n: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(n + 300);
    let mut enc = Vec::new();
    let mut seq = 0u8;
    while out.len() < n {
        let msg = MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: seq as u32 * 100,
            lat: -353_632_620,
            lon: 1_491_652_370,
            alt: 584_000,
            relative_alt: 100_000,
            vx: 1000,
            vy: -200,
            vz: 5,
            hdg: 9000,
        });
        encode_v2(MavHeader { system_id: 1, component_id: 1, sequence: seq }, &msg, None, &mut enc);
        seq = seq.wrapping_add(1);
        if out.len() + enc.len() > n {
            break;
        }
        out.extend_from_slice(&enc);
    }
    out
}

/// A MAVLink 2 header (flags 0, GLOBAL_POSITION_INT, 255-byte payload) every 10 bytes:
/// every one is a full candidate whose checksum has to be computed to be refuted.
fn crafted(n: usize) -> Vec<u8> {
    let unit = [0xFD, 0xFF, 0x00, 0x00, 0x01, 0x01, 0x01, 33, 0x00, 0x00];
    unit.iter().copied().cycle().take(n).collect()
}

fn measure(name: &str, data: &[u8]) {
    let mut framer = Framer::new();
    let (mut frames, mut rejected) = (0usize, 0usize);
    framer.decode_datagram(data, None, |d| match d {
        Decoded::Frame(_) => frames += 1,
        Decoded::Rejected(_) => rejected += 1,
    });
    let mut samples = Vec::new();
    let budget = Instant::now();
    while samples.len() < 15 || (budget.elapsed() < Duration::from_millis(300) && samples.len() < 2000) {
        let t = Instant::now();
        let mut n = 0usize;
        framer.decode_datagram(black_box(data), None, |d| n += matches!(d, Decoded::Frame(_)) as usize);
        samples.push(t.elapsed());
        black_box(n);
    }
    samples.sort();
    let median = samples[samples.len() / 2];
    let per_kb = median.as_secs_f64() * 1e9 / (data.len() as f64 / 1024.0);
    println!(
        "{name:<34} {:>7} B  {:>10.1} us/datagram  {:>9.0} ns/KB  ({frames} frames, {rejected} rejected)",
        data.len(),
        median.as_secs_f64() * 1e6,
        per_kb
    );
}

fn main() {
    // `cargo bench` passes --bench; any other argument is a filter we do not need.
    println!("parse cost of one datagram (median of repeated runs)");
    measure("random bytes", &random(SIZE, 7));
    measure("all 0xFD", &vec![0xFD; SIZE]);
    measure("all 0xFE", &vec![0xFE; SIZE]);
    measure("valid frames (GLOBAL_POSITION_INT)", &valid_frames(SIZE));
    measure("crafted headers every 10 bytes", &crafted(SIZE));
    let mut one = Vec::new();
    encode_v2(
        MavHeader { system_id: 1, component_id: 1, sequence: 0 },
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA::DEFAULT),
        None,
        &mut one,
    );
    measure("one HEARTBEAT frame", &one);
}
