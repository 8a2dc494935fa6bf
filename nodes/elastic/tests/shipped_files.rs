//! The modal files shipped under configs/ are what the generators produce; run with
//! ASESIM_REGENERATE=1 to rewrite them after a deliberate change.
#![allow(clippy::unwrap_used, clippy::panic, clippy::needless_range_loop)]

use elastic::{typical_section_modes, BeamModel, BeamSet, ModalData, TypicalSection};
use std::path::{Path, PathBuf};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn check_or_write(path: &Path, data: &ModalData) {
    if std::env::var_os("ASESIM_REGENERATE").is_some() {
        data.write(path).unwrap();
    }
    let shipped = ModalData::load(path).unwrap();
    assert_eq!(&shipped, data, "{} is stale: regenerate it", path.display());
}

#[test]
fn typical_section_file_is_current() {
    let d = typical_section_modes(&TypicalSection::hodges_pierce()).unwrap();
    check_or_write(&configs().join("modal/typical_section.toml"), &d);
}

#[test]
fn goland_modal_file_is_current() {
    let b = BeamModel::load(&configs().join("beams/goland_wing.toml")).unwrap();
    let d = b.modes(BeamSet::Symmetric).unwrap();
    check_or_write(&configs().join("modal/goland_wing.toml"), &d);
}

#[test]
fn every_modal_and_beam_file_loads() {
    let mut n = 0;
    for (sub, beam) in [("modal", false), ("beams", true)] {
        for e in std::fs::read_dir(configs().join(sub)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().and_then(|x| x.to_str()) != Some("toml") {
                continue;
            }
            if beam {
                BeamModel::load(&p).unwrap_or_else(|e| panic!("{e}"));
            } else {
                ModalData::load(&p).unwrap_or_else(|e| panic!("{e}"));
            }
            n += 1;
        }
    }
    assert!(n >= 4);
}
