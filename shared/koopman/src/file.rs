//! The model file format (`.kmodel`), version 1.
//!
//! ```text
//! kmpc-koopman-model 1 bytes=<payload length> sha256=<hex of SHA-256 over the payload>
//! <payload: one line of JSON>
//! ```
//!
//! The payload is self-describing: the lifting (`z = [x, y, Phi]`, the lifted states, the
//! monomial exponents and the scaling box), the training metadata, and A, B and every N_j of
//! eq. (15) as row-major arrays with their shapes; a roll model (issue #21) also the roll range of
//! its basis and its LTR read-out `C_L`, `D_L`, `E_j` (optional fields: a planar model's file is
//! as before). Floats are written by serde_json in the
//! shortest form that parses back to the same bits and read back with its exact
//! (`float_roundtrip`) parser, so a save/load round trip is bit-exact.
//!
//! Loading refuses, each with a [`ModelFileError`] naming the file and the reason: a file that is
//! not a model file, another format version, a truncated or damaged payload (length and
//! checksum), malformed JSON, wrong dimensions, and non-finite entries.

use super::basis::{MonomialBasis, TrainingBox, DEGREE, NPHI, NS};
use super::model::{KoopmanModel, LtrReadout, TrainingMeta, NU};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::Path;

/// First word of every model file.
pub const MAGIC: &str = "kmpc-koopman-model";
/// The format version this code writes and reads.
pub const VERSION: u32 = 1;

/// Why a model file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    /// The name is not one of the standard models.
    #[error("`{0}` is not a standard model (known: ol1/ol2-cr40/70/100, lhs-cr40/50/60/70/80/90/100 and ltf)")]
    UnknownStandard(String),
    /// The file could not be read.
    #[error("cannot read model file {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// The first line is not a model-file header.
    #[error("{path}: not a kmpc model file (the first line must start with `{MAGIC} <version>`)")]
    NotAModel {
        /// The file.
        path: String,
    },
    /// The file has another format version.
    #[error("{path}: model file format version {found} is not supported (this kmpc reads version {VERSION}); retrain with `kmpc train`")]
    Version {
        /// The file.
        path: String,
        /// The version in the header.
        found: String,
    },
    /// The payload is shorter or longer than the header says.
    #[error("{path}: truncated or damaged: the header announces {expected} payload bytes, the file holds {found}")]
    Length {
        /// The file.
        path: String,
        /// Announced length.
        expected: usize,
        /// Actual length.
        found: usize,
    },
    /// The payload's SHA-256 differs from the header's.
    #[error("{path}: damaged: the payload's SHA-256 is {found}, the header says {expected}")]
    Checksum {
        /// The file.
        path: String,
        /// Checksum in the header.
        expected: String,
        /// Checksum of the payload.
        found: String,
    },
    /// The payload is not the expected JSON.
    #[error("{path}: malformed payload: {message}")]
    Syntax {
        /// The file.
        path: String,
        /// The JSON parser's message (with line and column).
        message: String,
    },
    /// A matrix or the basis has the wrong size.
    #[error("{path}: wrong dimensions: {reason}")]
    Dimensions {
        /// The file.
        path: String,
        /// What does not fit.
        reason: String,
    },
    /// A matrix entry is NaN or infinite (stored as JSON `null`).
    #[error("{path}: non-finite entry in {matrix} at row-major index {index}")]
    NonFinite {
        /// The file.
        path: String,
        /// Matrix name (A, B, N[j]).
        matrix: String,
        /// Row-major index of the entry.
        index: usize,
    },
    /// Another value is out of range (e.g. the scaling box).
    #[error("{path}: invalid model: {reason}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
}

/// A matrix as stored: shape and row-major entries (`None` marks a non-finite value).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredMatrix {
    rows: usize,
    cols: usize,
    row_major: Vec<Option<f64>>,
}

/// The lifting as stored.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredBasis {
    /// Human-readable definition.
    lifting: String,
    lifted_states: Vec<String>,
    degree: usize,
    scaling: TrainingBox,
    exponents: Vec<[u8; NS]>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Payload {
    model: String,
    nz: usize,
    nu: usize,
    basis: StoredBasis,
    meta: TrainingMeta,
    a: StoredMatrix,
    b: StoredMatrix,
    n: Vec<StoredMatrix>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ltr: Option<StoredLtr>,
}

/// The LTR read-out as stored: the transfer `tau = C_L z + (D_L + sum_j z_j E_j) u` and the
/// axle-load sensitivity `kappa` (`LTR = tau / (1 + kappa a_x)`; absent, as in files written
/// before it existed, it is zero: the read-out is the LTR itself).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredLtr {
    c: StoredMatrix,
    d: StoredMatrix,
    e: Vec<StoredMatrix>,
    #[serde(default, skip_serializing_if = "is_zero_pair")]
    load_sensitivity: [f64; 2],
    /// The multi-step calibration the rows were scaled by (absent: `[1, 1]`, uncalibrated).
    #[serde(default = "uncalibrated", skip_serializing_if = "is_uncalibrated")]
    calibration: [f64; 2],
}

