//! The lifting function of Sec. III-B: z = [x, y, Phi_xi(r, V, psi, U)], where Phi_xi are all
//! monomials of the scaled states up to total degree 4 (eq. (16) uses "fourth-order polynomials";
//! with the constant there are C(8, 4) = 70 of them).
//!
//! A basis trained on the dynamic roll plant (issue #21, docs/rollover.md) appends the scaled
//! roll angle and rate: z = [x, y, Phi_xi, s_phi, s_p] ([`TrainingBox::roll`]). They enter
//! linearly, as the roll dynamics do to first order (a spring, a damper and the lateral
//! acceleration's moment); the lateral acceleration itself, a_y = V' + r U, depends on the steer
//! and is read off the fitted model, not lifted.
//!
//! Each lifted coordinate state `s_k = (xi_k - center_k) / half_width_k` is in [-1, 1] over the
//! training box ([`TrainingBox`]); raw U^4 would be about 1e6 and ruin the conditioning of the
//! fit. Evaluation writes into a caller-owned slice and never allocates.

use kmpc_vehicle::vehicle::{State, PSI, R, U, V, X, Y};
use serde::{Deserialize, Serialize};

/// Number of lifted coordinates taken from the state: (r, V, psi, U).
pub const NS: usize = 4;
/// Maximal total degree of the monomials.
pub const DEGREE: usize = 4;
/// Number of monomials of degree <= 4 in 4 variables, the constant included: C(8, 4).
pub const NPHI: usize = 70;
/// Length of the planar lifted state z = [x, y, Phi] (eq. (15)'s n-tilde).
pub const NZ: usize = NPHI + 2;
/// Number of lifted roll coordinates (phi, p) of a roll basis.
pub const NROLL: usize = 2;
/// Length of the lifted state of a roll basis, z = [x, y, Phi, s_phi, s_p].
pub const NZ_ROLL: usize = NZ + NROLL;
/// Position of Phi's first entry (the constant 1) inside z.
pub const PHI0: usize = 2;
/// State indices of the lifted coordinates, in the order of the exponents.
pub const LIFTED_STATES: [usize; NS] = [R, V, PSI, U];

/// The box of (r, V, psi, U) that the basis is scaled over and that LHS samples (Sec. III-C).
///
/// The default ([`TrainingBox::standard`]) covers the scenario grid and its frontier (U0 15..40
/// m/s, braking down to 10 m/s), the heading tube of the scenario (|psi| <= 0.5 rad plus a margin)
/// and the yaw rates and lateral speeds of aggressive lane changes up to tire saturation
/// (|r| <= 0.8 rad/s, |V| <= 2.5 m/s, i.e. body slip up to about 0.25 rad at 10 m/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingBox {
    /// Lower bounds of (r [rad/s], V [m/s], psi [rad], U [m/s]).
    pub lo: [f64; NS],
    /// Upper bounds of (r, V, psi, U).
    pub hi: [f64; NS],
    /// The range of the roll angle and rate of a basis with roll coordinates (the dynamic roll
    /// plant's models); `None` for the planar lifting.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll: Option<RollRange>,
}

/// The range of (phi [rad], p [rad/s]) a roll basis is scaled over and LHS samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RollRange {
    /// Lower bounds of (phi, p).
    pub lo: [f64; NROLL],
    /// Upper bounds of (phi, p).
    pub hi: [f64; NROLL],
}

impl RollRange {
    /// The standard range: |phi| <= 0.15 rad and |p| <= 0.8 rad/s. The largest roll angle of
    /// any method's paper-grid run on the nominal set, failed runs included, is 0.138 rad
    /// (results/rollover).
    pub fn standard() -> Self {
        Self {
            lo: [-0.15, -0.8],
            hi: [0.15, 0.8],
        }
    }
}

impl TrainingBox {
    /// The box every standard model is trained and scaled over.
    pub fn standard() -> Self {
        Self {
            lo: [-0.8, -2.5, -0.6, 10.0],
            hi: [0.8, 2.5, 0.6, 40.0],
            roll: None,
        }
    }

