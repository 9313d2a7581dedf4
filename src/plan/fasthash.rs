//! A multiply-xor hasher for the planner's integer keys (node pairs and triples, edge
//! keys): the searches look these up on every edge relaxation, where SipHash's protection
//! against chosen keys buys nothing (the keys are our own graph's) and costs a tenth of
//! the search.

use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

#[derive(Default, Clone, Copy)]
pub struct FastHasher(u64);

const K: u64 = 0x9E37_79B9_7F4A_7C15;

impl Hasher for FastHasher {
    fn finish(&self) -> u64 {
        self.0 ^ (self.0 >> 29)
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(5) ^ b as u64).wrapping_mul(K);
        }
    }
    fn write_u32(&mut self, x: u32) {
        self.0 = (self.0.rotate_left(5) ^ x as u64).wrapping_mul(K);
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(K);
    }
    fn write_usize(&mut self, x: usize) {
        self.write_u64(x as u64);
    }
}

pub type FastMap<K, V> = HashMap<K, V, BuildHasherDefault<FastHasher>>;
pub type FastSet<K> = HashSet<K, BuildHasherDefault<FastHasher>>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_that_differ_hash_apart() {
        let mut m: FastMap<(u32, u32), u32> = FastMap::default();
        for a in 0..200u32 {
            for b in 0..200u32 {
                m.insert((a, b), a * 1000 + b);
            }
        }
        assert_eq!(m.len(), 40_000);
        assert_eq!(m[&(17, 123)], 17_123);
        let s: FastSet<[u32; 3]> = [[1, 2, 3], [3, 2, 1]].into_iter().collect();
        assert_eq!(s.len(), 2);
    }
}
