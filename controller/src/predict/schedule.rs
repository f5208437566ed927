//! The scheduling law of the scheduled KMPC (`lhs-sched`): eq. (29) of the paper, generalised
//! from two LHS models to the family of shipped LHS models between two control ranges.
//!
//! Eq. (29): `K = K_L + (alpha_f - alpha_f,L,min) / (alpha_f,U,min - alpha_f,L,min) (K_U - K_L)`.
//! Here the weight `w = clamp((a - alpha_lo) / (alpha_hi - alpha_lo), 0, 1)` of the scheduling
//! variable `a` sets a CR `c = cr_lo + w (cr_hi - cr_lo)`, and `K(c)` interpolates the family
//! linearly in CR between its two neighbouring members. With a family of only `cr_lo` and `cr_hi`
//! this is eq. (29) exactly; the members between them make `K(c)` pass through every trained
//! model instead of along one straight line from `K_L` to `K_U`.

use crate::config::{ScheduleConfig, ScheduleVariable};
use kmpc_koopman::{KoopmanModel, LHS_CRS};

/// What the scheduled model used in one solve: the scheduling variable and the point chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SchedulePoint {
    /// The scheduling variable |alpha_f| [rad].
    pub alpha_f: f64,
    /// The CR [%] of the model whose prediction was used (the blend point of the two
    /// neighbouring exact maps, or the nearest map's CR without blending).
    pub cr: f64,
}

/// A scheduling law for one T_update: the family's CR range, eq. (29)'s anchors and the
/// scheduling variable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TUpdateLaw {
    /// The execution horizon it is for [s].
    pub t_update: f64,
    /// The scheduling variable.
    pub variable: ScheduleVariable,
    /// Lowest and highest CR of the family [%].
    pub cr: [f64; 2],
    /// |alpha_f| of the lowest and of the highest CR [rad].
    pub alpha: [f64; 2],
}

/// The laws per T_update (docs/scheduled-kmpc.md#scheduling-on-t_update): the family starts
/// at the best fixed CR of the CR x T_update study (70 % at 0.1 s, 70-80 % at 0.2 s) and reaches
/// one member above it, the upper anchor is wide (1 rad: the law leaves the lower member only at
/// large slips) and the variable is the current slip. Chosen by closed-loop success on the
/// frontier 8 x 6 grid among 572 laws, then checked on the frontier 11 x 11 and the paper 6 x 6
/// grids: a law fitted to the benchmark, not derived from the NRMSE curves.
pub const T_UPDATE_LAWS: [TUpdateLaw; 2] = [
    TUpdateLaw {
        t_update: 0.1,
        variable: ScheduleVariable::Current,
        cr: [70.0, 80.0],
        alpha: [0.19, 1.0],
    },
    TUpdateLaw {
        t_update: 0.2,
        variable: ScheduleVariable::Current,
        cr: [80.0, 90.0],
        alpha: [0.31, 1.0],
    },
];

impl ScheduleConfig {
    /// The law in force at `t_update` [s]: with `by_t_update`, the [`T_UPDATE_LAWS`] entry for
    /// it (family, anchors and variable; the maps' subdivisions and blending stay), else these
    /// settings.
    pub fn law_for(&self, t_update: f64) -> ScheduleConfig {
        let law = T_UPDATE_LAWS
            .iter()
            .find(|l| self.by_t_update && (l.t_update - t_update).abs() < 1e-9);
        match law {
            Some(l) => ScheduleConfig {
                variable: l.variable,
                cr_lo: l.cr[0],
                cr_hi: l.cr[1],
                alpha_lo: l.alpha[0],
                alpha_hi: l.alpha[1],
                ..*self
            },
            None => *self,
        }
    }

    /// The CR [%] scheduled for |alpha_f| = `alpha`: `cr_lo + w (cr_hi - cr_lo)` with eq. (29)'s
    /// weight `w = clamp((alpha - alpha_lo) / (alpha_hi - alpha_lo), 0, 1)`.
    pub fn cr_of(&self, alpha: f64) -> f64 {
        let w = ((alpha - self.alpha_lo) / (self.alpha_hi - self.alpha_lo)).clamp(0.0, 1.0);
        // A NaN slip (never from a valid state) falls back to the lowest CR.
        let w = if w.is_nan() { 0.0 } else { w };
        self.cr_lo + w * (self.cr_hi - self.cr_lo)
    }

    /// The family: the shipped LHS CRs [%] in `[cr_lo, cr_hi]`, ascending.
    pub fn family(&self) -> Vec<f64> {
        LHS_CRS
            .iter()
            .copied()
            .filter(|c| (self.cr_lo..=self.cr_hi).contains(c))
            .collect()
    }