    /// The standard box with the standard roll range (the dynamic roll plant's models).
    pub fn standard_roll() -> Self {
        Self {
            roll: Some(RollRange::standard()),
            ..Self::standard()
        }
    }

    /// Centre of the box per lifted coordinate.
    pub fn center(&self, k: usize) -> f64 {
        0.5 * (self.lo[k] + self.hi[k])
    }

    /// Half width of the box per lifted coordinate.
    pub fn half_width(&self, k: usize) -> f64 {
        0.5 * (self.hi[k] - self.lo[k])
    }

    /// `true` when (r, V, psi, U) of `xi` lie inside the box.
    pub fn contains(&self, xi: &State) -> bool {
        LIFTED_STATES
            .iter()
            .enumerate()
            .all(|(k, &i)| xi[i] >= self.lo[k] && xi[i] <= self.hi[k])
    }

    /// `Err(reason)` unless every bound is finite and lo < hi.
    pub fn validate(&self) -> Result<(), String> {
        let roll = self.roll.map(|r| (r.lo, r.hi));
        let pairs = self
            .lo
            .iter()
            .zip(&self.hi)
            .chain(roll.iter().flat_map(|(lo, hi)| lo.iter().zip(hi)));
        let names = ["r", "V", "psi", "U", "phi (roll range)", "p (roll range)"];
        for (name, (lo, hi)) in names.iter().zip(pairs) {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(format!(
                    "training box coordinate {name} has bounds [{lo}, {hi}]; need finite lo < hi"
                ));
            }
        }
        Ok(())
    }
}

/// The monomial basis Phi_xi of eq. (16): exponents in graded lexicographic order (the constant
/// first, then r, V, psi, U, then the degree-2 terms, ...), evaluated on the scaled states.
#[derive(Debug, Clone, PartialEq)]
pub struct MonomialBasis {
    /// The box the states are scaled over.
    pub scaling: TrainingBox,
    /// Exponents of (r, V, psi, U) per term; `exponents[0]` is the constant.
    pub exponents: Vec<[u8; NS]>,
    center: [f64; NS],
    inv_half: [f64; NS],
    /// Centre and inverse half width of (phi, p) of a roll basis.
    roll: Option<([f64; NROLL], [f64; NROLL])>,
}

impl MonomialBasis {
    /// The degree-4 basis scaled over `scaling` (which must pass [`TrainingBox::validate`]).
    pub fn new(scaling: TrainingBox) -> Self {
        let mut exponents = Vec::with_capacity(NPHI);
        for degree in 0..=DEGREE as u8 {
            // Graded lexicographic: within a degree, higher powers of earlier variables first.
            for a in (0..=degree).rev() {
                for b in (0..=degree - a).rev() {
                    for c in (0..=degree - a - b).rev() {
                        exponents.push([a, b, c, degree - a - b - c]);
                    }
                }
            }
        }
        debug_assert_eq!(exponents.len(), NPHI);
        Self::with_exponents(scaling, exponents)
    }

    /// A basis with explicitly given exponents (as stored in a model file).
    pub fn with_exponents(scaling: TrainingBox, exponents: Vec<[u8; NS]>) -> Self {
        let center = std::array::from_fn(|k| scaling.center(k));
        let inv_half = std::array::from_fn(|k| 1.0 / scaling.half_width(k));
        let roll = scaling.roll.map(|r| {
            (
                std::array::from_fn(|k| 0.5 * (r.lo[k] + r.hi[k])),
                std::array::from_fn(|k| 2.0 / (r.hi[k] - r.lo[k])),
            )
        });
        Self {
            scaling,
            exponents,
            center,
            inv_half,
            roll,
        }
    }

    /// True when the lifted state carries the roll coordinates (a dynamic roll plant's basis).
    pub fn has_roll(&self) -> bool {
        self.roll.is_some()
    }

    /// Number of observables after `[x, y]`: the monomials and the roll coordinates.
    pub fn observables(&self) -> usize {
        self.exponents.len() + if self.has_roll() { NROLL } else { 0 }
    }

