//! `asesim layout`: a Foxglove (and Lichtblick) layout made from the channels a
//! recording really has, so that no panel names a topic the file lacks.
//!
//! Panels: the 3D aircraft (when the file has `/foxglove/scene`), displayed in the
//! `horizon` frame, which follows the aircraft's position and heading with z up (so the
//! scene is upright and the fin above the fuselage), the body axes drawn 5 m long; the
//! run log (`/foxglove/log`); and plots chosen by payload kind, in channel order: for a
//! rigid body its roll rate first (the signal the paper's stability checks assess),
//! then pitch and yaw rates, airspeed, angles of attack and sideslip, altitude; surface
//! deflections of each `ControlInputs` channel; the first modal coordinates of each
//! `ElasticMotion`; the tip plunge and twist of each `StripMotion`; the first signals
//! of each `FcsSignals` (labelled by their names); the first numbers of any other
//! channel of a kind a user plots (mass states, forces, gusts, pilot commands).
//!
//! Each panel's title is written under both viewers' keys: `foxglovePanelTitle`
//! (Foxglove) and `lichtblickPanelTitle` (Lichtblick renamed it; it shows "Plot", "3D"
//! for a panel that has only the other).

use anyhow::{Context, Result};
use clap::Args;
use serde_json::{json, Value};
use std::path::PathBuf;

/// Plots at most this many panels (more are unreadable on one screen); above
/// [`PLOTS_PER_COLUMN`] they go in two columns.
const MAX_PLOTS: usize = 10;
/// Series per plot at most.
const MAX_SERIES: usize = 4;
const PLOTS_PER_COLUMN: usize = 5;
/// Length of the drawn frame axes, m: Foxglove draws them 0.2 m per unit of
/// `axisScale`; 5 m shows the body axes outside a fighter's 1.2 m fuselage.
const AXIS_LENGTH_M: f64 = 5.0;

/// `config` with the panel title `title` under Foxglove's and Lichtblick's keys.
fn titled(mut config: Value, title: &str) -> Value {
    config["foxglovePanelTitle"] = json!(title);
    config["lichtblickPanelTitle"] = json!(title);
    config
}

#[derive(Debug, Args)]
pub struct LayoutArgs {
    /// The recording.
    pub mcap: PathBuf,
    /// The layout file to write (default: the recording's name with `.layout.json`).
    #[arg(long, value_name = "FILE.json")]
    pub out: Option<PathBuf>,
}

pub fn run(a: &LayoutArgs) -> Result<()> {
    let rec = mcaptools::Recording::open(&a.mcap)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| a.mcap.with_extension("layout.json"));
    let l = layout(&rec);
    let text = serde_json::to_string_pretty(&l).context("layout to JSON")?;
    std::fs::write(&out, text + "\n").with_context(|| format!("cannot write {}", out.display()))?;
    println!(
        "{} (import it in Foxglove's layout menu, then open {})",
        out.display(),
        a.mcap.display()
    );
    Ok(())
}

/// The first message of channel `i`, parsed.
fn first(rec: &mcaptools::Recording, i: usize) -> Option<Value> {
    let m = rec.messages_of(i).next()?;
    serde_json::from_slice(&m.data).ok()
}

fn len_of(v: &Option<Value>, field: &str) -> Option<usize> {
    v.as_ref()?.get(field)?.as_array().map(Vec::len)
}

struct Plot {
    title: String,
    /// (message path, label)
    series: Vec<(String, Option<String>)>,
}

fn plot(title: String, topic: &str, fields: &[&str]) -> Plot {
    Plot {
        title,
        series: fields
            .iter()
            .map(|f| (format!("{topic}.{f}"), None))
            .collect(),
    }
}

/// The plots of one recorded channel.
fn plots_of(rec: &mcaptools::Recording, i: usize) -> Vec<Plot> {
    let c = &rec.channels[i];
    let t = c.topic.as_str();
    let Some(kind) = c.schema_name.strip_prefix("asesim.") else {
        return Vec::new();
    };
    let msg = first(rec, i);
    match kind {
        "RigidBodyState" => vec![
            plot(format!("roll rate p [rad/s] ({t})"), t, &["p_rad_s"]),
            plot(
                "pitch, yaw rates q, r [rad/s]".into(),
                t,
                &["q_rad_s", "r_rad_s"],
            ),
            plot("airspeed [m/s]".into(), t, &["v_m_s"]),
            plot("alpha, beta [rad]".into(), t, &["alpha_rad", "beta_rad"]),
            plot("altitude [m]".into(), t, &["h_m"]),
        ],
        "ControlInputs" => vec![plot(
            format!("surfaces [rad] ({t})"),
            t,
            &["elevator_rad", "aileron_rad", "rudder_rad"],
        )],
        "ElasticMotion" => {
            let n = len_of(&msg, "modal_q").unwrap_or(1).clamp(1, MAX_SERIES);
            let f: Vec<String> = (0..n).map(|k| format!("modal_q[{k}]")).collect();
            let f: Vec<&str> = f.iter().map(String::as_str).collect();
            vec![plot(format!("modal coordinates ({t})"), t, &f)]
        }
        "StripMotion" => {
            let tip = len_of(&msg, "plunge_m").unwrap_or(1).max(1) - 1;
            vec![plot(
                format!("tip strip plunge [m], twist [rad] ({t})"),
                t,
                &[&format!("plunge_m[{tip}]"), &format!("twist_rad[{tip}]")],
            )]
        }
        "FcsSignals" => {
            let names: Vec<String> = msg
                .as_ref()
                .and_then(|m| m.get("names"))
                .and_then(Value::as_array)
                .map(|a| {
                    a.iter()
                        .map(|n| n.as_str().unwrap_or("").to_owned())
                        .collect()
                })
                .unwrap_or_default();
            if names.is_empty() {
                return Vec::new();
            }
            vec![Plot {
                title: format!("flight-control signals ({t})"),
                series: names
                    .iter()
                    .take(MAX_SERIES)
                    .enumerate()
                    .map(|(k, n)| (format!("{t}.values[{k}]"), Some(n.clone())))
                    .collect(),
            }]
        }
        "MassState" | "Force1D" | "Gust" | "PilotCommands" => {
            let mut nums = Vec::new();
            if let Some(m) = &msg {
                msgs::flatten_numbers("", m, &mut nums);
            }
            // Paths the viewers can address (no arrays of arrays).
            let f: Vec<&str> = nums
                .iter()
                .map(|(n, _)| n.as_str())
                .filter(|n| !n.contains("]["))
                .take(MAX_SERIES)
                .collect();
            if f.is_empty() {
                return Vec::new();
            }
            vec![plot(t.to_owned(), t, &f)]
        }
        _ => Vec::new(),
    }
}