    /// The CRs [%] of the exact prediction maps: every family CR and `subdivisions - 1` equally
    /// spaced points inside each interval between neighbours, ascending.
    pub fn grid(&self) -> Vec<f64> {
        let family = self.family();
        let s = self.subdivisions.max(1);
        let mut grid = Vec::with_capacity((family.len().max(1) - 1) * s + 1);
        for pair in family.windows(2) {
            for i in 0..s {
                grid.push(pair[0] + (pair[1] - pair[0]) * i as f64 / s as f64);
            }
        }
        grid.extend(family.last());
        grid
    }
}

/// The interval of an ascending `grid` holding `c`: `(i, w)` with
/// `c = (1 - w) grid[i] + w grid[i + 1]`, `w` in `[0, 1)`; `w = 0` at a grid point and beyond the
/// ends (clamped: `(0, 0)` below, `(len - 1, 0)` above), so `grid[i + 1]` is needed only when
/// `w > 0`.
pub fn bracket(grid: &[f64], c: f64) -> (usize, f64) {
    let last = grid.len() - 1;
    if c.is_nan() || c <= grid[0] {
        return (0, 0.0);
    }
    if c >= grid[last] {
        return (last, 0.0);
    }
    // The grid is short (at most 6 x 16 + 1 points): a linear scan is as fast as a bisection.
    let i = grid
        .iter()
        .rposition(|g| *g <= c)
        .unwrap_or(0)
        .min(last - 1);
    let w = (c - grid[i]) / (grid[i + 1] - grid[i]);
    (i, w)
}

/// `K(c)`: the `family` (pairs of CR [%] and model, ascending in CR) interpolated linearly in CR
/// between its neighbouring members (eq. (29) on each interval); a member's model itself at its
/// own CR (bit for bit), the end members beyond the ends. `None` when two members do not share
/// the basis.
pub fn model_at(family: &[(f64, KoopmanModel)], c: f64) -> Option<KoopmanModel> {
    let crs: Vec<f64> = family.iter().map(|(cr, _)| *cr).collect();
    let (i, w) = bracket(&crs, c);
    if w == 0.0 {
        return Some(family[i].1.clone());
    }
    family[i].1.blend(&family[i + 1].1, w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_law_at_a_t_update_with_its_own_replaces_family_anchors_and_variable() {
        let base = ScheduleConfig::default();
        let at_01 = base.law_for(0.1);
        assert_eq!((at_01.cr_lo, at_01.cr_hi), (70.0, 80.0));
        assert_eq!((at_01.alpha_lo, at_01.alpha_hi), (0.19, 1.0));
        assert_eq!(at_01.variable, ScheduleVariable::Current);
        assert_eq!(at_01.subdivisions, base.subdivisions);
        assert_eq!(base.law_for(0.2).cr_lo, 80.0);
        assert_eq!(base.law_for(0.3), base, "no law of its own: the keys");
        let off = ScheduleConfig {
            by_t_update: false,
            ..base
        };
        assert_eq!(off.law_for(0.1), off);
        for law in T_UPDATE_LAWS {
            base.law_for(law.t_update)
                .validate("T_UPDATE_LAWS")
                .unwrap();
        }
    }

    #[test]
    fn the_law_clamps_and_is_linear_between_the_anchors() {
        let s = ScheduleConfig::default();
        assert_eq!(s.cr_of(0.0), s.cr_lo);
        assert_eq!(s.cr_of(1.0), s.cr_hi);
        assert_eq!(s.cr_of(f64::NAN), s.cr_lo);
        let mid = 0.5 * (s.alpha_lo + s.alpha_hi);
        assert!((s.cr_of(mid) - 0.5 * (s.cr_lo + s.cr_hi)).abs() < 1e-12);
    }

    #[test]
    fn the_grid_holds_every_family_member_and_the_subdivisions() {
        let mut s = ScheduleConfig {
            cr_lo: 40.0,
            cr_hi: 70.0,
            subdivisions: 2,
            ..ScheduleConfig::default()
        };
        assert_eq!(s.family(), vec![40.0, 50.0, 60.0, 70.0]);
        assert_eq!(s.grid(), vec![40.0, 45.0, 50.0, 55.0, 60.0, 65.0, 70.0]);
        s.subdivisions = 1;
        assert_eq!(s.grid(), s.family());
    }

    #[test]
    fn bracket_finds_the_interval_and_clamps() {
        let g = [40.0, 50.0, 70.0];
        assert_eq!(bracket(&g, 30.0), (0, 0.0));
        assert_eq!(bracket(&g, 40.0), (0, 0.0));
        assert_eq!(bracket(&g, 45.0), (0, 0.5));
        assert_eq!(bracket(&g, 50.0), (1, 0.0));
        assert_eq!(bracket(&g, 65.0), (1, 0.75));
        assert_eq!(bracket(&g, 70.0), (2, 0.0));
        assert_eq!(bracket(&g, 90.0), (2, 0.0));
        assert_eq!(bracket(&g, f64::NAN), (0, 0.0));
    }
}
