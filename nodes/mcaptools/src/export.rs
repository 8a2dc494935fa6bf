//! CSV export: one file per channel, `t_s [s]` then one column per flattened field.

use crate::{header, Cell, Error, Recording};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The CSV file name of a topic: `/rigid/state` -> `rigid.state.csv`.
pub fn file_name(topic: &str) -> String {
    let t = topic.trim_start_matches('/').replace('/', ".");
    format!("{t}.csv")
}

/// Writes one CSV per channel into `dir` (created if missing) and returns the files.
/// `channels` picks channels by name (`/node/port`); empty means every recorded
/// channel except the derived `foxglove.*` ones (name those to get them).
pub fn export_csv(rec: &Recording, dir: &Path, channels: &[String]) -> Result<Vec<PathBuf>, Error> {
    let chosen: Vec<usize> = if channels.is_empty() {
        (0..rec.channels.len())
            .filter(|&i| !rec.channels[i].is_foxglove())
            .collect()
    } else {
        channels
            .iter()
            .map(|c| rec.channel(c.split(':').next().unwrap_or(c)))
            .collect::<Result<_, _>>()?
    };
    let io = |p: &Path, e: std::io::Error| Error::Io {
        path: p.to_owned(),
        message: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let mut out = Vec::new();
    for ch in chosen {
        let table = rec.table(ch);
        let path = dir.join(file_name(&rec.channels[ch].topic));
        let file = std::fs::File::create(&path).map_err(|e| io(&path, e))?;
        let mut w = std::io::BufWriter::new(file);
        let mut line = String::from("t_s [s]");
        for c in &table.columns {
            line.push(',');
            line.push_str(&quote(&header(c)));
        }
        line.push('\n');
        w.write_all(line.as_bytes()).map_err(|e| io(&path, e))?;
        for (t, row) in table.t_ns.iter().zip(&table.rows) {
            line.clear();
            // Shortest form that parses back to the same f64.
            line.push_str(&format!("{}", *t as f64 * 1e-9));
            for cell in row {
                line.push(',');
                match cell {
                    None => {}
                    Some(Cell::Number(x)) => line.push_str(&format!("{x}")),
                    Some(Cell::Null) => line.push_str("NaN"),
                    Some(Cell::Bool(b)) => line.push_str(if *b { "true" } else { "false" }),
                    Some(Cell::Text(s)) => line.push_str(&quote(s)),
                }
            }
            line.push('\n');
            w.write_all(line.as_bytes()).map_err(|e| io(&path, e))?;
        }
        w.flush().map_err(|e| io(&path, e))?;
        out.push(path);
    }
    Ok(out)
}

/// RFC 4180 quoting where needed.
fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}
