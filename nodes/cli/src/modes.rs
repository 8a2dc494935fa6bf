//! `asesim modes`: normal modes of a beam description, written as modal data.

use anyhow::Result;
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct ModesArgs {
    /// The beam description (TOML; format in the `elastic` crate docs).
    pub beam: PathBuf,
    /// The modal data file to write (TOML, the format the elastic node reads).
    #[arg(long, value_name = "FILE.toml")]
    pub out: PathBuf,
    /// For a half-wing on the centerline: the antisymmetric set (default symmetric).
    #[arg(long)]
    pub antisymmetric: bool,
}

pub fn run(a: &ModesArgs) -> Result<()> {
    let set = if a.antisymmetric {
        elastic::BeamSet::Antisymmetric
    } else {
        elastic::BeamSet::Symmetric
    };
    print!("{}", elastic::modes_command(&a.beam, set, &a.out)?);
    Ok(())
}
