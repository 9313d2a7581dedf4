// Reads hex MAVLink 2 frames (one per line) and parses each with mavlink 0.21 (common):
// prints "OK sysid compid <message>" or "ERR <error>".
use mavlink::dialects::common::MavMessage;
use mavlink::{MavlinkReader, MavlinkVersion};
use std::io::{BufRead, Cursor};

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

fn main() {
    // stdin: "parse HEX" -> prints OK <debug> or ERR ; "write NAME" -> prints hex frames
    let stdin = std::io::stdin();
    let mut ok = 0;
    let mut bad = 0;
    for line in stdin.lock().lines() {
        let line = line.unwrap();
        let bytes = unhex(line.trim());
        let mut r = MavlinkReader::new(Cursor::new(bytes));
        match r.read_message::<MavMessage>(MavlinkVersion::V2) {
            Ok((h, m)) => {
                ok += 1;
                println!("OK {} {} {:?}", h.system_id, h.component_id, m);
            }
            Err(e) => {
                bad += 1;
                println!("ERR {:?}", e);
            }
        }
    }
    eprintln!("{} ok, {} rejected", ok, bad);
}
