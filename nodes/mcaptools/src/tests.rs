#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use super::*;
use lockstep::scenario::{load_toml, ScenarioFile};
use lockstep::{InProcess, Scenario};
use std::path::PathBuf;
use std::sync::OnceLock;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mcaptools-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn oscillator(t_end_s: f64) -> Scenario {
    let path = root().join("configs/scenarios/oscillator.toml");
    let (mut f, text): (ScenarioFile, String) = load_toml(&path).unwrap();
    f.run.t_end_s = t_end_s;
    Scenario::from_file(&path, text, f, &[oscillator::DISCIPLINE]).unwrap()
}

/// The oscillator scenario (20 s, dt 0.01 s) recorded once in-process.
fn recording() -> &'static (Scenario, PathBuf) {
    static REC: OnceLock<(Scenario, PathBuf)> = OnceLock::new();
    REC.get_or_init(|| {
        let s = oscillator(20.0);
        let out = scratch("rec").join("osc.mcap");
        let mut r = recorder::Recorder::create(&out, &s, &recorder::RunMeta::default()).unwrap();
        InProcess::new(&s).unwrap().run(&mut r).unwrap();
        r.finish(recorder::Ending::Complete).unwrap();
        (s, out)
    })
}

fn params(s: &Scenario, n: &str) -> toml::Value {
    toml::Value::Table(s.node(n).unwrap().config.params.clone())
}

#[test]
fn units_come_from_the_field_name_suffix() {
    // The naming rule of msgs (common brief: "fields with units in names").
    assert_eq!(unit_of("alpha_rad"), Some("rad"));
    assert_eq!(unit_of("velocity_body_m_s[2]"), Some("m/s"));
    assert_eq!(unit_of("moment_body_n_m[1]"), Some("N m"));
    assert_eq!(unit_of("omega_dot_body_rad_s2[0]"), Some("rad/s^2"));
    assert_eq!(
        unit_of("angular_momentum_body_kg_m2_s[0]"),
        Some("kg m^2/s")
    );
    assert_eq!(unit_of("qbar_pa"), Some("Pa"));
    assert_eq!(unit_of("displacement_m[3][2]"), Some("m"));
    assert_eq!(unit_of("nz_cmd_g"), Some("g"));
    // Load factors and dimensionless numbers have no unit suffix.
    assert_eq!(unit_of("n_z"), None);
    assert_eq!(unit_of("mach"), None);
    assert_eq!(unit_of("throttle"), None);
    assert_eq!(header("position_m"), "position_m [m]");
}

#[test]
fn info_lists_channels_counts_time_and_metadata() {
    let (s, path) = recording();
    let rec = Recording::open(path).unwrap();
    assert!(rec.truncated.is_none());
    let text = info(&rec);
    // 20 s at 0.01 s: steps 0..=2000, one boundary message per step and channel.
    let n = s.last_step + 1;
    assert_eq!(n, 2001);
    for topic in ["/mass_a/state", "/mass_b/state", "/coupling/force_on_a"] {
        let line = text.lines().find(|l| l.contains(topic)).expect(topic);
        assert!(line.contains(&format!(" {n} ")), "{line}");
        assert!(
            line.contains("asesim.MassState") || line.contains("asesim.Force1D"),
            "{line}"
        );
    }
    assert!(text.contains("time:      0 s to 20 s"), "{text}");
    assert!(text.contains("run:       oscillator"), "{text}");
    assert!(text.contains("oscillator.toml"), "{text}");
    assert!(text.contains("ended:     complete"), "{text}");
}

