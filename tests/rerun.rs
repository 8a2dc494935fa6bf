//! A recording reproduces itself: it carries every file its run read (attachments, with
//! their SHA-256 in `asesim.files`), `asesim rerun` runs it again from the recording
//! alone, in a folder without the configs, and writes the same bytes; `asesim info`
//! lists the files; the recorded git revision is the build's, wherever the scenario is.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use asesim_tests::{bin, read_mcap, root, run_with_timeout, scratch, Ran};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

const TIMEOUT: Duration = Duration::from_secs(240);

/// `asesim ARGS` in the folder `cwd`.
fn asesim(cwd: &Path, args: &[&str]) -> Ran {
    let mut c = Command::new(bin("asesim"));
    c.current_dir(cwd).args(args);
    run_with_timeout(c, TIMEOUT)
}

/// SHA-256 by coreutils' `sha256sum`, not by the code under test.
fn sha256sum(path: &Path) -> String {
    let o = Command::new("sha256sum").arg(path).output().unwrap();
    assert!(o.status.success(), "sha256sum {}", path.display());
    String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .next()
        .unwrap()
        .to_owned()
}

/// The files a config file names, found independently of the loaders: every string
/// value anywhere in it that is the path of an existing file, relative to the file's
/// folder; TOML files named are searched in turn.
fn referenced(file: &Path, out: &mut BTreeSet<PathBuf>) {
    let c = std::fs::canonicalize(file).unwrap();
    if !out.insert(c.clone()) || c.extension().is_none_or(|e| e != "toml") {
        return;
    }
    let text = std::fs::read_to_string(&c).unwrap();
    let value: toml::Value = toml::from_str(&text).unwrap();
    let dir = c.parent().unwrap().to_owned();
    fn strings(v: &toml::Value, acc: &mut Vec<String>) {
        match v {
            toml::Value::String(s) => acc.push(s.clone()),
            toml::Value::Array(a) => a.iter().for_each(|x| strings(x, acc)),
            toml::Value::Table(t) => t.values().for_each(|x| strings(x, acc)),
            _ => {}
        }
    }
    let mut acc = Vec::new();
    strings(&value, &mut acc);
    for s in acc {
        if s.is_empty() || s.contains('\n') {
            continue;
        }
        let p = dir.join(&s);
        if p.is_file() {
            referenced(&p, out);
        }
    }
}

