//! The control-file format of `kmpc simulate`: a CSV with the header `t,a_x,delta_f` (columns in
//! any order, no others), one row per piecewise-constant control. Parsing only; the schedule
//! rules (start at 0, increasing times, limits) are [`crate::replay::ControlSchedule`]'s.

use std::io::Read;

/// Control rows `(t, a_x, delta_f)`, each with the file line it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlRows {
    /// The rows in file order.
    pub rows: Vec<(f64, f64, f64)>,
    /// The 1-based file line of each row.
    pub lines: Vec<usize>,
}

/// Why a control file was refused: where (`name:line`, or `name` alone) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{place}: {reason}")]
pub struct ControlCsvError {
    /// `file:line`, or the file name when no line applies.
    pub place: String,
    /// What is wrong.
    pub reason: String,
}

const COLUMNS: [&str; 3] = ["t", "a_x", "delta_f"];

/// Reads `t,a_x,delta_f` rows from `input`; `name` names the file in errors.
pub fn read_control_rows(mut input: impl Read, name: &str) -> Result<ControlRows, ControlCsvError> {
    let refuse = |place: String, reason: String| ControlCsvError { place, reason };
    let mut bytes = Vec::new();
    input
        .read_to_end(&mut bytes)
        .map_err(|e| refuse(name.to_string(), format!("cannot read: {e}")))?;
    // The file line a record starts on: the csv crate counts no blank lines and starts a
    // record's position before the blank lines that precede it.
    let line_at = |p: &csv::Position| {
        let start = bytes[p.byte() as usize..]
            .iter()
            .position(|&b| b != b'\n' && b != b'\r')
            .map_or(bytes.len(), |skip| p.byte() as usize + skip);
        1 + bytes[..start].iter().filter(|&&b| b == b'\n').count()
    };
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(bytes.as_slice());
    let headers = reader
        .headers()
        .map_err(|e| refuse(format!("{name}:1"), format!("cannot read the header: {e}")))?
        .clone();
    let mut cols = [0; 3];
    for (slot, want) in cols.iter_mut().zip(COLUMNS) {
        *slot = headers.iter().position(|h| h == want).ok_or_else(|| {
            refuse(
                format!("{name}:1"),
                format!("missing column `{want}` (the header must be `t,a_x,delta_f`)"),
            )
        })?;
    }
    if let Some(extra) = headers.iter().find(|h| !COLUMNS.contains(h)) {
        return Err(refuse(
            format!("{name}:1"),
            format!("unknown column `{extra}` (the header must be `t,a_x,delta_f`)"),
        ));
    }
    let mut out = ControlRows {
        rows: Vec::new(),
        lines: Vec::new(),
    };
    for record in reader.records() {
        let record = record.map_err(|e| {
            let place = e
                .position()
                .map_or(name.to_string(), |p| format!("{name}:{}", line_at(p)));
            refuse(place, format!("malformed CSV: {e}"))
        })?;
        let line = record.position().map_or(0, line_at);
        let mut value = [0.0; 3];
        for (k, &c) in cols.iter().enumerate() {
            let text = record.get(c).unwrap_or("");
            value[k] = text.parse::<f64>().map_err(|_| {
                refuse(
                    format!("{name}:{line}"),
                    format!("column `{}`: `{text}` is not a number", COLUMNS[k]),
                )
            })?;
        }
        out.rows.push((value[0], value[1], value[2]));
        out.lines.push(line);
    }
    if out.rows.is_empty() {
        return Err(refuse(
            name.to_string(),
            "no control rows after the header".to_string(),
        ));
    }
    Ok(out)
}
