//! The run directory a process of the pair writes into: whole files written atomically (a
//! temporary file next to the target, renamed into place, so a reader never sees half a report),
//! and the typed reading of those files back, with errors that name the file and the field.
//!
//! Streamed CSV records are not written here but by the writer threads of
//! [`crate::process::RecordStream`]: they grow while the process runs, so a killed process
//! leaves every row it finished.

use serde::de::DeserializeOwned;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A file of the run directory that could not be written or read back.
#[derive(Debug, thiserror::Error)]
pub enum RunFileError {
    /// The file system refused.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The file's content is not the expected type (a missing, renamed or unknown field, a
    /// value of the wrong type): the parser's message names the field.
    #[error("{}: {reason}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        reason: String,
    },
}

impl RunFileError {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    fn parse(path: &Path, reason: impl ToString) -> Self {
        Self::Parse {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        }
    }
}

/// The directory one run's files go into.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunDir {
    path: PathBuf,
}

impl RunDir {
    /// The run directory at `path`, created if missing.
    pub fn create(path: &Path) -> Result<Self, RunFileError> {
        std::fs::create_dir_all(path).map_err(|e| RunFileError::io(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
        })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The path of file `name` in the directory.
    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// Writes `name` as pretty JSON (with a final newline), atomically.
    pub fn write_json<T: Serialize>(&self, name: &str, value: &T) -> Result<(), RunFileError> {
        let path = self.file(name);
        let text =
            serde_json::to_string_pretty(value).map_err(|e| RunFileError::parse(&path, e))?;
        write_atomically(&path, (text + "\n").as_bytes())
    }

    /// Writes `name` as TOML, atomically.
    pub fn write_toml<T: Serialize>(&self, name: &str, value: &T) -> Result<(), RunFileError> {
        let path = self.file(name);
        let text = toml::to_string(value).map_err(|e| RunFileError::parse(&path, e))?;
        write_atomically(&path, text.as_bytes())
    }
}

/// Writes `bytes` to `path` atomically: into a temporary file in the same directory, synced,
/// then renamed over `path`. On error the temporary is removed and `path` is untouched.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), RunFileError> {
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let result = std::fs::File::create(&tmp)
        .and_then(|mut f| f.write_all(bytes).and_then(|()| f.sync_all()))
        .and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(RunFileError::io(path, e));
    }
    Ok(())
}

/// Reads the JSON file `path` as a `T`; a missing or renamed field is an error naming the file
/// and the field.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, RunFileError> {
    let text = std::fs::read_to_string(path).map_err(|e| RunFileError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| RunFileError::parse(path, e))
}

/// Reads the TOML file `path` as a `T`; a missing or renamed field is an error naming the file
/// and the field.
pub fn read_toml<T: DeserializeOwned>(path: &Path) -> Result<T, RunFileError> {
    let text = std::fs::read_to_string(path).map_err(|e| RunFileError::io(path, e))?;
    toml::from_str(&text).map_err(|e| RunFileError::parse(path, e))
}

/// Reads the CSV file `path` (with a header) as rows of `T`, by column name. A process stopped
/// by a signal can leave its last line cut: a last row that does not parse is dropped; any other
/// bad row, or a missing column, is an error naming the file, the row and the field.
pub fn read_csv<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>, RunFileError> {
    let mut reader = csv::Reader::from_path(path).map_err(|e| match e.into_kind() {
        csv::ErrorKind::Io(e) => RunFileError::io(path, e),
        other => RunFileError::parse(path, format!("{other:?}")),
    })?;
    let mut rows = Vec::new();
    let mut failed: Option<csv::Error> = None;
    for row in reader.deserialize::<T>() {
        if let Some(e) = failed.take() {
            return Err(RunFileError::parse(path, e));
        }
        match row {
            Ok(r) => rows.push(r),
            Err(e) => failed = Some(e),
        }
    }
    // A file whose only row is bad is not a cut tail but a wrong file.
    match failed {
        Some(e) if rows.is_empty() => Err(RunFileError::parse(path, e)),
        _ => Ok(rows),
    }
}