fn is_zero_pair(v: &[f64; 2]) -> bool {
    *v == [0.0; 2]
}

fn uncalibrated() -> [f64; 2] {
    [1.0; 2]
}

fn is_uncalibrated(v: &[f64; 2]) -> bool {
    *v == [1.0; 2]
}

fn store(m: &DMatrix<f64>) -> StoredMatrix {
    StoredMatrix {
        rows: m.nrows(),
        cols: m.ncols(),
        row_major: (0..m.nrows())
            .flat_map(|i| (0..m.ncols()).map(move |j| (i, j)))
            .map(|ij| Some(m[ij]).filter(|v| v.is_finite()))
            .collect(),
    }
}

/// Hex SHA-256 of `bytes`.
fn sha256_hex(bytes: &[u8]) -> String {
    format!("{:x}", Sha256::digest(bytes))
}

/// Wraps a payload in the version-1 header (length and checksum). Exposed so tests and tools
/// can build deliberately altered but correctly sealed files.
pub fn seal(payload: &str) -> String {
    format!(
        "{MAGIC} {VERSION} bytes={} sha256={}\n{payload}",
        payload.len(),
        sha256_hex(payload.as_bytes())
    )
}

/// The file text of `model`. `Err` when the model has the wrong shape or non-finite entries
/// (nothing invalid is ever written).
pub fn to_text(model: &KoopmanModel) -> Result<String, ModelFileError> {
    model
        .check_shape()
        .map_err(|reason| ModelFileError::Invalid {
            path: "<model being saved>".into(),
            reason,
        })?;
    let payload = Payload {
        model: "bilinear Koopman, eq. (15): z' = A z + B u + sum_j z_j N_j u, u = [a_x, delta_f]"
            .into(),
        nz: model.nz(),
        nu: NU,
        basis: StoredBasis {
            lifting: "z = [x, y, Phi]; Phi = prod_k s_k^e_k, s_k = (xi_k - (lo_k + hi_k)/2) / ((hi_k - lo_k)/2)".into(),
            lifted_states: lifted_state_names(&model.basis),
            degree: DEGREE,
            scaling: model.basis.scaling,
            exponents: model.basis.exponents.clone(),
        },
        meta: model.meta.clone(),
        a: store(&model.a),
        b: store(&model.b),
        n: model.n.iter().map(store).collect(),
        ltr: model.ltr.as_ref().map(|l| StoredLtr {
            c: store(&l.c),
            d: store(&l.d),
            e: l.e.iter().map(store).collect(),
            load_sensitivity: l.load_sensitivity,
            calibration: l.calibration,
        }),
    };
    let json = serde_json::to_string(&payload).map_err(|e| ModelFileError::Invalid {
        path: "<model being saved>".into(),
        reason: e.to_string(),
    })?;
    Ok(seal(&json))
}

/// The names of the lifted states of `basis`: (r, V, psi, U), then (phi, p) for a roll basis.
fn lifted_state_names(basis: &MonomialBasis) -> Vec<String> {
    let roll: &[&str] = if basis.has_roll() { &["phi", "p"] } else { &[] };
    ["r", "V", "psi", "U"]
        .iter()
        .chain(roll)
        .map(|s| s.to_string())
        .collect()
}

/// Parses a model file's text; `path` names it in errors.
pub fn from_text(text: &str, path: &str) -> Result<KoopmanModel, ModelFileError> {
    let p = || path.to_string();
    let (header, payload) = text
        .split_once('\n')
        .ok_or_else(|| ModelFileError::NotAModel { path: p() })?;
    let words: Vec<&str> = header.split(' ').collect();
    if words.first() != Some(&MAGIC) || words.len() < 2 {
        return Err(ModelFileError::NotAModel { path: p() });
    }
    if words[1] != VERSION.to_string() {
        return Err(ModelFileError::Version {
            path: p(),
            found: words[1].to_string(),
        });
    }
    let field = |key: &str| {
        words[2..]
            .iter()
            .find_map(|w| w.strip_prefix(key))
            .ok_or_else(|| ModelFileError::NotAModel { path: p() })
    };
    let expected: usize = field("bytes=")?
        .parse()
        .map_err(|_| ModelFileError::NotAModel { path: p() })?;
    if payload.len() != expected {
        return Err(ModelFileError::Length {
            path: p(),
            expected,
            found: payload.len(),
        });
    }
    let found = sha256_hex(payload.as_bytes());
    let sum = field("sha256=")?;
    if found != sum {
        return Err(ModelFileError::Checksum {
            path: p(),
            expected: sum.to_string(),
            found,
        });
    }
    let stored: Payload = serde_json::from_str(payload).map_err(|e| ModelFileError::Syntax {
        path: p(),
        message: e.to_string(),
    })?;
    decode(stored, path)
}

