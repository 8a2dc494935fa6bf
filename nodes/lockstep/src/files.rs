//! The files a run reads. Every loader reads its configuration files through [`read`]
//! (or [`read_to_string`]), which notes (path, bytes, SHA-256) in the registry of the
//! scenario being loaded ([`collect`], opened by [`crate::Scenario::load`]), so the list
//! a recording carries is complete by construction.
//!
//! ```
//! use lockstep::files;
//! let dir = std::env::temp_dir().join(format!("asesim-files-doc-{}", std::process::id()));
//! std::fs::create_dir_all(dir.join("a")).unwrap();
//! std::fs::write(dir.join("a/x.toml"), "x = 1\n").unwrap();
//! std::fs::write(dir.join("y.toml"), "").unwrap();
//! let ((), read) = files::collect(|| {
//!     files::read(&dir.join("a/x.toml")).unwrap();
//!     files::read(&dir.join("y.toml")).unwrap();
//! });
//! let names: Vec<String> = read.named().into_iter().map(|(n, _)| n).collect();
//! assert_eq!(names, ["a/x.toml", "y.toml"]);
//! // SHA-256 of the empty string (FIPS 180-2 test vectors).
//! assert_eq!(read.named()[1].1.sha256, "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

/// One file as it was read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputFile {
    /// Absolute, symbolic links resolved: the file the bytes came from.
    pub path: PathBuf,
    pub bytes: Arc<[u8]>,
    /// SHA-256 of `bytes`, lowercase hex.
    pub sha256: String,
}

/// The files read while loading one scenario, by canonical path.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct InputFiles {
    files: BTreeMap<PathBuf, InputFile>,
}

impl InputFiles {
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Adds the files of `other` not already here.
    pub fn extend(&mut self, other: &InputFiles) {
        for (k, v) in &other.files {
            self.files.entry(k.clone()).or_insert_with(|| v.clone());
        }
    }

    /// The deepest folder that holds every file (`/` if they share none).
    pub fn root(&self) -> PathBuf {
        let mut it = self.files.keys().map(|p| p.parent().unwrap_or(p));
        let Some(first) = it.next() else {
            return PathBuf::new();
        };
        let mut root = first.to_owned();
        for p in it {
            while !p.starts_with(&root) {
                if !root.pop() {
                    break;
                }
            }
        }
        root
    }

    /// Each file with its name relative to [`InputFiles::root`] (`/`-separated), by name.
    pub fn named(&self) -> Vec<(String, &InputFile)> {
        let root = self.root();
        let mut v: Vec<(String, &InputFile)> = self
            .files
            .values()
            .map(|f| (relative_name(&root, &f.path), f))
            .collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    /// The name (as in [`InputFiles::named`]) of the file at `path`, if it was read.
    pub fn name_of(&self, path: &Path) -> Option<String> {
        let c = canonical(path);
        self.files
            .contains_key(&c)
            .then(|| relative_name(&self.root(), &c))
    }
}

fn relative_name(root: &Path, path: &Path) -> String {
    let rel = path.strip_prefix(root).unwrap_or(path);
    rel.components()
        .filter_map(|c| match c {
            Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
            _ => None,
        })
        .collect::<Vec<_>>()
        .join("/")
}

fn canonical(path: &Path) -> PathBuf {
    std::fs::canonicalize(path)
        .or_else(|_| std::path::absolute(path))
        .unwrap_or_else(|_| path.to_owned())
}

/// SHA-256 of `bytes`, lowercase hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let d = ring::digest::digest(&ring::digest::SHA256, bytes);
    d.as_ref().iter().map(|b| format!("{b:02x}")).collect()
}

thread_local! {
    // One registry per open `collect`, innermost last (a scenario load nests the
    // modules' loads).
    static OPEN: RefCell<Vec<BTreeMap<PathBuf, InputFile>>> = const { RefCell::new(Vec::new()) };
}

/// Reads a whole file, noting it in the open registries (if any).
pub fn read(path: &Path) -> std::io::Result<Vec<u8>> {
    let bytes = crate::scenario::read_bounded(path)?;
    let open = OPEN.with(|o| !o.borrow().is_empty());
    if open {
        let key = canonical(path);
        let f = InputFile {
            path: key.clone(),
            sha256: sha256_hex(&bytes),
            bytes: Arc::from(bytes.as_slice()),
        };
        OPEN.with(|o| {
            for reg in o.borrow_mut().iter_mut() {
                // Read twice (a loader and the Foxglove geometry): the first read counts.
                reg.entry(key.clone()).or_insert_with(|| f.clone());
            }
        });
    }
    Ok(bytes)
}

/// [`read`] as UTF-8 text.
pub fn read_to_string(path: &Path) -> std::io::Result<String> {
    String::from_utf8(read(path)?).map_err(|_| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "the file is not UTF-8 text",
        )
    })
}

/// Runs `f` with a registry open on this thread and returns what `f` read through
/// [`read`] (also noted in any registry opened around this one).
pub fn collect<T>(f: impl FnOnce() -> T) -> (T, InputFiles) {
    struct Guard;
    impl Drop for Guard {
        fn drop(&mut self) {
            OPEN.with(|o| o.borrow_mut().pop());
        }
    }
    OPEN.with(|o| o.borrow_mut().push(BTreeMap::new()));
    let g = Guard;
    let r = f();
    let files = OPEN
        .with(|o| o.borrow().last().cloned())
        .unwrap_or_default();
    drop(g);
    (r, InputFiles { files })
}
