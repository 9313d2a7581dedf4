//! MAVLink 2 message signing per link: a 32-byte secret key read from a file (raw bytes
//! or 64 hex digits), outgoing frames signed, incoming signatures verified with the
//! `mavlink` crate's SHA-256/48 implementation (timestamps checked per stream).

use mavlink::{MAVLinkV2MessageRaw, SigningConfig, SigningData};
use std::fmt;
use std::path::Path;

/// A MAVLink 2 signing secret. `Debug` never prints the key.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; 32]);

impl fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("SigningKey(..)")
    }
}

#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    #[error("{path}: signing key: {source}")]
    Read { path: String, source: crate::input::ReadError },
    #[error("{path}: a signing key is 32 raw bytes or 64 hex digits (found {found} bytes)")]
    Format { path: String, found: usize },
}

impl SigningKey {
    pub fn from_bytes(bytes: [u8; 32]) -> Self {
        SigningKey(bytes)
    }

    /// Parse file contents: exactly 32 bytes, or 64 hex digits (surrounding whitespace and
    /// a leading byte order mark ok).
    pub fn parse(contents: &[u8]) -> Option<Self> {
        if let Ok(b) = <[u8; 32]>::try_from(contents) {
            // 32 bytes that are all hex digits cannot be told apart from half a hex key;
            // treat exactly-32-byte files as raw, as MAVProxy's `signing` module writes them.
            return Some(SigningKey(b));
        }
        let text = std::str::from_utf8(contents).ok()?.trim_start_matches('\u{feff}').trim();
        if text.len() != 64 {
            return None;
        }
        let mut out = [0u8; 32];
        for (i, o) in out.iter_mut().enumerate() {
            *o = u8::from_str_radix(text.get(2 * i..2 * i + 2)?, 16).ok()?;
        }
        Some(SigningKey(out))
    }

    /// Read a key file: a regular file of at most [`crate::input::MAX_SECRET_BYTES`].
    pub fn load(path: &Path) -> Result<Self, KeyError> {
        let p = path.display().to_string();
        let bytes = crate::input::read_bytes_within(path, crate::input::MAX_SECRET_BYTES)
            .map_err(|source| KeyError::Read { path: p.clone(), source })?;
        Self::parse(&bytes).ok_or(KeyError::Format { path: p, found: bytes.len() })
    }
}

/// Signing state of one link.
pub struct Signing {
    data: SigningData,
    /// Reject unsigned frames (MAVLink 1 included). Badly signed frames are always rejected.
    pub require: bool,
    pub sign_outgoing: bool,
}

impl fmt::Debug for Signing {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Signing").field("require", &self.require).field("sign_outgoing", &self.sign_outgoing).finish()
    }
}

impl Signing {
    /// `link_id` goes into every outgoing signature; `require` rejects unsigned input.
    pub fn new(key: SigningKey, link_id: u8, require: bool) -> Self {
        let cfg = SigningConfig::new(key.0, link_id, true, !require);
        Signing { data: SigningData::from_config(cfg), require, sign_outgoing: true }
    }

    /// Verify a signed frame (signature and timestamp monotonic per stream).
    pub fn verify(&self, raw: &MAVLinkV2MessageRaw) -> bool {
        self.data.verify_signature(raw)
    }

    /// Fill in the signature of a frame serialised with the signed flag set.
    pub fn sign(&self, raw: &mut MAVLinkV2MessageRaw) {
        self.data.sign_message(raw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_from_raw_or_hex() {
        assert_eq!(SigningKey::parse(&[1u8; 32]), Some(SigningKey([1; 32])));
        let hex = "0a".repeat(32) + "\n";
        assert_eq!(SigningKey::parse(hex.as_bytes()), Some(SigningKey([10; 32])));
        let bom = format!("\u{feff}{}\r\n", "0a".repeat(32));
        assert_eq!(SigningKey::parse(bom.as_bytes()), Some(SigningKey([10; 32])));
        assert_eq!(SigningKey::parse(b"short"), None);
        assert_eq!(SigningKey::parse("zz".repeat(32).as_bytes()), None);
        assert_eq!(format!("{:?}", SigningKey([1; 32])), "SigningKey(..)");
    }
}
