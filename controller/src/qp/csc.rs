//! One CSC builder for every sparse QP matrix: triplets `(row, col, value, slot)` in any order,
//! sorted column-major into a [`CscMatrix`], with a table from each caller-chosen slot key to the
//! entry's position in the values, for in-place value updates (Clarabel's `update_A/P`).

use clarabel::algebra::CscMatrix;

/// Where the entries pushed with a slot key ended up in the CSC values.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Slots {
    /// Position in the values of each key (`usize::MAX`: never pushed).
    nz: Vec<usize>,
}

impl Slots {
    /// Position in the CSC values of the entry pushed with `key`.
    pub fn nz(&self, key: usize) -> usize {
        self.nz[key]
    }

    /// Writes `value` into `values` at the entry pushed with `key`.
    pub fn set(&self, values: &mut [f64], key: usize, value: f64) {
        values[self.nz[key]] = value;
    }
}

/// Triplets of a sparse matrix being built.
#[derive(Debug, Clone)]
pub struct CscBuilder {
    rows: usize,
    cols: usize,
    keys: usize,
    triplets: Vec<(usize, usize, f64, Option<usize>)>,
}

impl CscBuilder {
    /// An empty `rows x cols` matrix whose slot keys are `0..keys`.
    pub fn new(rows: usize, cols: usize, keys: usize) -> Self {
        Self {
            rows,
            cols,
            keys,
            triplets: Vec::new(),
        }
    }

    /// Adds the entry `(row, col) = value` (each position at most once).
    pub fn push(&mut self, row: usize, col: usize, value: f64) {
        self.triplets.push((row, col, value, None));
    }

    /// Adds the entry `(row, col) = value` and remembers its position under `key`.
    pub fn push_slot(&mut self, row: usize, col: usize, value: f64, key: usize) {
        debug_assert!(key < self.keys);
        self.triplets.push((row, col, value, Some(key)));
    }

    /// Adds the entry with an optional slot key.
    pub fn push_opt(&mut self, row: usize, col: usize, value: f64, key: Option<usize>) {
        self.triplets.push((row, col, value, key));
    }

    /// The CSC matrix (entries sorted by column, then row) and the slot table.
    pub fn build(mut self) -> (CscMatrix<f64>, Slots) {
        self.triplets.sort_by_key(|t| (t.1, t.0));
        let mut colptr = vec![0; self.cols + 1];
        let mut rowval = Vec::with_capacity(self.triplets.len());
        let mut values = Vec::with_capacity(self.triplets.len());
        let mut nz = vec![usize::MAX; self.keys];
        for (i, &(r, c, v, key)) in self.triplets.iter().enumerate() {
            colptr[c + 1] += 1;
            rowval.push(r);
            values.push(v);
            if let Some(k) = key {
                nz[k] = i;
            }
        }
        for c in 0..self.cols {
            colptr[c + 1] += colptr[c];
        }
        let matrix = CscMatrix::new(self.rows, self.cols, colptr, rowval, values);
        (matrix, Slots { nz })
    }
}
