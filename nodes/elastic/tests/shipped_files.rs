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
