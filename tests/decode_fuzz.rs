//! Bad input to the wire decoder: a property test of `msgs::decode` over 1,000,000
//! random and mutated messages (a fixed-seed generator, so a failure reproduces).
//!
//! Properties, for every input:
//! - `decode` returns (no panic, no abort, no huge allocation);
//! - an input it accepts re-encodes to exactly the same bytes (nothing is silently
//!   dropped, reinterpreted or normalized: the codec is a bijection on what it accepts);
//! - an input with a version other than `SCHEMA_VERSION` is rejected with an error that
//!   names both versions.
//!
//! Seeds: one valid message of every payload kind (found by decoding all-zero bodies,
//! which bincode reads as zeros, empty vectors, `None` and variant 0), plus real
//! messages with numbers in them. Mutations: bit flips, byte overwrites with boundary
//! values, insertions, deletions, truncations, length prefixes set to random or huge
//! values, and splices of two seeds.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use msgs::{
    decode, encode, CodecError, Control, Envelope, Force1D, MassState, NodePhase, Payload,
    PayloadKind, Status, SCHEMA_VERSION,
};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

/// splitmix64: small, fast, fixed seed.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

fn header(variant: u32) -> Vec<u8> {
    let mut b = SCHEMA_VERSION.to_le_bytes().to_vec();
    b.extend(3u64.to_le_bytes());
    b.extend(b"run");
    b.extend(7u64.to_le_bytes());
    b.push(2);
    b.extend(variant.to_le_bytes());
    b
}

/// One valid message of every payload kind, and some with real numbers in them.
fn seeds() -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    for (i, k) in PayloadKind::ALL.iter().enumerate() {
        let found = (0..4096).find_map(|n| {
            let mut b = header(i as u32);
            b.resize(b.len() + n, 0);
            decode(&b).ok().map(|_| b)
        });
        let b = found.unwrap_or_else(|| panic!("no all-zero message of kind {}", k.name()));
        out.push(b);
    }
    let env = |p: Payload| encode(&Envelope::new("seed-run", 12, 3, p));
    out.push(env(Payload::MassState(MassState {
        position_m: 0.1,
        velocity_m_s: -2.5e-300,
    })));
    out.push(env(Payload::Force1D(Force1D { force_n: f64::NAN })));
    out.push(env(Payload::Control(Control::Start {
        last_step: 2000,
        granted_step: 10,
    })));
    out.push(env(Payload::Control(Control::Abort {
        reason: "node 'x' failed: é".into(),
    })));
    out.push(env(Payload::Status(Status {
        node: "coupling".into(),
        phase: NodePhase::Running,
        step: 5,
        stage: 4,
        compute_ns: 1,
        wait_ns: 2,
        error: Some("oops".into()),
    })));
    out
}

