//! The run key: every message of a run carries a keyed MAC, so that a stranger who
//! reaches a run's network can neither stop nor alter it.
//!
//! A run's processes share a secret [`RunKey`] of 32 random bytes, handed to them by
//! whoever starts the run (`asesim run` passes a fresh one to its children in the
//! environment variable [`KEY_ENV`]; a deployment names a key file). Every message on
//! the wire is the envelope followed by a seal of [`SEAL_LEN`] bytes:
//!
//! | offset | size | field                                                              |
//! |--------|------|--------------------------------------------------------------------|
//! | 0      | n    | the envelope (crate docs)                                          |
//! | n      | 8    | `seq`: u64 little-endian, strictly increasing per key expression    |
//! | n + 8  | 16   | `tag`: the first 16 bytes of HMAC-SHA256(key, K \|\| 0x00 \|\| envelope \|\| seq) |
//!
//! where K is the message's zenoh key expression in UTF-8 (so a message cannot be
//! moved to another key). A receiver drops a message whose tag does not verify, and
//! one whose `seq` is not above the last it accepted on that key (a replay); both are
//! counted and logged by the node, never a reason to stop the run. Only a message that
//! passes both is decoded, so a member of the run that sends a bad message still
//! stops it.
//!
//! ```
//! use msgs::{RunKey, SEAL_LEN};
//! let key = RunKey::from_hex(&"ab".repeat(32)).unwrap();
//! let mut msg = b"envelope bytes".to_vec();
//! key.seal("asesim/run/data/a/x/1", 7, &mut msg);
//! assert_eq!(msg.len(), 14 + SEAL_LEN);
//! let (body, seq) = key.open("asesim/run/data/a/x/1", &msg).unwrap();
//! assert_eq!((body, seq), (&b"envelope bytes"[..], 7));
//! assert!(key.open("asesim/run/data/b/x/1", &msg).is_err());
//! ```

use hmac::{Hmac, Mac};
use sha2::Sha256;

type HmacSha256 = Hmac<Sha256>;

/// The environment variable that carries a run key as 64 hex digits.
pub const KEY_ENV: &str = "ASESIM_RUN_KEY";
/// Bytes the seal adds to every message: the sequence number and the tag.
pub const SEAL_LEN: usize = 8 + TAG_LEN;
const TAG_LEN: usize = 16;
/// Bytes of key material.
pub const KEY_LEN: usize = 32;

/// Why a message or a key was refused.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum AuthError {
    #[error("message of {0} bytes is shorter than its seal ({SEAL_LEN} bytes)")]
    TooShort(usize),
    #[error("the message's tag does not verify under this run's key")]
    BadTag,
    #[error("a run key is {KEY_LEN} bytes written as 64 hex digits; {0}")]
    BadKey(String),
    #[error("cannot draw a random run key from the system: {0}")]
    Random(String),
}

/// A run's secret. Its `Debug` shows no key material.
#[derive(Clone)]
pub struct RunKey {
    raw: [u8; KEY_LEN],
    /// The HMAC with the key's pads absorbed: cloned for each message.
    mac: HmacSha256,
}

impl std::fmt::Debug for RunKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RunKey(..)")
    }
}

impl RunKey {
    fn from_raw(raw: [u8; KEY_LEN]) -> Self {
        // A key shorter than SHA-256's 64-byte block is zero-padded to it (RFC 2104):
        // the padded key is the same HMAC key, given in the type's block size.
        let mut block = [0u8; 64];
        block[..KEY_LEN].copy_from_slice(&raw);
        let mac = <HmacSha256 as hmac::digest::KeyInit>::new(&block.into());
        Self { raw, mac }
    }

    /// A fresh key from the operating system's random source.
    pub fn generate() -> Result<Self, AuthError> {
        use ring::rand::SecureRandom;
        let mut raw = [0u8; KEY_LEN];
        ring::rand::SystemRandom::new()
            .fill(&mut raw)
            .map_err(|e| AuthError::Random(e.to_string()))?;
        Ok(Self::from_raw(raw))
    }

    /// A key from its 64 hex digits (surrounding white space ignored, so that a key
    /// file may end in a newline).
    pub fn from_hex(text: &str) -> Result<Self, AuthError> {
        let t = text.trim();
        if t.len() != 2 * KEY_LEN {
            return Err(AuthError::BadKey(format!("got {} characters", t.len())));
        }
        let mut raw = [0u8; KEY_LEN];
        for (i, b) in raw.iter_mut().enumerate() {
            let digits = t.get(2 * i..2 * i + 2).unwrap_or("");
            *b = u8::from_str_radix(digits, 16)
                .map_err(|_| AuthError::BadKey(format!("'{digits}' is not a hex byte")))?;
        }
        Ok(Self::from_raw(raw))
    }

