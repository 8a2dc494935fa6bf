//! What a node sends the recorder: its recorded outputs of several steps in one
//! message ([`RecordBatch`]), and the hello that says it does ([`Join`]).
//!
//! Every stage-1 output a node publishes is recorded. Sent one by one, each would be a
//! second delivery of the message (reader and recorder), and on a shared machine the
//! recorder's delivery costs the sender as much as the reader's (a write and a wake-up
//! of another process) while it is on no critical path. A node that says so in its
//! hello ([`Join::record_batches`]) sends the recorder instead, every few steps, one
//! [`RecordBatch`] on `asesim/{run}/rec/{node}` holding the very envelopes it
//! published; the recorder then takes none of its data keys. A node that does not (a
//! node in another language that knows only data keys) is recorded from its data keys
//! as before. The recorded file is the same bytes either way.

use crate::codec::CodecError;
use crate::{PayloadKind, SCHEMA_VERSION};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A participant's hello (on its `_hello` key while it joins). The hello's only use is
/// to be heard; a receiver that does not know this payload need not decode it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Join {
    pub node: String,
    /// Its recorded outputs reach the recorder in [`RecordBatch`] messages on
    /// `asesim/{run}/rec/{node}`, not on its data keys.
    pub record_batches: bool,
}

/// One recorded output: the port and the envelope that was published on its data key
/// (the envelope's bytes, unsealed: the batch's own seal covers them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RecordItem {
    pub port: String,
    pub envelope: Vec<u8>,
}

/// Recorded outputs of one node, in the order it published them (steps ascending).
/// The envelope that carries a batch has the step of its last item and stage 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RecordBatch {
    pub items: Vec<RecordItem>,
}

/// Builds a [`RecordBatch`] envelope without allocating per item: the items are
/// appended in their wire layout to one reused buffer, and [`RecordBatchWriter::encode_into`]
/// writes the same bytes as [`crate::encode`] of the equivalent envelope.
#[derive(Debug, Default, Clone)]
pub struct RecordBatchWriter {
    items: Vec<u8>,
    count: u64,
    first_step: Option<u64>,
    last_step: u64,
}

impl RecordBatchWriter {
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends output `port`'s published `envelope` of `step`.
    pub fn push(&mut self, port: &str, step: u64, envelope: &[u8]) {
        self.items
            .extend_from_slice(&(port.len() as u64).to_le_bytes());
        self.items.extend_from_slice(port.as_bytes());
        self.items
            .extend_from_slice(&(envelope.len() as u64).to_le_bytes());
        self.items.extend_from_slice(envelope);
        self.count += 1;
        self.first_step.get_or_insert(step);
        self.last_step = step;
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Items held.
    pub fn len(&self) -> u64 {
        self.count
    }

    /// Bytes of the items held.
    pub fn bytes(&self) -> usize {
        self.items.len()
    }

    /// The step of the first item held.
    pub fn first_step(&self) -> Option<u64> {
        self.first_step
    }

    /// Writes the envelope of run `run_id` carrying the items held into `buf`
    /// (cleared first).
    pub fn encode_into(&self, run_id: &str, buf: &mut Vec<u8>) {
        buf.clear();
        buf.extend_from_slice(&SCHEMA_VERSION.to_le_bytes());
        buf.extend_from_slice(&(run_id.len() as u64).to_le_bytes());
        buf.extend_from_slice(run_id.as_bytes());
        buf.extend_from_slice(&self.last_step.to_le_bytes());
        buf.push(0);
        buf.extend_from_slice(&(PayloadKind::RecordBatch as u32).to_le_bytes());
        buf.extend_from_slice(&self.count.to_le_bytes());
        buf.extend_from_slice(&self.items);
    }

    /// Forgets the items held (keeps the buffer).
    pub fn clear(&mut self) {
        self.items.clear();
        self.count = 0;
        self.first_step = None;
        self.last_step = 0;
    }
}

impl RecordBatch {
    /// The items' envelopes decoded, each checked as a message of run `run_id` of its
    /// own would be (version, layout, run).
    pub fn decoded<'a>(
        &'a self,
        run_id: &'a str,
    ) -> impl Iterator<Item = (&'a str, Result<crate::Stamped, CodecError>)> + 'a {
        self.items
            .iter()
            .map(move |i| (i.port.as_str(), crate::decode_stamped(&i.envelope, run_id)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{decode, encode, Envelope, MassState, Payload};

    fn state(x: f64) -> Payload {
        Payload::MassState(MassState {
            position_m: x,
            velocity_m_s: -x,
        })
    }

    #[test]
    fn the_writer_gives_the_bytes_of_the_envelope_it_stands_for() {
        let mut w = RecordBatchWriter::new();
        let mut items = Vec::new();
        for (step, port) in [(4u64, "state"), (4, "force"), (5, "state")] {
            let e = encode(&Envelope::new("r", step, 1, state(step as f64)));
            w.push(port, step, &e);
            items.push(RecordItem {
                port: port.to_owned(),
                envelope: e,
            });
        }
        assert_eq!((w.len(), w.first_step()), (3, Some(4)));
        let mut buf = vec![1, 2, 3];
        w.encode_into("r", &mut buf);
        let env = Envelope::new("r", 5, 0, Payload::RecordBatch(RecordBatch { items }));
        assert_eq!(buf, encode(&env));
        assert_eq!(decode(&buf).unwrap(), env);
        let Payload::RecordBatch(b) = env.payload else {
            unreachable!()
        };
        let got: Vec<_> = b
            .decoded("r")
            .map(|(p, s)| (p.to_owned(), s.unwrap().step))
            .collect();
        assert_eq!(
            got,
            [
                ("state".into(), 4),
                ("force".into(), 4),
                ("state".into(), 5)
            ]
        );
        // Another run's envelope inside is refused as on a data key.
        assert!(b.decoded("other").all(|(_, s)| s.is_err()));
        w.clear();
        assert!(w.is_empty() && w.bytes() == 0 && w.first_step().is_none());
    }

    #[test]
    fn an_empty_batch_is_a_valid_envelope() {
        let mut buf = Vec::new();
        RecordBatchWriter::new().encode_into("r", &mut buf);
        assert_eq!(
            decode(&buf).unwrap().payload,
            Payload::RecordBatch(RecordBatch { items: vec![] })
        );
    }
}