#[test]
fn every_shipped_scenario_carries_every_file_it_references() {
    let mut scenarios: Vec<PathBuf> = std::fs::read_dir(root().join("configs/scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    scenarios.sort();
    assert!(scenarios.len() >= 20, "{} scenarios", scenarios.len());
    let d = scratch("rerun-complete");
    let mut total = 0;
    for sp in &scenarios {
        let s = lockstep::Scenario::load(sp, asesim_nodes::DISCIPLINES).unwrap();
        let read: BTreeSet<PathBuf> = s
            .files
            .named()
            .iter()
            .map(|(_, f)| f.path.clone())
            .collect();
        let mut want = BTreeSet::new();
        referenced(sp, &mut want);
        let missing: Vec<_> = want.difference(&read).collect();
        assert!(
            missing.is_empty(),
            "{}: referenced but not carried: {missing:?}",
            sp.display()
        );
        let root = s.files.root();
        for (name, f) in s.files.named() {
            let on_disk = root.join(&name);
            assert_eq!(on_disk, f.path, "{}: {name}", sp.display());
            assert_eq!(
                sha256sum(&on_disk),
                f.sha256,
                "{}: {name}: the carried hash is not the file's",
                sp.display()
            );
            assert_eq!(*f.bytes, *std::fs::read(&on_disk).unwrap());
        }
        total += s.files.len();
        // What the recorder attaches is that set, byte for byte (the file's header
        // only: no step is run).
        let out = d.join("header.mcap");
        let mut r = recorder::Recorder::create(&out, &s, &recorder::RunMeta::default()).unwrap();
        r.finish(recorder::Ending::Aborted("header only".into()))
            .unwrap();
        let bytes = std::fs::read(&out).unwrap();
        let mut attached = BTreeSet::new();
        for rec in mcap::read::LinearReader::new(&bytes).unwrap() {
            if let mcap::records::Record::Attachment { header, data, .. } = rec.unwrap() {
                let on_disk = s.files.root().join(&header.name);
                assert_eq!(*data, *std::fs::read(&on_disk).unwrap(), "{}", header.name);
                attached.insert(std::fs::canonicalize(on_disk).unwrap());
            }
        }
        assert_eq!(attached, read, "{}", sp.display());
        let md = read_mcap(&out).metadata;
        assert_eq!(md["asesim.files"].len(), read.len(), "{}", sp.display());
    }
    // The F-16 scenarios carry their aircraft, tables, mass, beams and diagrams: far
    // more than one file each.
    assert!(total > 2 * scenarios.len(), "{total} files in all");
    let _ = std::fs::remove_dir_all(&d);
}

/// Records `scenario` (relative to the repository root, as a user types it) from the
/// repository root, then reruns it from a copy of the recording alone in a folder
/// without configs, and compares the bytes.
fn rerun_gives_the_same_bytes(tag: &str, scenario: &str, run: &[&str], rerun: &[&str]) {
    let d = scratch(tag);
    let orig = d.join("orig.mcap");
    let mut args = vec!["run", scenario, "--out", orig.to_str().unwrap()];
    args.extend_from_slice(run);
    let r = asesim(&root(), &args);
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    let alone = d.join("alone");
    std::fs::create_dir_all(&alone).unwrap();
    std::fs::copy(&orig, alone.join("rec.mcap")).unwrap();
    assert!(!alone.join("configs").exists());
    let mut args = vec!["rerun", "rec.mcap", "--out", "again.mcap"];
    args.extend_from_slice(rerun);
    let r = asesim(&alone, &args);
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    assert!(
        !r.stderr.contains("warning"),
        "same build, relative path: no warning expected: {}",
        r.stderr
    );
    let a = std::fs::read(&orig).unwrap();
    let b = std::fs::read(alone.join("again.mcap")).unwrap();
    assert!(
        a == b,
        "{scenario}: the rerun's {} bytes differ from the original's {}",
        b.len(),
        a.len()
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn the_oscillator_reruns_to_the_same_bytes_distributed() {
    rerun_gives_the_same_bytes(
        "rerun-osc",
        "configs/scenarios/oscillator.toml",
        &["--in-process"],
        &[],
    );
}

#[test]
fn the_missiles_on_case_reruns_to_the_same_bytes() {
    // Distributed original, in-process rerun: the two modes write the same file.
    rerun_gives_the_same_bytes(
        "rerun-mo",
        "configs/scenarios/f16_missiles_on.toml",
        &[],
        &["--in-process"],
    );
}

#[test]
fn a_run_id_and_the_foxglove_channels_are_rerun_too() {
    rerun_gives_the_same_bytes(
        "rerun-fox",
        "configs/scenarios/goland_tip_store_flutter.toml",
        &["--in-process", "--foxglove", "--run-id", "other_id"],
        &["--in-process"],
    );
}

/// The offset of `needle` in `hay`, which must hold it once.
fn find_once(hay: &[u8], needle: &[u8]) -> usize {
    let at: Vec<usize> = hay
        .windows(needle.len())
        .enumerate()
        .filter(|(_, w)| *w == needle)
        .map(|(i, _)| i)
        .collect();
    assert_eq!(at.len(), 1, "found {} times", at.len());
    at[0]
}

#[test]
fn info_lists_the_files_and_an_altered_file_is_refused_by_name() {
    let d = scratch("rerun-altered");
    let orig = d.join("mo.mcap");
    let r = asesim(
        &root(),
        &[
            "run",
            "configs/scenarios/f16_missiles_on.toml",
            "--in-process",
            "--out",
            orig.to_str().unwrap(),
        ],
    );
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);

    let r = asesim(&d, &["info", "mo.mcap"]);
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    let rec = read_mcap(&orig);
    let rev = &rec.metadata["asesim"]["git_revision"];
    assert!(
        r.stdout.contains(&format!("built from: git {rev}")),
        "{}",
        r.stdout
    );
    let cfg = root().join("configs");
    for name in [
        "scenarios/f16_missiles_on.toml",
        "aircraft/f16/aero.toml",
        "aircraft/f16/mass.toml",
        "aircraft/f16/fcs/roll_loop_missiles_on.toml",
        "beams/f16_wing_tip_missile.toml",
    ] {
        let f = cfg.join(name);
        let size = std::fs::metadata(&f).unwrap().len();
        let hash = sha256sum(&f);
        let line = r
            .stdout
            .lines()
            .find(|l| l.split_whitespace().next() == Some(name))
            .unwrap_or_else(|| panic!("info does not list {name}:\n{}", r.stdout));
        let cols: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(cols[1], size.to_string(), "{line}");
        assert_eq!(cols[2], hash, "{line}");
        assert_eq!(rec.metadata["asesim.files"][name], hash);
    }

    // A copy with the Foxglove channels added carries the files too.
    let r = asesim(&d, &["foxglove", "mo.mcap", "--out", "fx.mcap"]);
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    let r = asesim(&d, &["info", "fx.mcap"]);
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    assert!(
        r.stdout.contains("beams/f16_wing_tip_missile.toml") && !r.stdout.contains("NOT ATTACHED"),
        "{}",
        r.stdout
    );

    // One byte of the attached mass file changed, the attachment's CRC set to 0 ("not
    // computed", MCAP spec) so that only the hash can tell.
    let mass = std::fs::read(cfg.join("aircraft/f16/mass.toml")).unwrap();
    let mut bytes = std::fs::read(&orig).unwrap();
    let at = find_once(&bytes, &mass);
    let mid = at + mass.len() / 2;
    bytes[mid] = if bytes[mid] == b'1' { b'2' } else { b'1' };
    let end = at + mass.len();
    bytes[end..end + 4].copy_from_slice(&[0; 4]);
    std::fs::write(d.join("altered.mcap"), &bytes).unwrap();
    let r = asesim(&d, &["rerun", "altered.mcap", "--in-process"]);
    assert!(!r.status.success(), "an altered file was rerun");
    assert!(
        r.stderr.contains("'aircraft/f16/mass.toml'") && r.stderr.contains("SHA-256"),
        "{}",
        r.stderr
    );
    assert!(!d.join("altered.rerun.mcap").exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn the_git_revision_is_the_builds_wherever_the_scenario_is() {
    // The oscillator copied out of the repository: the recording still names the
    // revision the binaries were built from (it used to name the scenario folder's,
    // `unknown` here).
    let d = scratch("rerun-rev");
    std::fs::copy(
        root().join("configs/scenarios/oscillator.toml"),
        d.join("osc.toml"),
    )
    .unwrap();
    let r = asesim(
        &d,
        &["run", "osc.toml", "--in-process", "--out", "osc.mcap"],
    );
    assert!(r.status.success(), "{}\n{}", r.stdout, r.stderr);
    let rev = read_mcap(&d.join("osc.mcap")).metadata["asesim"]["git_revision"].clone();
    let head = Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(root())
        .output();
    match head {
        Ok(o) if o.status.success() => {
            let (hash, rest) = rev.split_at(rev.len().min(40));
            assert!(
                hash.len() == 40 && hash.bytes().all(|b| b.is_ascii_hexdigit()),
                "{rev}"
            );
            assert!(rest.is_empty() || rest == "-dirty", "{rev}");
        }
        // Built without git: the stamp says so.
        _ => assert_eq!(rev, "unknown"),
    }
    let _ = std::fs::remove_dir_all(&d);
}