    /// Length of the lifted state: [`NZ`], or [`NZ_ROLL`] with roll coordinates.
    pub fn nz(&self) -> usize {
        PHI0 + self.observables()
    }

    /// Index of the scaled roll angle (`c` = 0) or rate (`c` = 1) in z; `None` without roll
    /// coordinates.
    pub fn roll_index(&self, c: usize) -> Option<usize> {
        self.roll.map(|_| self.roll0() + c)
    }

    /// Where the roll coordinates start in z (after the monomials).
    fn roll0(&self) -> usize {
        PHI0 + self.exponents.len()
    }

    /// The scaled lifted coordinates s_k = (xi_k - c_k) / h_k of (r, V, psi, U).
    pub fn scaled(&self, xi: &State) -> [f64; NS] {
        std::array::from_fn(|k| (xi[LIFTED_STATES[k]] - self.center[k]) * self.inv_half[k])
    }

    /// Powers s_k^0..s_k^4 of each scaled coordinate.
    fn powers(&self, xi: &State) -> [[f64; DEGREE + 1]; NS] {
        let s = self.scaled(xi);
        std::array::from_fn(|k| {
            let mut p = [1.0; DEGREE + 1];
            for d in 1..=DEGREE {
                p[d] = p[d - 1] * s[k];
            }
            p
        })
    }

    /// Phi_xi(xi) into `phi` (length [`NPHI`]); no allocation.
    pub fn phi_into(&self, xi: &State, phi: &mut [f64]) {
        let p = self.powers(xi);
        for (out, e) in phi.iter_mut().zip(&self.exponents) {
            *out = p[0][e[0] as usize]
                * p[1][e[1] as usize]
                * p[2][e[2] as usize]
                * p[3][e[3] as usize];
        }
    }

    /// The lifted state z = [x, y, Phi_xi(r, V, psi, U)] into `z` (length [`Self::nz`]), upright
    /// (phi = p = 0) for a roll basis; no allocation.
    pub fn lift_into(&self, xi: &State, z: &mut [f64]) {
        self.lift_with_roll_into(xi, [0.0; NROLL], z);
    }

    /// The lifted state at the roll angle and rate `roll` = `[phi, p]` (ignored by a planar
    /// basis) into `z` (length [`Self::nz`]); no allocation.
    pub fn lift_with_roll_into(&self, xi: &State, roll: [f64; NROLL], z: &mut [f64]) {
        z[0] = xi[X];
        z[1] = xi[Y];
        self.phi_into(xi, &mut z[PHI0..PHI0 + NPHI]);
        if let Some((center, inv_half)) = self.roll {
            for c in 0..NROLL {
                z[self.roll0() + c] = (roll[c] - center[c]) * inv_half[c];
            }
        }
    }

    /// The rate of the roll coordinates, `[phi', p'] / h` (the chain rule of a linear term), into
    /// the last [`NROLL`] entries of `zdot`; nothing for a planar basis.
    pub fn roll_derivative_into(&self, roll_dot: [f64; NROLL], zdot: &mut [f64]) {
        if let Some((_, inv_half)) = self.roll {
            for c in 0..NROLL {
                zdot[self.roll0() + c] = roll_dot[c] * inv_half[c];
            }
        }
    }

    /// Recovers `[phi, p]` from a lifted state (upright for a planar basis).
    pub fn roll_from_lifted(&self, z: &[f64]) -> [f64; NROLL] {
        match self.roll {
            Some((center, inv_half)) => {
                std::array::from_fn(|c| z[self.roll0() + c] / inv_half[c] + center[c])
            }
            None => [0.0; NROLL],
        }
    }

