//! The one error type of diagram loading and checking.

use std::fmt;
use std::path::PathBuf;

/// An error in a diagram file: the file, the block (its path through the subsystem
/// instances, e.g. `roll/act_left/rate`), the field or port, and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct FcsError {
    pub file: PathBuf,
    pub block: String,
    pub field: String,
    pub message: String,
}

impl fmt::Display for FcsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if !self.block.is_empty() {
            write!(f, ": block '{}'", self.block)?;
        }
        if !self.field.is_empty() {
            write!(f, ": {}", self.field)?;
        }
        write!(f, ": {}", self.message)
    }
}

impl FcsError {
    pub fn new(
        file: impl Into<PathBuf>,
        block: impl Into<String>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self {
            file: file.into(),
            block: block.into(),
            field: field.into(),
            message: message.into(),
        }
    }
}