fn plot_panel(p: &Plot) -> Value {
    let paths: Vec<Value> = p
        .series
        .iter()
        .map(|(path, label)| {
            let mut v = json!({ "value": path, "enabled": true, "timestampMethod": "receiveTime" });
            if let Some(l) = label {
                v["label"] = json!(l);
            }
            v
        })
        .collect();
    let config = json!({
        "paths": paths,
        "showXAxisLabels": true,
        "showYAxisLabels": true,
        "showLegend": true,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": false,
        "isSynced": true,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
    });
    titled(config, &p.title)
}

/// Panels `ids` stacked in a column, each the same height.
fn column(ids: &[String]) -> Value {
    match ids {
        [] => Value::Null,
        [one] => json!(one),
        [head, rest @ ..] => json!({
            "direction": "column",
            "splitPercentage": 100.0 / ids.len() as f64,
            "first": head,
            "second": column(rest),
        }),
    }
}

/// The plots in one column, or two side by side when there are many.
fn plot_columns(ids: &[String]) -> Value {
    if ids.len() <= PLOTS_PER_COLUMN {
        return column(ids);
    }
    let (a, b) = ids.split_at(ids.len().div_ceil(2));
    json!({ "direction": "row", "splitPercentage": 50, "first": column(a), "second": column(b) })
}

fn three_d() -> Value {
    let hidden = json!({ "visible": false });
    let config = json!({
        "cameraState": {
            "distance": 40, "perspective": true, "phi": 60, "thetaOffset": 135,
            "targetOffset": [0, 0, 0], "target": [0, 0, 0], "targetOrientation": [0, 0, 0, 1],
            "fovy": 45, "near": 0.5, "far": 50000
        },
        // The upright, heading-aligned frame (recorder::foxglove::HORIZON_FRAME).
        "followMode": "follow-pose",
        "followTf": recorder::foxglove::HORIZON_FRAME,
        "scene": {
            "enableStats": false,
            "transforms": { "showLabel": true, "axisScale": AXIS_LENGTH_M / 0.2 }
        },
        "transforms": {
            "frame:world": hidden, "frame:ned": hidden, "frame:horizon": hidden,
            "frame:body": { "visible": true }
        },
        "topics": { (recorder::foxglove::SCENE_TOPIC): { "visible": true } },
        "layers": {
            "grid": {
                "visible": true, "frameId": "world", "size": 2000, "divisions": 40,
                "lineWidth": 1, "color": "#248eff66", "position": [0, 0, 0],
                "rotation": [0, 0, 0], "layerId": "foxglove.Grid"
            }
        },
        "publish": { "type": "point" },
        "imageMode": {},
    });
    titled(
        config,
        "aircraft (elastic deformation x deform_scale, see the entity's metadata)",
    )
}

/// The layout of `rec`: only topics it has.
pub fn layout(rec: &mcaptools::Recording) -> Value {
    let has = |t: &str| rec.channels.iter().any(|c| c.topic == t);
    let mut by_id = serde_json::Map::new();
    let mut plots = Vec::new();
    for i in 0..rec.channels.len() {
        plots.extend(plots_of(rec, i));
    }
    plots.truncate(MAX_PLOTS);
    let mut plot_ids = Vec::new();
    for (k, p) in plots.iter().enumerate() {
        let id = format!("Plot!{k}");
        by_id.insert(id.clone(), plot_panel(p));
        plot_ids.push(id);
    }
    let mut left = Vec::new();
    if has(recorder::foxglove::SCENE_TOPIC) {
        by_id.insert("3D!aircraft".into(), three_d());
        left.push("3D!aircraft".to_owned());
    }
    if has(recorder::foxglove::LOG_TOPIC) {
        by_id.insert(
            "RosOut!log".into(),
            titled(
                json!({
                    "searchTerms": [], "minLogLevel": 1, "nameFilter": {},
                    "topicToRender": recorder::foxglove::LOG_TOPIC,
                }),
                "run log",
            ),
        );
        left.push("RosOut!log".to_owned());
    }
    let left_tree = match left.as_slice() {
        [a, b] => json!({ "direction": "column", "splitPercentage": 70, "first": a, "second": b }),
        _ => column(&left),
    };
    let tree = match (left_tree.is_null(), plot_ids.is_empty()) {
        (true, _) => plot_columns(&plot_ids),
        (false, true) => left_tree,
        (false, false) => json!({
            "direction": "row",
            "splitPercentage": if left.len() == 2 { 55 } else { 35 },
            "first": left_tree,
            "second": plot_columns(&plot_ids),
        }),
    };
    json!({
        "configById": by_id,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": { "speed": 1.0 },
        "layout": tree,
    })
}
