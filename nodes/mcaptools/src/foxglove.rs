//! Adding the Foxglove channels to a recording made without them (`asesim foxglove`):
//! the same derivation as the recorder's (`recorder::foxglove`), run over the recorded
//! step-boundary messages in file order.

use crate::{Error, Recording};
use mcap::records::{MessageHeader, Metadata};
use recorder::foxglove::{self, Derived, Deriver, FoxgloveOptions, Source};
use std::collections::BTreeMap;
use std::path::Path;

/// Writes `out`: every schema, channel, message and metadata record of `rec` (derived
/// `foxglove.*` channels it already has are dropped), plus the derived Foxglove
/// channels. Returns the number of derived messages.
pub fn add_foxglove(rec: &Recording, out: &Path, opt: &FoxgloveOptions) -> Result<usize, Error> {
    let mc = |e: mcap::McapError| Error::Io {
        path: out.to_owned(),
        message: e.to_string(),
    };
    let meta = rec.metadata.get("asesim");
    let get = |k: &str| meta.and_then(|m| m.get(k));
    let num = |k: &str| get(k).and_then(|v| v.parse::<f64>().ok());
    let (Some(dt_s), Some(t0_s)) = (num("dt_s"), num("t0_s")) else {
        return Err(Error::Usage(format!(
            "{}: no asesim metadata with dt_s and t0_s: not an asesim recording",
            rec.path.display()
        )));
    };
    // The module of each node, from the scenario text in the metadata (the trim log
    // line names trim-controls modules).
    let modules: BTreeMap<String, String> = get("scenario")
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("node").and_then(|n| n.as_array()).cloned())
        .map(|nodes| {
            nodes
                .iter()
                .filter_map(|n| {
                    Some((
                        n.get("name")?.as_str()?.to_owned(),
                        n.get("module")?.as_str()?.to_owned(),
                    ))
                })
                .collect()
        })
        .unwrap_or_default();
    let raw: Vec<usize> = (0..rec.channels.len())
        .filter(|&i| !rec.channels[i].is_foxglove())
        .collect();
    let sources: Vec<Source> = raw
        .iter()
        .filter_map(|&i| {
            let c = &rec.channels[i];
            let kind = msgs::PayloadKind::from_name(c.schema_name.strip_prefix("asesim.")?)?;
            let node = c.metadata.get("node").cloned().unwrap_or_default();
            Some((i, kind, modules.get(&node).cloned().unwrap_or_default()))
        })
        .map(|(i, kind, module)| Source {
            topic: rec.channels[i].topic.clone(),
            kind,
            module,
        })
        .collect();
    // Channels without a known payload type are copied but not derived from.
    let slot_of: BTreeMap<usize, usize> = raw
        .iter()
        .filter(|&&i| {
            rec.channels[i]
                .schema_name
                .strip_prefix("asesim.")
                .and_then(msgs::PayloadKind::from_name)
                .is_some()
        })
        .enumerate()
        .map(|(k, &i)| (i, k))
        .collect();
    let run_id = get("run_id").cloned().unwrap_or_default();
    let start = format!(
        "run {run_id} started: {} (foxglove channels added afterwards)",
        get("scenario_path").cloned().unwrap_or_default()
    );
    // The aircraft as the recorder drew it, from the scenario's configuration files
    // (when they are still where the recorded scenario says; else the F-16 fallback).
    let mut opt = opt.clone();
    if opt.geometry.is_none() {
        opt.geometry = get("scenario")
            .zip(get("scenario_path"))
            .and_then(|(t, p)| {
                recorder::geometry::AircraftGeometry::from_recorded(Path::new(p), t).ok()
            });
    }
    let mut der = Deriver::new(opt, sources, dt_s, start);
    let file = std::fs::File::create(out).map_err(|e| Error::Io {
        path: out.to_owned(),
        message: e.to_string(),
    })?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .create(std::io::BufWriter::new(file))
        .map_err(mc)?;
    // Schemas and channels of the source, in order.
    let bytes = crate::read::read_file(&rec.path).map_err(|message| Error::Io {
        path: rec.path.clone(),
        message,
    })?;
    let mut schema_data: BTreeMap<String, Vec<u8>> = BTreeMap::new();
    if let Ok(p) = crate::read::parse(&bytes) {
        for i in p.items {
            if let crate::read::Item::Schema(sc) = i {
                schema_data.entry(sc.name).or_insert(sc.data);
            }
        }
    }
    let mut ids = BTreeMap::new();
    let mut schema_ids = BTreeMap::new();
    for &i in &raw {
        let c = &rec.channels[i];
        let sid = match schema_ids.get(&c.schema_name) {
            Some(&s) => s,
            None => {
                let data = schema_data.get(&c.schema_name).cloned().unwrap_or_default();
                let s = w
                    .add_schema(&c.schema_name, &c.schema_encoding, &data)
                    .map_err(mc)?;
                schema_ids.insert(c.schema_name.clone(), s);
                s
            }
        };
        ids.insert(
            i,
            w.add_channel(sid, &c.topic, &c.message_encoding, &c.metadata)
                .map_err(mc)?,
        );
    }
    let mut md = BTreeMap::new();
    md.insert("derived".to_owned(), "foxglove".to_owned());
    let mut fox = BTreeMap::new();
    for (d, name, schema, topic) in [
        (
            0u8,
            "foxglove.FrameTransform",
            foxglove::FRAME_TRANSFORM_SCHEMA,
            foxglove::TRANSFORMS_TOPIC,
        ),
        (
            1,
            "foxglove.SceneUpdate",
            foxglove::SCENE_UPDATE_SCHEMA,
            foxglove::SCENE_TOPIC,
        ),
        (2, "foxglove.Log", foxglove::LOG_SCHEMA, foxglove::LOG_TOPIC),
    ] {
        if d < 2 && !der.has_scene() {
            continue;
        }
        let sid = w
            .add_schema(name, "jsonschema", schema.as_bytes())
            .map_err(mc)?;
        fox.insert(
            d,
            (w.add_channel(sid, topic, "json", &md).map_err(mc)?, 0u32),
        );
    }
    for (name, m) in &rec.metadata {
        w.write_metadata(&Metadata {
            name: name.clone(),
            metadata: m.clone(),
        })
        .map_err(mc)?;
    }
    // The files the run read (`asesim.files` lists them), so the copy can be rerun too.
    for a in &rec.attachments {
        w.attach(&mcap::Attachment {
            log_time: a.log_time,
            create_time: a.create_time,
            name: a.name.clone(),
            media_type: a.media_type.clone(),
            data: std::borrow::Cow::Borrowed(&a.data),
        })
        .map_err(mc)?;
    }
    let mut written = 0usize;
    let mut emit = |w: &mut mcap::Writer<_>,
                    t_ns: u64,
                    derived: Vec<(Derived, serde_json::Value)>|
     -> Result<(), Error> {
        for (d, v) in derived {
            let k = match d {
                Derived::Transform => 0,
                Derived::Scene => 1,
                Derived::Log => 2,
            };
            let Some((id, seq)) = fox.get_mut(&k) else {
                continue;
            };
            let data = serde_json::to_vec(&v).map_err(|e| Error::Usage(e.to_string()))?;
            w.write_to_known_channel(
                &MessageHeader {
                    channel_id: *id,
                    sequence: *seq,
                    log_time: t_ns,
                    publish_time: t_ns,
                },
                &data,
            )
            .map_err(mc)?;
            *seq = seq.wrapping_add(1);
            written += 1;
        }
        Ok(())
    };
    // Messages grouped by log time; a group at a step boundary feeds the deriver.
    let msgs: Vec<_> = rec
        .messages
        .iter()
        .filter(|m| ids.contains_key(&m.channel))
        .collect();
    let mut k = 0;
    while k < msgs.len() {
        let t_ns = msgs[k].log_time_ns;
        let mut slot: Vec<Option<&[u8]>> = vec![None; slot_of.len()];
        while k < msgs.len() && msgs[k].log_time_ns == t_ns {
            let m = msgs[k];
            w.write_to_known_channel(
                &MessageHeader {
                    channel_id: ids[&m.channel],
                    sequence: m.sequence,
                    log_time: m.log_time_ns,
                    publish_time: m.log_time_ns,
                },
                &m.data,
            )
            .map_err(mc)?;
            if let Some(&s) = slot_of.get(&m.channel) {
                slot[s] = Some(&m.data);
            }
            k += 1;
        }
        let steps = (t_ns as f64 * 1e-9 - t0_s) / dt_s;
        let step = steps.round();
        // Boundary times only (stage times are a fraction of a step off).
        if (steps - step).abs() < 1e-6 && step >= 0.0 {
            emit(&mut w, t_ns, der.step(step as u64, t_ns, &slot))?;
        }
    }
    let end = rec.metadata.get("asesim.end");
    let ending = match end.and_then(|e| e.get("status")).map(String::as_str) {
        Some("complete") => recorder::Ending::Complete,
        Some("diverged") => recorder::Ending::Diverged(
            end.and_then(|e| e.get("reason"))
                .cloned()
                .unwrap_or_default(),
        ),
        _ => recorder::Ending::Aborted(end.and_then(|e| e.get("reason")).cloned().unwrap_or_else(
            || {
                rec.truncated
                    .clone()
                    .unwrap_or_else(|| "no asesim.end metadata".into())
            },
        )),
    };
    let complete = end
        .and_then(|e| e.get("complete_steps"))
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let t_end = der.last_time_ns();
    emit(&mut w, t_end, der.finish(&ending, complete))?;
    w.finish().map_err(mc)?;
    Ok(written)
}
