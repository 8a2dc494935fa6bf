//! The one encode/decode pair. Nothing else in asesim names bincode.

use crate::{Envelope, Payload, SCHEMA_VERSION};
use bincode::Options;
use serde::{Deserialize, Serialize};

/// Why a message could not be decoded.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CodecError {
    #[error(
        "message of {0} bytes is too short for an envelope (it needs at least 2 for the version)"
    )]
    TooShort(usize),
    #[error("message has schema version {got}, but this build speaks version {ours}")]
    Version { got: u16, ours: u16 },
    #[error("malformed message: {0}")]
    Malformed(String),
    #[error("message of run '{got}' on run '{ours}'s key")]
    ForeignRun { got: String, ours: String },
}

/// The envelope's fields by reference, in the envelope's order: the same bytes as
/// serializing an [`Envelope`], without building one (no copy of the run id or payload).
#[derive(Serialize)]
struct EnvelopeOut<'a> {
    version: u16,
    run_id: &'a str,
    step: u64,
    stage: u8,
    payload: &'a Payload,
}

/// The envelope with the run id borrowed from the message bytes.
#[derive(Deserialize)]
struct EnvelopeIn<'a> {
    version: u16,
    run_id: &'a str,
    step: u64,
    stage: u8,
    payload: Payload,
}

/// A decoded message of a known run: its stamp and payload.
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped {
    pub step: u64,
    pub stage: u8,
    pub payload: Payload,
}

fn options() -> impl Options {
    // The layout of `bincode::serialize`: fixed-width little-endian integers.
    bincode::DefaultOptions::new()
        .with_fixint_encoding()
        .with_little_endian()
}

/// Encodes an envelope to its wire bytes (layout in the crate docs).
pub fn encode(env: &Envelope) -> Vec<u8> {
    // Serializing plain structs of numbers and strings into a Vec cannot fail.
    options().serialize(env).unwrap_or_default()
}

/// Encodes an envelope of run `run_id` into `buf` (cleared first), the same bytes as
/// [`encode`] of the equivalent [`Envelope`]. The hot path of a node: the run id and
/// payload are not copied and `buf`'s allocation is reused.
pub fn encode_into(run_id: &str, step: u64, stage: u8, payload: &Payload, buf: &mut Vec<u8>) {
    buf.clear();
    let e = EnvelopeOut {
        version: SCHEMA_VERSION,
        run_id,
        step,
        stage,
        payload,
    };
    // Serializing plain structs of numbers and strings into a Vec cannot fail.
    let _ = options().serialize_into(&mut *buf, &e);
}

/// Decodes a message that must belong to run `run_id`: as [`decode`], and also rejects
/// another run's message ([`CodecError::ForeignRun`]), without allocating for the
/// envelope (the payload's own vectors aside).
pub fn decode_stamped(bytes: &[u8], run_id: &str) -> Result<Stamped, CodecError> {
    check_version(bytes)?;
    let e: EnvelopeIn<'_> = options()
        .with_limit(bytes.len() as u64)
        .reject_trailing_bytes()
        .deserialize(bytes)
        .map_err(|e| CodecError::Malformed(e.to_string()))?;
    debug_assert_eq!(e.version, SCHEMA_VERSION);
    if e.run_id != run_id {
        return Err(CodecError::ForeignRun {
            got: e.run_id.to_owned(),
            ours: run_id.to_owned(),
        });
    }
    Ok(Stamped {
        step: e.step,
        stage: e.stage,
        payload: e.payload,
    })
}

fn check_version(bytes: &[u8]) -> Result<(), CodecError> {
    let Some(v) = bytes.get(0..2) else {
        return Err(CodecError::TooShort(bytes.len()));
    };
    let got = u16::from_le_bytes([v[0], v[1]]);
    if got != SCHEMA_VERSION {
        return Err(CodecError::Version {
            got,
            ours: SCHEMA_VERSION,
        });
    }
    Ok(())
}

