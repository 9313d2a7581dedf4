//! Print a generated field (issue 23's families) as a mission file that `rendezvous plan`
//! reads:
//!
//! ```text
//! cargo run --release --features test-util --example gen_field -- city 7 > /tmp/city7.toml
//! ```

use rendezvous::testkit::{Family, family_field, mission_toml};
use std::process::ExitCode;

const USAGE: &str = "usage: gen_field FAMILY SEED (FAMILY: paper, d200, d1000, d5000, city, climb, descend)";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [family, seed] = args.as_slice() else {
        eprintln!("{USAGE}");
        return ExitCode::from(2);
    };
    let family: Family = match family.parse() {
        Ok(f) => f,
        Err(e) => {
            eprintln!("gen_field: {e}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    let Ok(seed) = seed.parse::<u64>() else {
        eprintln!("gen_field: the seed must be a whole number in 0..=18446744073709551615, got \"{seed}\"\n{USAGE}");
        return ExitCode::from(2);
    };
    match mission_toml(&family_field(family, seed)) {
        Ok(text) => {
            print!("{text}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("gen_field: {e}");
            ExitCode::FAILURE
        }
    }
}