#[test]
fn export_writes_one_csv_per_channel_matching_the_exact_solution() {
    let (s, path) = recording();
    let rec = Recording::open(path).unwrap();
    let dir = scratch("csv");
    let files = export::export_csv(&rec, &dir, &[]).unwrap();
    assert_eq!(files.len(), 4, "{files:?}");
    let text = std::fs::read_to_string(dir.join("mass_a.state.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t_s [s],position_m [m],velocity_m_s [m/s]"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 2001);
    // The exact solution of the chain (matrix exponential, oscillator::exact). RK4 phase
    // error bound (omega dt)^4 omega t / 120 = 1.2e-7 for the faster mode at t = 20 s;
    // tolerance twice that.
    let a: oscillator::MassParams = params(s, "mass_a").try_into().unwrap();
    let b: oscillator::MassParams = params(s, "mass_b").try_into().unwrap();
    let c: oscillator::CouplingParams = params(s, "coupling").try_into().unwrap();
    for row in [&rows[0], &rows[1000], &rows[2000]] {
        let x = oscillator::exact(&a, &b, &c, row[0]);
        assert!(
            (row[1] - x[0]).abs() < 2.4e-7,
            "t {} x {} exact {}",
            row[0],
            row[1],
            x[0]
        );
        assert!(
            (row[2] - x[1]).abs() < 2.4e-7,
            "t {} v {} exact {}",
            row[0],
            row[2],
            x[1]
        );
    }
    assert_eq!(rows[2000][0], 20.0);
    // The CSV holds the recorded float exactly (shortest round-trip form).
    let table = rec.table(rec.channel("/mass_a/state").unwrap());
    assert_eq!(table.rows[1234][0], Some(Cell::Number(rows[1234][1])));
}

#[test]
fn export_flattens_arrays_and_filters_channels() {
    let rec = Recording::from_bytes(
        Path::new("synthetic.mcap"),
        &synthetic(&[(
            "/rigid/state",
            r#"{"v_m_s":150.0,"position_ned_m":[1.0,2.0,-3000.0],"names":["pilot","a,b"],"disp_m":[[1.0,2.0],[3.0,4.0]]}"#,
        )]),
    )
    .unwrap();
    let dir = scratch("flat");
    let files = export::export_csv(&rec, &dir, &["rigid/state".into()]).unwrap();
    let text = std::fs::read_to_string(&files[0]).unwrap();
    assert_eq!(
        text,
        "t_s [s],v_m_s [m/s],position_ned_m[0] [m],position_ned_m[1] [m],position_ned_m[2] [m],\
         names[0],names[1],disp_m[0][0] [m],disp_m[0][1] [m],disp_m[1][0] [m],disp_m[1][1] [m]\n\
         0.5,150,1,2,-3000,pilot,\"a,b\",1,2,3,4\n"
    );
    let e = export::export_csv(&rec, &dir, &["/rigid/nope".into()]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "synthetic.mcap: no channel \"/rigid/nope\"; channels: /rigid/state"
    );
}

/// A small MCAP with one JSON message (at 0.5 s) per (topic, json).
fn synthetic(msgs: &[(&str, &str)]) -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut w = mcap::Writer::new(&mut buf).unwrap();
        let sid = w.add_schema("test", "jsonschema", b"{}").unwrap();
        // An asesim recording has its metadata: the readers refuse a file without.
        w.write_metadata(&mcap::records::Metadata {
            name: "asesim".into(),
            metadata: BTreeMap::new(),
        })
        .unwrap();
        let mut ids = BTreeMap::new();
        for (topic, json) in msgs {
            let id = *ids
                .entry(*topic)
                .or_insert_with(|| w.add_channel(sid, topic, "json", &BTreeMap::new()).unwrap());
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: id,
                    sequence: 0,
                    log_time: 500_000_000,
                    publish_time: 500_000_000,
                },
                json.as_bytes(),
            )
            .unwrap();
        }
        w.finish().unwrap();
    }
    buf.into_inner()
}

#[test]
fn compare_finds_the_largest_difference_and_where() {
    let (_, path) = recording();
    let a = Recording::open(path).unwrap();
    let same = compare::compare(&a, &a, &[]).unwrap();
    assert!(same.within(0.0), "{}", same.report(0.0));
    assert_eq!(same.fields.len(), 6);
    // Perturb mass_a's position at t = 5 s by 1e-3 m (and 1e-6 m at 7 s): the largest
    // difference is the 1e-3 at 5 s, to the rounding of x + 1e-3 (2.2e-16 relative).
    let mut b = a.clone();
    let ch = a.channel("/mass_a/state").unwrap();
    for (t, d) in [(5_000_000_000u64, 1e-3), (7_000_000_000, 1e-6)] {
        let m = b
            .messages
            .iter_mut()
            .find(|m| m.channel == ch && m.log_time_ns == t)
            .unwrap();
        let mut v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let x = v["position_m"].as_f64().unwrap();
        v["position_m"] = (x + d).into();
        m.data = serde_json::to_vec(&v).unwrap();
    }
    let c = compare::compare(&a, &b, &[]).unwrap();
    let f = c
        .fields
        .iter()
        .find(|f| f.field == "position_m" && f.topic == "/mass_a/state")
        .unwrap();
    assert!((f.max_abs - 1e-3).abs() < 1e-15, "{}", f.max_abs);
    assert_eq!(f.t_s, 5.0);
    assert_eq!(f.compared, 2001);
    assert!(c.within(1.1e-3));
    assert!(!c.within(0.9e-3));
    assert!(c.report(1e-4).contains("/mass_a/state:position_m"));
    // A missing channel is a mismatch, whatever the tolerance.
    let mut d = a.clone();
    d.channels[ch].topic = "/mass_a/renamed".into();
    let c = compare::compare(&a, &d, &[]).unwrap();
    assert!(!c.within(f64::INFINITY));
    assert!(
        c.mismatches
            .iter()
            .any(|m| m.contains("/mass_a/state is only in A")),
        "{:?}",
        c.mismatches
    );
    let e = compare::compare(&a, &d, &["/mass_a/state".into()]).unwrap_err();
    assert!(e.to_string().contains("channels: /mass_a/renamed"), "{e}");
}