    /// The key as 64 lower-case hex digits (for [`KEY_ENV`] or a key file).
    pub fn to_hex(&self) -> String {
        self.raw.iter().map(|b| format!("{b:02x}")).collect()
    }

    fn mac(&self, key_expr: &str, body_and_seq: &[u8]) -> HmacSha256 {
        let mut m = self.mac.clone();
        m.update(key_expr.as_bytes());
        m.update(&[0]);
        m.update(body_and_seq);
        m
    }

    /// Appends the seal of `msg` (an envelope) on key `key_expr` with sequence number
    /// `seq`.
    pub fn seal(&self, key_expr: &str, seq: u64, msg: &mut Vec<u8>) {
        msg.extend_from_slice(&seq.to_le_bytes());
        let tag = self.mac(key_expr, msg).finalize().into_bytes();
        msg.extend_from_slice(&tag[..TAG_LEN]);
    }

    /// Verifies a sealed message on key `key_expr`: its envelope and sequence number.
    /// The comparison of tags takes the same time wherever they differ.
    pub fn open<'a>(&self, key_expr: &str, msg: &'a [u8]) -> Result<(&'a [u8], u64), AuthError> {
        let n = msg
            .len()
            .checked_sub(SEAL_LEN)
            .ok_or(AuthError::TooShort(msg.len()))?;
        let (signed, tag) = msg.split_at(n + 8);
        // Constant time: the comparison takes as long wherever the tags differ.
        self.mac(key_expr, signed)
            .verify_truncated_left(tag)
            .map_err(|_| AuthError::BadTag)?;
        let mut seq = [0u8; 8];
        seq.copy_from_slice(&signed[n..]);
        Ok((&signed[..n], u64::from_le_bytes(seq)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: &str = "asesim/r/data/mass_a/state/1";

    /// RFC 4231 test case 2 (key "Jefe"): our HMAC is the standard one, so that a
    /// node in another language (Python's hmac module) computes the same tag.
    #[test]
    fn hmac_sha256_is_rfc_4231() {
        let mut m = HmacSha256::new_from_slice(b"Jefe").unwrap();
        m.update(b"what do ya want for nothing?");
        let tag = m.finalize().into_bytes();
        let hex: String = tag.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(
            hex,
            "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"
        );
    }

    #[test]
    fn seal_layout_and_round_trip() {
        let k = RunKey::from_hex(&"01".repeat(32)).unwrap();
        let mut m = b"abc".to_vec();
        k.seal(K, 0x0102, &mut m);
        assert_eq!(m.len(), 3 + SEAL_LEN);
        assert_eq!(&m[3..11], &0x0102u64.to_le_bytes());
        // The tag by hand: HMAC over key expression, NUL, envelope, seq.
        let mut signed = K.as_bytes().to_vec();
        signed.push(0);
        signed.extend_from_slice(&m[..11]);
        // ring's HMAC, an independent implementation.
        let key = ring::hmac::Key::new(ring::hmac::HMAC_SHA256, &[1u8; 32]);
        let want = ring::hmac::sign(&key, &signed);
        assert_eq!(&m[11..], &want.as_ref()[..16]);
        assert_eq!(k.open(K, &m), Ok((&b"abc"[..], 0x0102)));
    }

    #[test]
    fn every_change_is_refused() {
        let k = RunKey::generate().unwrap();
        let mut m = b"an envelope".to_vec();
        k.seal(K, 5, &mut m);
        for i in 0..m.len() {
            for bit in 0..8 {
                let mut x = m.clone();
                x[i] ^= 1 << bit;
                assert_eq!(k.open(K, &x), Err(AuthError::BadTag), "byte {i} bit {bit}");
            }
        }
        for n in 0..m.len() {
            assert!(k.open(K, &m[..n]).is_err(), "a {n}-byte prefix");
        }
        assert_eq!(
            k.open("asesim/r/data/mass_b/state/1", &m),
            Err(AuthError::BadTag)
        );
        let other = RunKey::generate().unwrap();
        assert_eq!(other.open(K, &m), Err(AuthError::BadTag));
    }

    #[test]
    fn hex_round_trip_and_bad_keys() {
        let k = RunKey::generate().unwrap();
        let back = RunKey::from_hex(&format!("{}\n", k.to_hex())).unwrap();
        assert_eq!(back.raw, k.raw);
        assert!(RunKey::from_hex("abcd").is_err());
        assert!(RunKey::from_hex(&"zz".repeat(32)).is_err());
        assert!(RunKey::from_hex(&"é".repeat(32)).is_err());
        assert_eq!(format!("{k:?}"), "RunKey(..)");
    }
}
