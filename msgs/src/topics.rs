//! The one place topic keys are built. Keys are `asesim/{run}/...`:
//!
//! | topic                          | key                                       |
//! |--------------------------------|-------------------------------------------|
//! | a node's output port, a stage  | `asesim/{run}/data/{node}/{port}/{stage}` |
//! | a port, every stage            | `asesim/{run}/data/{node}/{port}/*`       |
//! | a node's hello                 | `asesim/{run}/data/{node}/_hello`         |
//! | every hello                    | `asesim/{run}/data/*/_hello`              |
//! | every output of a node         | `asesim/{run}/data/{node}/**`             |
//! | every output of one stage      | `asesim/{run}/data/*/*/{stage}`           |
//! | every output of the run        | `asesim/{run}/data/**`                    |
//! | a node's record batches  | `asesim/{run}/rec/{node}`             |
//! | every record batch       | `asesim/{run}/rec/*`                  |
//! | coordinator commands     | `asesim/{run}/ctl`                    |
//! | a node's heartbeat       | `asesim/{run}/status/{node}`          |
//! | every heartbeat          | `asesim/{run}/status/*`               |
//! | a node's liveliness token| `asesim/{run}/alive/{node}`           |
//! | every liveliness token   | `asesim/{run}/alive/*`                |
//!
//! The RK4 stage (1..=4) is the last chunk of a data key so that a reader takes only
//! the stages it uses: the recorder subscribes to stage 1 alone (the step boundaries it
//! records) and zenoh does not deliver it stages 2-4 at all.

/// A topic of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic<'a> {
    Data {
        node: &'a str,
        port: &'a str,
        stage: u8,
    },
    PortData {
        node: &'a str,
        port: &'a str,
    },
    Hello {
        node: &'a str,
    },
    AllHellos,
    NodeData {
        node: &'a str,
    },
    StageData {
        stage: u8,
    },
    AllData,
    Records {
        node: &'a str,
    },
    AllRecords,
    Control,
    Status {
        node: &'a str,
    },
    AllStatus,
    Alive {
        node: &'a str,
    },
    AllAlive,
}

/// The zenoh key of `topic` in run `run`.
///
/// ```
/// use msgs::{key, Topic};
/// assert_eq!(key("r1", Topic::Data { node: "mass_a", port: "state", stage: 2 }), "asesim/r1/data/mass_a/state/2");
/// ```
pub fn key(run: &str, topic: Topic<'_>) -> String {
    match topic {
        Topic::Data { node, port, stage } => format!("asesim/{run}/data/{node}/{port}/{stage}"),
        Topic::PortData { node, port } => format!("asesim/{run}/data/{node}/{port}/*"),
        Topic::Hello { node } => format!("asesim/{run}/data/{node}/_hello"),
        Topic::AllHellos => format!("asesim/{run}/data/*/_hello"),
        Topic::NodeData { node } => format!("asesim/{run}/data/{node}/**"),
        Topic::StageData { stage } => format!("asesim/{run}/data/*/*/{stage}"),
        Topic::AllData => format!("asesim/{run}/data/**"),
        Topic::Records { node } => format!("asesim/{run}/rec/{node}"),
        Topic::AllRecords => format!("asesim/{run}/rec/*"),
        Topic::Control => format!("asesim/{run}/ctl"),
        Topic::Status { node } => format!("asesim/{run}/status/{node}"),
        Topic::AllStatus => format!("asesim/{run}/status/*"),
        Topic::Alive { node } => format!("asesim/{run}/alive/{node}"),
        Topic::AllAlive => format!("asesim/{run}/alive/*"),
    }
}

/// Whether `name` may be used as a run id, node or port name: 1 to 64 characters of
/// ASCII letters, digits, `_` and `-`, not starting with `_` (reserved for the
/// protocol's own keys such as `_hello`).
pub fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('_')
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        assert!(valid_name("mass_a"));
        assert!(valid_name("run-2026"));
        assert!(!valid_name("_hello"));
        assert!(!valid_name("a/b"));
        assert!(!valid_name("a*"));
        assert!(!valid_name(""));
    }
}