/// Width and height from a PNG's IHDR chunk (PNG spec: bytes 16..24, big-endian).
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

#[test]
fn plot_writes_png_and_svg_of_the_stated_size() {
    let (_, path) = recording();
    let rec = Recording::open(path).unwrap();
    let sel = rec
        .select(&[
            "/mass_a/state:position_m".into(),
            "/mass_b/state".into(),
            "/coupling/force_on_a".into(),
        ])
        .unwrap();
    assert_eq!(sel[1].columns, ["position_m", "velocity_m_s"]);
    let dir = scratch("plot");
    let opt = plot::PlotOptions::default();
    let png = dir.join("fig.png");
    let size = plot::plot(&rec, &sel, &png, &opt).unwrap();
    // 3 subplots of 260 px under a 40 px title, 1000 px wide.
    assert_eq!(size, (1000, 40 + 3 * 260));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(png_size(&bytes), size);
    // A blank white 1000x820 image compresses to a few kB; three curves with text do not.
    assert!(bytes.len() > 20_000, "{} bytes", bytes.len());
    let svg = dir.join("fig.svg");
    plot::plot(&rec, &sel, &svg, &opt).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.contains("width=\"1000\" height=\"820\""),
        "{}",
        &text[..200]
    );
    // One polyline per curve (4), plus the legend's samples.
    assert!(text.matches("<polyline").count() >= 4);
    assert!(text.contains("t [s]") && text.contains("/mass_b/state"));
    let e = plot::plot(&rec, &sel, &dir.join("fig.jpg"), &opt).unwrap_err();
    assert!(e.to_string().contains(".png or .svg"), "{e}");
}

#[test]
fn select_names_unknown_fields_and_channels() {
    let (_, path) = recording();
    let rec = Recording::open(path).unwrap();
    let e = rec.select(&["/mass_a/state:alpha_rad".into()]).unwrap_err();
    assert!(
        e.to_string().ends_with(
            "channel /mass_a/state has no field \"alpha_rad\"; fields: position_m, velocity_m_s"
        ),
        "{e}"
    );
    let e = rec.select(&["/mass_c/state".into()]).unwrap_err();
    assert!(
        e.to_string().ends_with(
            "no channel \"/mass_c/state\"; channels: /mass_a/state, /mass_b/state, /coupling/force_on_a, /coupling/force_on_b, /coupling/power"
        ) || e.to_string().contains("channels: /mass_a/state"),
        "{e}"
    );
}

#[test]
fn a_file_that_is_not_mcap_is_named_as_such() {
    let dir = scratch("notmcap");
    let p = dir.join("notes.mcap");
    std::fs::write(&p, "this is a text file\n").unwrap();
    let e = Recording::open(&p).unwrap_err();
    assert!(matches!(e, Error::NotMcap { .. }));
    assert!(e.to_string().contains("not an MCAP file"), "{e}");
    let e = Recording::open(&dir.join("missing.mcap")).unwrap_err();
    assert!(e.to_string().contains("missing.mcap"), "{e}");
    // Only the magic: nothing to read.
    std::fs::write(&p, read::MAGIC).unwrap();
    assert!(matches!(
        Recording::open(&p).unwrap_err(),
        Error::Unreadable { .. }
    ));
}

#[test]
fn a_truncated_file_is_read_up_to_the_cut_and_says_so() {
    // 300 s of the oscillator: 30001 steps x 4 channels, several 1 MiB chunks.
    let s = oscillator(300.0);
    let dir = scratch("trunc");
    let full = dir.join("full.mcap");
    let mut r = recorder::Recorder::create(&full, &s, &recorder::RunMeta::default()).unwrap();
    InProcess::new(&s).unwrap().run(&mut r).unwrap();
    r.finish(recorder::Ending::Complete).unwrap();
    let bytes = std::fs::read(&full).unwrap();
    let whole = Recording::from_bytes(&full, &bytes).unwrap();
    assert!(whole.truncated.is_none());
    assert_eq!(whole.messages.len(), 30001 * 4);
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let part = Recording::open(&cut).unwrap();
    let why = part.truncated.clone().expect("truncation reported");
    assert!(why.contains("the file is truncated at offset"), "{why}");
    // What is there is read: some but not all messages, each equal to the original.
    let n = part.messages.len();
    assert!(n > 0 && n < whole.messages.len(), "{n}");
    assert_eq!(part.messages[..], whole.messages[..n]);
    assert!(info(&part).contains("WARNING:   the file is truncated"));
    assert_eq!(part.channels, whole.channels);
}