    /// Time derivative of [x, y, Phi] along `xi_dot` by the chain rule, dz/dt = dz/dxi * xi_dot
    /// (eq. (9)), into `zdot` (its first [`NZ`] entries; a roll basis's rates come from
    /// [`Self::roll_derivative_into`]); no allocation. This is the exact snapshot derivative q of
    /// eq. (10).
    pub fn lift_derivative_into(&self, xi: &State, xi_dot: &State, zdot: &mut [f64]) {
        let p = self.powers(xi);
        // Rate of each scaled coordinate: s_k' = xi_k' / h_k.
        let sdot: [f64; NS] = std::array::from_fn(|k| xi_dot[LIFTED_STATES[k]] * self.inv_half[k]);
        zdot[0] = xi_dot[X];
        zdot[1] = xi_dot[Y];
        for (out, e) in zdot[PHI0..PHI0 + NPHI].iter_mut().zip(&self.exponents) {
            let mut total = 0.0;
            for k in 0..NS {
                let ek = e[k] as usize;
                if ek == 0 {
                    continue;
                }
                let mut term = ek as f64 * p[k][ek - 1] * sdot[k];
                for (j, pj) in p.iter().enumerate() {
                    if j != k {
                        term *= pj[e[j] as usize];
                    }
                }
                total += term;
            }
            *out = total;
        }
    }

    /// Index inside Phi of the first-degree term of lifted coordinate `k` (0 = r, ..., 3 = U).
    pub fn linear_term(&self, k: usize) -> usize {
        let mut e = [0u8; NS];
        e[k] = 1;
        self.exponents
            .iter()
            .position(|x| *x == e)
            .expect("the basis contains every linear term")
    }

    /// Recovers the physical rate of lifted coordinate `k` from a lifted-state rate `zdot`:
    /// xi_k' = h_k * s_k' (the linear terms of Phi carry the state).
    pub fn state_rate(&self, k: usize, zdot: &[f64]) -> f64 {
        zdot[PHI0 + self.linear_term(k)] / self.inv_half[k]
    }

    /// Recovers the state [x, y, r, V, psi, U] from a lifted state `z` (from its linear terms).
    pub fn state_from_lifted(&self, z: &[f64]) -> State {
        let mut xi = State::zeros();
        xi[X] = z[0];
        xi[Y] = z[1];
        for (k, &i) in LIFTED_STATES.iter().enumerate() {
            xi[i] = z[PHI0 + self.linear_term(k)] / self.inv_half[k] + self.center[k];
        }
        xi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seventy_distinct_terms_of_degree_at_most_four() {
        let b = MonomialBasis::new(TrainingBox::standard());
        assert_eq!(b.exponents.len(), NPHI);
        assert_eq!(b.exponents[0], [0, 0, 0, 0]);
        let mut sorted = b.exponents.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), NPHI);
        assert!(b
            .exponents
            .iter()
            .all(|e| e.iter().sum::<u8>() as usize <= DEGREE));
    }

    #[test]
    fn chain_rule_matches_central_difference() {
        let b = MonomialBasis::new(TrainingBox::standard());
        let xi = State::from([3.0, -1.0, 0.3, -0.7, 0.2, 22.0]);
        let xdot = State::from([21.0, 4.0, -0.5, 1.5, 0.3, -2.0]);
        let mut zd = [0.0; NZ];
        b.lift_derivative_into(&xi, &xdot, &mut zd);
        let h = 1e-6;
        let (mut zp, mut zm) = ([0.0; NZ], [0.0; NZ]);
        b.lift_into(&(xi + xdot * h), &mut zp);
        b.lift_into(&(xi - xdot * h), &mut zm);
        for i in 0..NZ {
            let fd = (zp[i] - zm[i]) / (2.0 * h);
            assert!(
                (fd - zd[i]).abs() < 1e-6 * (1.0 + fd.abs()),
                "term {i}: {fd} vs {}",
                zd[i]
            );
        }
    }

    #[test]
    fn state_recovers_from_lift() {
        let b = MonomialBasis::new(TrainingBox::standard());
        let xi = State::from([3.0, -1.0, 0.3, -0.7, 0.2, 22.0]);
        let mut z = [0.0; NZ];
        b.lift_into(&xi, &mut z);
        assert!((b.state_from_lifted(&z) - xi).norm() < 1e-12);
    }
}