/// Decodes wire bytes into an envelope. Rejects a foreign schema version (naming both),
/// truncated or malformed bytes, and trailing bytes.
pub fn decode(bytes: &[u8]) -> Result<Envelope, CodecError> {
    check_version(bytes)?;
    // The limit bounds what a corrupt length prefix can make us allocate.
    options()
        .with_limit(bytes.len() as u64)
        .reject_trailing_bytes()
        .deserialize(bytes)
        .map_err(|e| CodecError::Malformed(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{MassState, Payload};

    fn sample() -> Envelope {
        Envelope::new(
            "run-1",
            42,
            3,
            Payload::MassState(MassState {
                position_m: 1.5,
                velocity_m_s: -2.25,
            }),
        )
    }

    #[test]
    fn layout_matches_the_documented_offsets() {
        let b = encode(&sample());
        let n = 5usize;
        assert_eq!(&b[0..2], &1u16.to_le_bytes());
        assert_eq!(&b[2..10], &(n as u64).to_le_bytes());
        assert_eq!(&b[10..10 + n], b"run-1");
        assert_eq!(&b[10 + n..18 + n], &42u64.to_le_bytes());
        assert_eq!(b[18 + n], 3);
        // MassState is the third variant (index 2).
        assert_eq!(&b[19 + n..23 + n], &2u32.to_le_bytes());
        assert_eq!(&b[23 + n..31 + n], &1.5f64.to_le_bytes());
        assert_eq!(&b[31 + n..39 + n], &(-2.25f64).to_le_bytes());
        assert_eq!(b.len(), 39 + n);
        // Same bytes as plain bincode::serialize, the documented reference.
        assert_eq!(b, bincode::serialize(&sample()).unwrap());
    }

    #[test]
    fn round_trip() {
        assert_eq!(decode(&encode(&sample())), Ok(sample()));
    }

    #[test]
    fn rejects_trailing_bytes() {
        let mut b = encode(&sample());
        b.push(0);
        assert!(matches!(decode(&b), Err(CodecError::Malformed(_))));
    }

    #[test]
    fn rejects_foreign_version_naming_both() {
        let mut b = encode(&sample());
        b[0] = 7;
        let e = decode(&b).unwrap_err();
        assert_eq!(e, CodecError::Version { got: 7, ours: 1 });
        let text = e.to_string();
        assert!(text.contains('7') && text.contains('1'), "{text}");
    }

    #[test]
    fn rejects_every_truncation() {
        let b = encode(&sample());
        for n in 0..b.len() {
            assert!(decode(&b[..n]).is_err(), "accepted a {n}-byte prefix");
        }
    }

    #[test]
    fn huge_length_prefix_does_not_allocate() {
        let mut b = encode(&sample());
        b[2..10].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(decode(&b).is_err());
    }

    #[test]
    fn encode_into_is_encode_and_decode_stamped_is_decode() {
        let e = sample();
        let mut buf = vec![9u8; 3];
        encode_into(&e.run_id, e.step, e.stage, &e.payload, &mut buf);
        assert_eq!(buf, encode(&e));
        let s = decode_stamped(&buf, "run-1").unwrap();
        assert_eq!((s.step, s.stage, &s.payload), (42, 3, &e.payload));
        // Every check of decode holds too.
        let mut b = buf.clone();
        b.push(0);
        assert!(matches!(
            decode_stamped(&b, "run-1"),
            Err(CodecError::Malformed(_))
        ));
        for n in 0..buf.len() {
            assert!(
                decode_stamped(&buf[..n], "run-1").is_err(),
                "accepted a {n}-byte prefix"
            );
        }
        let mut b = buf.clone();
        b[0] = 7;
        assert_eq!(
            decode_stamped(&b, "run-1"),
            Err(CodecError::Version { got: 7, ours: 1 })
        );
    }

    #[test]
    fn decode_stamped_rejects_another_run_naming_both() {
        let e = decode_stamped(&encode(&sample()), "run-2").unwrap_err();
        assert_eq!(e.to_string(), "message of run 'run-1' on run 'run-2's key");
    }
}