/// Checks a parsed payload and builds the model.
fn decode(s: Payload, path: &str) -> Result<KoopmanModel, ModelFileError> {
    let dims = |reason: String| ModelFileError::Dimensions {
        path: path.to_string(),
        reason,
    };
    let invalid = |reason: String| ModelFileError::Invalid {
        path: path.to_string(),
        reason,
    };
    if s.basis.exponents.len() != NPHI || s.basis.degree != DEGREE {
        return Err(dims(format!(
            "basis has {} terms of degree {}; expected {NPHI} of degree {DEGREE}",
            s.basis.exponents.len(),
            s.basis.degree
        )));
    }
    s.basis.scaling.validate().map_err(invalid)?;
    let basis = MonomialBasis::with_exponents(s.basis.scaling, s.basis.exponents);
    let nz = basis.nz();
    if s.nz != nz || s.nu != NU {
        return Err(dims(format!(
            "nz = {}, nu = {}; the basis gives nz = {nz}, and this kmpc uses nu = {NU}",
            s.nz, s.nu
        )));
    }
    if s.basis.lifted_states != lifted_state_names(&basis) {
        return Err(dims(format!(
            "lifted states {:?}; the basis lifts {:?}",
            s.basis.lifted_states,
            lifted_state_names(&basis)
        )));
    }
    let a = load_matrix(path, "A", s.a, nz, nz)?;
    let b = load_matrix(path, "B", s.b, nz, NU)?;
    let n = load_per_entry(path, "N", s.n, nz, nz)?;
    let ltr = match s.ltr {
        Some(l) => Some(LtrReadout {
            c: load_matrix(path, "C_L", l.c, 2, nz)?,
            d: load_matrix(path, "D_L", l.d, 2, NU)?,
            e: load_per_entry(path, "E", l.e, nz, 2)?,
            load_sensitivity: l.load_sensitivity,
            calibration: l.calibration,
        }),
        None => None,
    };
    if let Some(l) = &ltr {
        l.check_load_sensitivity().map_err(invalid)?;
        l.check_calibration().map_err(invalid)?;
    }
    check_roll_plant(&s.meta, &basis, ltr.is_some()).map_err(invalid)?;
    Ok(KoopmanModel {
        basis,
        a,
        b,
        n,
        ltr,
        meta: s.meta,
    })
}

/// `Err(reason)` unless the metadata's roll plant fits the model: an LTR read-out exactly with a
/// roll plant, `dynamic` exactly with roll coordinates in the basis, and no other name.
fn check_roll_plant(meta: &TrainingMeta, basis: &MonomialBasis, ltr: bool) -> Result<(), String> {
    if ltr != meta.roll_plant.is_some() {
        return Err(
            "an LTR read-out needs the roll plant in the metadata, and the roll plant's \
                    model needs its read-out"
                .into(),
        );
    }
    match meta.roll_plant.as_deref() {
        None => Ok(()),
        Some("dynamic") if basis.has_roll() => Ok(()),
        Some("quasi-static") if !basis.has_roll() => Ok(()),
        Some(plant @ ("dynamic" | "quasi-static")) => Err(format!(
            "a model of the {plant} roll plant {} roll coordinates in its basis",
            if basis.has_roll() {
                "must have no"
            } else {
                "needs"
            }
        )),
        Some(other) => Err(format!(
            "unknown roll plant `{other}` (expected `dynamic` or `quasi-static`)"
        )),
    }
}

/// Matrix `name` of the file at `path`, which must be `rows x cols` and finite.
fn load_matrix(
    path: &str,
    name: &str,
    m: StoredMatrix,
    rows: usize,
    cols: usize,
) -> Result<DMatrix<f64>, ModelFileError> {
    if m.rows != rows || m.cols != cols || m.row_major.len() != rows * cols {
        return Err(ModelFileError::Dimensions {
            path: path.to_string(),
            reason: format!(
                "{name} is {}x{} with {} entries; expected {rows}x{cols}",
                m.rows,
                m.cols,
                m.row_major.len()
            ),
        });
    }
    let mut out = DMatrix::zeros(rows, cols);
    for (index, v) in m.row_major.iter().enumerate() {
        match v {
            Some(v) if v.is_finite() => out[(index / cols, index % cols)] = *v,
            _ => {
                return Err(ModelFileError::NonFinite {
                    path: path.to_string(),
                    matrix: name.to_string(),
                    index,
                })
            }
        }
    }
    Ok(out)
}

/// The `nz` matrices `name[j]` (one per lifted coordinate, each `rows x 2`) of the file at
/// `path`: N_j, or the read-out's E_j.
fn load_per_entry(
    path: &str,
    name: &str,
    ms: Vec<StoredMatrix>,
    nz: usize,
    rows: usize,
) -> Result<Vec<DMatrix<f64>>, ModelFileError> {
    if ms.len() != nz {
        return Err(ModelFileError::Dimensions {
            path: path.to_string(),
            reason: format!("{name} has {} entries; expected {nz}", ms.len()),
        });
    }
    ms.into_iter()
        .enumerate()
        .map(|(j, m)| load_matrix(path, &format!("{name}[{j}]"), m, rows, NU))
        .collect()
}

/// Loads a model file.
pub fn load(path: &Path) -> Result<KoopmanModel, ModelFileError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ModelFileError::Io {
        path: name.clone(),
        source,
    })?;
    from_text(&text, &name)
}
