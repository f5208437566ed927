//! Reading TOML configuration files (the parameter set, the controller configuration): one
//! error type and one parse path, so that every file names the file and the key the same way.

use serde::de::DeserializeOwned;
use std::path::Path;

/// Why a configuration file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file that was asked for.
        path: String,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// The TOML text is malformed, has an unknown or missing key, or a value of the wrong type.
    #[error("{origin}: {message}")]
    Syntax {
        /// The file name, or `<built-in>`.
        origin: String,
        /// The TOML parser's message, which names the key and the line.
        message: String,
    },
    /// A value parsed but cannot work.
    #[error("{origin}: key `{key}` = {value}: {reason}")]
    Invalid {
        /// The file name, or `<built-in>`.
        origin: String,
        /// Dotted key, e.g. `vehicle.m`.
        key: String,
        /// The offending value.
        value: f64,
        /// What is wrong with it.
        reason: String,
    },
}

impl ConfigFileError {
    /// An [`ConfigFileError::Invalid`] for `key` in `origin`.
    pub fn invalid(origin: &str, key: &str, value: f64, reason: &str) -> Self {
        ConfigFileError::Invalid {
            origin: origin.to_string(),
            key: key.to_string(),
            value,
            reason: reason.to_string(),
        }
    }
}

/// Parses TOML `text` into `T` (unknown keys are refused by `T`'s serde attributes); `origin`
/// names the source in messages.
pub fn parse<T: DeserializeOwned>(text: &str, origin: &str) -> Result<T, ConfigFileError> {
    toml::from_str(text).map_err(|e| ConfigFileError::Syntax {
        origin: origin.to_string(),
        message: e.to_string().trim_end().to_string(),
    })
}

/// Reads `path` and parses it into `T`; returns the value and the origin name for validation
/// messages.
pub fn load<T: DeserializeOwned>(path: &Path) -> Result<(T, String), ConfigFileError> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigFileError::Io {
        path: origin.clone(),
        source,
    })?;
    Ok((parse(&text, &origin)?, origin))
}
