//! Stamps the build's git revision into `ASESIM_GIT_REVISION` (`recorder::BUILD_REVISION`):
//! `git rev-parse HEAD`, with `-dirty` when tracked files had uncommitted changes, or
//! `unknown` without git or a repository.
//!
//! Rerun only when HEAD or the branch it names moves (a commit, a checkout), so an edit
//! elsewhere does not rebuild this crate and the zenoh-dependent crates above it; the
//! dirty flag is therefore the tree's state at the last such move or clean build.

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let o = Command::new("git")
        .args(args)
        .current_dir(dir)
        .output()
        .ok()?;
    o.status
        .success()
        .then(|| String::from_utf8_lossy(&o.stdout).trim().to_owned())
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let rev = match git(&dir, &["rev-parse", "HEAD"]) {
        Some(rev) if !rev.is_empty() => {
            let dirty = git(&dir, &["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty {
                format!("{rev}-dirty")
            } else {
                rev
            }
        }
        _ => "unknown".to_owned(),
    };
    let abs = |p: String| {
        let p = PathBuf::from(p);
        if p.is_absolute() {
            p
        } else {
            dir.join(p)
        }
    };
    if let Some(gd) = git(&dir, &["rev-parse", "--git-dir"]).map(abs) {
        println!("cargo:rerun-if-changed={}", gd.join("HEAD").display());
        // The branch's ref lives in the common folder (shared by worktrees), loose or packed.
        let common = git(&dir, &["rev-parse", "--git-common-dir"])
            .map(abs)
            .unwrap_or(gd);
        let mut watch = vec![common.join("packed-refs")];
        if let Some(r) = git(&dir, &["symbolic-ref", "-q", "HEAD"]) {
            watch.push(common.join(r));
        }
        // A path that does not exist would rerun this script on every build.
        for p in watch.iter().filter(|p| p.exists()) {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
    println!("cargo:rustc-env=ASESIM_GIT_REVISION={rev}");
}