#[test]
fn foxglove_channels_added_afterwards_equal_the_recorders() {
    // The same derivation (recorder::foxglove) run live and over the file: the
    // transforms and scene must be byte-identical; only the start log line differs.
    let path = root().join("configs/scenarios/f16_level.toml");
    let (mut f, text): (ScenarioFile, String) = load_toml(&path).unwrap();
    f.run.t_end_s = 0.5;
    let s = Scenario::from_file(&path, text, f, &[rigid::DISCIPLINE, aero::DISCIPLINE]).unwrap();
    let dir = scratch("addfox");
    let (plain, live, after) = (
        dir.join("plain.mcap"),
        dir.join("live.mcap"),
        dir.join("after.mcap"),
    );
    for (out, fox) in [(&plain, false), (&live, true)] {
        let opt = fox.then(recorder::foxglove::FoxgloveOptions::default);
        let meta = recorder::RunMeta::default();
        let mut r = recorder::Recorder::create_with_foxglove(out, &s, &meta, opt.as_ref()).unwrap();
        InProcess::new(&s).unwrap().run(&mut r).unwrap();
        r.finish(recorder::Ending::Complete).unwrap();
    }
    let n = foxglove::add_foxglove(
        &Recording::open(&plain).unwrap(),
        &after,
        &Default::default(),
    )
    .unwrap();
    let (a, b) = (
        Recording::open(&live).unwrap(),
        Recording::open(&after).unwrap(),
    );
    assert!(b.truncated.is_none());
    let derived = |r: &Recording, topic: &str| -> Vec<(u64, Vec<u8>)> {
        let c = r.channel(topic).unwrap();
        r.messages_of(c)
            .map(|m| (m.log_time_ns, m.data.clone()))
            .collect()
    };
    for t in ["/foxglove/transforms", "/foxglove/scene"] {
        assert_eq!(derived(&a, t), derived(&b, t), "{t}");
    }
    let logs = derived(&b, "/foxglove/log");
    assert_eq!(logs.len(), derived(&a, "/foxglove/log").len());
    assert_eq!(logs.last(), derived(&a, "/foxglove/log").last());
    // Three transforms a step (world -> ned, ned -> body, world -> horizon), 51 steps.
    assert_eq!(n, 3 * 51 + 6 + logs.len());
    // The raw channels are copied unchanged.
    let cmp = compare::compare(&a, &b, &[]).unwrap();
    assert!(cmp.within(0.0), "{}", cmp.report(0.0));
}

#[test]
fn flight_path_figure_of_the_f16_loop() {
    // The loop manoeuvre (configs/scenarios/f16_loop.toml, 28 s): side and top view
    // with outlines, to scale; the file is checked for its size and content and was
    // looked at (docs/foxglove.md).
    let path = root().join("configs/scenarios/f16_loop.toml");
    let d = [rigid::DISCIPLINE, aero::DISCIPLINE, signals::DISCIPLINE];
    let s = Scenario::load(&path, &d).unwrap();
    let dir = scratch("loop");
    let out = dir.join("loop.mcap");
    let mut r = recorder::Recorder::create(&out, &s, &recorder::RunMeta::default()).unwrap();
    InProcess::new(&s).unwrap().run(&mut r).unwrap();
    r.finish(recorder::Ending::Complete).unwrap();
    let rec = Recording::open(&out).unwrap();
    let png = dir.join("loop.png");
    let opt = plot::PlotOptions {
        subplot_height: 400,
        ..Default::default()
    };
    let size = plot::flight_path(&rec, &png, 8, &opt).unwrap();
    assert_eq!(size, (1000, 40 + 2 * 400));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(png_size(&bytes), size);
    assert!(bytes.len() > 20_000, "{} bytes", bytes.len());
    let svg = dir.join("loop.svg");
    plot::flight_path(&rec, &svg, 8, &opt).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    // The path in each view plus 4 outline lines per silhouette, 8 silhouettes.
    assert!(
        text.matches("<polyline").count() >= 2 + 2 * 4 * 8,
        "{}",
        text.matches("<polyline").count()
    );
    // Without a rigid body there is no path to draw, and the error says why.
    let (_, osc) = recording();
    let e = plot::flight_path(&Recording::open(osc).unwrap(), &png, 8, &opt).unwrap_err();
    assert!(e.to_string().contains("no rigid-body channel"), "{e}");
}
