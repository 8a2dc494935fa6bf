//! Messages of the elastic-modal discipline (besides the shared `StripMotion` /
//! `StripLoads` in `aircraft.rs`).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Moves every property whose items are arrays (a `Vec<[f64; 3]>` field:
/// `[[x, y, z], ...]` in JSON) from `properties` to `patternProperties`, under the
/// exact-name pattern `^name$`.
///
/// Why: the JSON-schema parsers of Foxglove and Lichtblick (`parseJsonSchema` of their
/// `mcap-support` package, which turns a channel's schema into the types its panels
/// use) take an array only of booleans, strings, numbers or objects, and refuse the
/// whole channel for an array of arrays ("Unsupported type "array" for array item").
/// They read `properties` only; every JSON-schema validator applies
/// `patternProperties` as well, so the schema still describes (and checks) the same
/// bytes, which are unchanged, and the viewers show the rest of the message.
fn nested_arrays_as_pattern_properties(schema: &mut schemars::Schema) {
    let Some(obj) = schema.as_object_mut() else {
        return;
    };
    let nested: Vec<String> = match obj.get("properties").and_then(|p| p.as_object()) {
        Some(props) => props
            .iter()
            .filter(|(_, v)| v["type"] == "array" && v["items"]["type"] == "array")
            .map(|(k, _)| k.clone())
            .collect(),
        None => return,
    };
    let mut moved = serde_json::Map::new();
    if let Some(props) = obj.get_mut("properties").and_then(|p| p.as_object_mut()) {
        for k in nested {
            if let Some(v) = props.remove(&k) {
                moved.insert(format!("^{k}$"), v);
            }
        }
    }
    if !moved.is_empty() {
        obj.insert("patternProperties".into(), serde_json::Value::Object(moved));
    }
}

/// Motion of the elastic structure at a set of points (the sensors of a modal file, or
/// every grid point), relative to the mean axes, in the structural frame of the modal
/// file (x aft, y right/spanwise, z up). One entry per point, in file order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(transform = nested_arrays_as_pattern_properties)]
pub struct ElasticMotion {
    /// Modal coordinates q of the selected modes (units of the mode shapes' scaling:
    /// with shapes normalized to a unit largest component, q is in m or rad).
    pub modal_q: Vec<f64>,
    /// dq/dt, per second.
    pub modal_q_rate_per_s: Vec<f64>,
    /// Elastic translation [x, y, z] at each point, m.
    pub displacement_m: Vec<[f64; 3]>,
    /// Elastic rotation (small angles) [about x, about y, about z] at each point, rad:
    /// about y is the local twist (nose up), about x the bending slope dz/dy.
    pub rotation_rad: Vec<[f64; 3]>,
    pub velocity_m_s: Vec<[f64; 3]>,
    pub rotation_rate_rad_s: Vec<[f64; 3]>,
}

/// Elastic accelerations at the sensors of a modal file (for accelerometers), relative
/// to the mean axes, in the structural frame; one entry per sensor, in file order.
/// Depends directly on the strip loads (the apparent mass makes q'' a function of them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(transform = nested_arrays_as_pattern_properties)]
pub struct ElasticAcceleration {
    /// d^2q/dt^2 of the selected modes, per s^2.
    pub modal_q_accel_per_s2: Vec<f64>,
    /// Elastic translational acceleration [x, y, z] at each sensor, m/s^2.
    pub acceleration_m_s2: Vec<[f64; 3]>,
    /// Elastic angular acceleration [about x, y, z] at each sensor, rad/s^2.
    pub angular_acceleration_rad_s2: Vec<[f64; 3]>,
}

#[cfg(test)]
mod tests {
    use crate::PayloadKind;

    #[test]
    fn vectors_per_point_are_pattern_properties_and_the_bytes_unchanged() {
        let s: serde_json::Value =
            serde_json::from_str(&PayloadKind::ElasticMotion.json_schema()).unwrap();
        let props = s["properties"].as_object().unwrap();
        assert!(props.contains_key("modal_q"), "{s}");
        for f in [
            "displacement_m",
            "rotation_rad",
            "velocity_m_s",
            "rotation_rate_rad_s",
        ] {
            assert!(!props.contains_key(f), "{f}");
            let p = &s["patternProperties"][format!("^{f}$")];
            assert_eq!(p["items"]["items"]["type"], "number", "{f}: {s}");
            assert!(s["required"].as_array().unwrap().iter().any(|r| r == f));
        }
        let a: serde_json::Value =
            serde_json::from_str(&PayloadKind::ElasticAcceleration.json_schema()).unwrap();
        assert!(
            a["patternProperties"]["^acceleration_m_s2$"].is_object(),
            "{a}"
        );
        // The JSON form stays an array of [x, y, z] per point.
        let m = super::ElasticMotion {
            modal_q: vec![1.0],
            modal_q_rate_per_s: vec![0.0],
            displacement_m: vec![[0.5, 0.25, 2.0]],
            rotation_rad: vec![[0.0; 3]],
            velocity_m_s: vec![[0.0; 3]],
            rotation_rate_rad_s: vec![[0.0; 3]],
        };
        let j = serde_json::to_string(&m).unwrap();
        assert!(j.contains("\"displacement_m\":[[0.5,0.25,2.0]]"), "{j}");
    }
}
