//! One error for every unreadable or inconsistent dataset file: where it is and how to fix it.

use std::path::{Path, PathBuf};

/// What is wrong with a dataset or reconstruction folder, as one line a user can act on:
/// `FILE[:LINE][, column C]: WHAT; FIX`.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetError {
    pub file: PathBuf,
    /// 1-based line, where the problem is on one.
    pub line: Option<usize>,
    pub column: Option<String>,
    pub what: String,
    pub fix: String,
}

impl DatasetError {
    pub fn new(file: &Path, what: impl Into<String>, fix: impl Into<String>) -> DatasetError {
        DatasetError {
            file: file.to_path_buf(),
            line: None,
            column: None,
            what: what.into(),
            fix: fix.into(),
        }
    }

    pub fn at_line(mut self, line: usize) -> DatasetError {
        self.line = Some(line);
        self
    }

    pub fn in_column(mut self, column: &str) -> DatasetError {
        self.column = Some(column.to_string());
        self
    }

    /// A file that cannot be read at all.
    pub fn unreadable(file: &Path, e: impl std::fmt::Display, fix: &str) -> DatasetError {
        DatasetError::new(file, format!("cannot read: {e}"), fix)
    }
}

impl std::fmt::Display for DatasetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(c) = &self.column {
            write!(f, ", column `{c}`")?;
        }
        write!(f, ": {}", self.what)?;
        if !self.fix.is_empty() {
            write!(f, "; {}", self.fix)?;
        }
        Ok(())
    }
}

impl std::error::Error for DatasetError {}

impl From<DatasetError> for String {
    fn from(e: DatasetError) -> String {
        e.to_string()
    }
}