fn mutate(rng: &mut Rng, seeds: &[Vec<u8>]) -> Vec<u8> {
    let mut b = seeds[rng.below(seeds.len())].clone();
    let rounds = 1 + rng.below(4);
    for _ in 0..rounds {
        let len = b.len();
        match rng.below(9) {
            0 if len > 0 => {
                let i = rng.below(len);
                b[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                b[i] = [0x00, 0x01, 0x02, 0x7f, 0x80, 0xfe, 0xff][rng.below(7)];
            }
            2 => {
                let i = rng.below(len + 1);
                let n = 1 + rng.below(16);
                let ins = rng.bytes(n);
                b.splice(i..i, ins);
            }
            3 if len > 0 => {
                let i = rng.below(len);
                let n = 1 + rng.below(16).min(len - i - 1);
                b.drain(i..i + n);
            }
            4 => b.truncate(rng.below(len + 1)),
            5 if len >= 8 => {
                // A plausible-looking or absurd u64 where a length prefix may be.
                let i = rng.below(len - 7);
                let v = [rng.next() % 64, rng.next(), u64::MAX, 1 << 40][rng.below(4)];
                b[i..i + 8].copy_from_slice(&v.to_le_bytes());
            }
            6 if len >= 4 => {
                // A variant index (payload or inner enum) out of range or shifted.
                let i = rng.below(len - 3);
                let v = rng.below(40) as u32;
                b[i..i + 4].copy_from_slice(&v.to_le_bytes());
            }
            7 => {
                let other = &seeds[rng.below(seeds.len())];
                let cut = rng.below(b.len() + 1);
                let from = rng.below(other.len() + 1);
                b.truncate(cut);
                b.extend_from_slice(&other[from..]);
            }
            _ => {
                let n = rng.below(8);
                let extra = rng.bytes(n);
                b.extend(extra);
            }
        }
    }
    b
}

#[derive(Default, Debug)]
struct Counts {
    accepted: usize,
    too_short: usize,
    version: usize,
    malformed: usize,
}

fn check(b: &[u8], c: &mut Counts) {
    let r = catch_unwind(AssertUnwindSafe(|| decode(b)))
        .unwrap_or_else(|_| panic!("decode panicked on {b:02x?}"));
    match r {
        Ok(env) => {
            assert_eq!(
                encode(&env),
                b,
                "accepted bytes do not re-encode to themselves: {env:?}"
            );
            // The nodes' in-place decoder agrees, and refuses the same bytes on
            // another run's key.
            let s = msgs::decode_stamped(b, &env.run_id)
                .unwrap_or_else(|e| panic!("decode_stamped refused {b:02x?}: {e}"));
            // (compared as bytes: a NaN payload is not equal to itself)
            let mut again = Vec::new();
            msgs::encode_into(&env.run_id, s.step, s.stage, &s.payload, &mut again);
            assert_eq!(again, b, "decode_stamped differs from decode on {b:02x?}");
            let other = format!("{}-other", env.run_id);
            assert!(matches!(
                msgs::decode_stamped(b, &other),
                Err(CodecError::ForeignRun { .. })
            ));
            c.accepted += 1;
        }
        Err(CodecError::TooShort(n)) => {
            assert!(b.len() < 2 && n == b.len());
            c.too_short += 1;
        }
        Err(e @ CodecError::Version { got, ours }) => {
            assert_eq!(ours, SCHEMA_VERSION);
            assert_eq!(got, u16::from_le_bytes([b[0], b[1]]));
            assert_ne!(got, SCHEMA_VERSION);
            let text = e.to_string();
            assert!(
                text.contains(&format!("version {got}"))
                    && text.contains(&format!("version {ours}")),
                "{text}"
            );
            c.version += 1;
        }
        Err(CodecError::Malformed(m)) => {
            assert!(!m.is_empty());
            assert!(
                matches!(msgs::decode_stamped(b, "r"), Err(CodecError::Malformed(_))),
                "decode_stamped accepted what decode refused: {b:02x?}"
            );
            c.malformed += 1;
        }
        Err(e @ CodecError::ForeignRun { .. }) => panic!("decode checks no run id, yet: {e}"),
    }
}

#[test]
fn decode_never_panics_and_accepts_only_what_reencodes_identically() {
    const N: usize = 1_000_000;
    let seeds = seeds();
    let mut rng = Rng(0x00A5_E51A_2026_1214);
    let mut c = Counts::default();
    let t = Instant::now();
    for s in &seeds {
        check(s, &mut c);
    }
    assert_eq!(c.accepted, seeds.len(), "every seed is a valid message");
    for i in 0..N {
        let b = match i % 8 {
            // Pure noise, with and without a valid version in front.
            0 => {
                let n = rng.below(64);
                rng.bytes(n)
            }
            1 => {
                let n = rng.below(96);
                let mut b = SCHEMA_VERSION.to_le_bytes().to_vec();
                b.extend(rng.bytes(n));
                b
            }
            _ => mutate(&mut rng, &seeds),
        };
        check(&b, &mut c);
    }
    let total = c.accepted + c.too_short + c.version + c.malformed;
    eprintln!("{total} inputs in {:?}: {c:?}", t.elapsed());
    assert_eq!(total, N + seeds.len());
    // The mutations must exercise both sides: many rejections of every kind, and
    // mutated messages that are still valid (e.g. a flipped bit in a float).
    assert!(c.accepted > 1_000, "{c:?}");
    assert!(c.malformed > 50_000, "{c:?}");
    assert!(c.version > 1_000, "{c:?}");
    assert!(c.too_short > 100, "{c:?}");
}

#[test]
fn every_foreign_version_is_rejected_naming_both() {
    let good = encode(&Envelope::new(
        "r",
        1,
        1,
        Payload::Force1D(Force1D { force_n: 1.0 }),
    ));
    for v in (0..=u16::MAX).filter(|&v| v != SCHEMA_VERSION) {
        let mut b = good.clone();
        b[0..2].copy_from_slice(&v.to_le_bytes());
        let e = decode(&b).unwrap_err();
        assert_eq!(
            e,
            CodecError::Version {
                got: v,
                ours: SCHEMA_VERSION
            }
        );
    }
}
