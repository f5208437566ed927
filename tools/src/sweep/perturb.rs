//! `kmpc sweep --perturb`: the ranges of the plant mismatch knobs
//! ([`kmpc_vehicle::mismatch::Knob`]) and the draws over them, one set per scenario point.
//!
//! `--perturb "mu=0.5..1.0,mass=0.9..1.3,delay_ms=0..40"` gives each knob a range (or one value,
//! `mu=0.7`); `--draws N` draws a Latin hypercube of N mismatches over the ranges for every
//! scenario point (seeded by `--seed` and the point's index), or with `--perturb-grid` every
//! combination of N evenly spaced levels per range. Every formulation flies the same draws
//! (common random numbers), so their differences are not sampling noise; a run's measurement
//! noise is seeded by its scenario point and draw ([`point_seed`]), the same for every
//! formulation too.

use anyhow::{bail, Result};
use kmpc_koopman::data::latin_hypercube_rows;
use kmpc_vehicle::mismatch::{Knob, PlantMismatch};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Most plant draws per scenario point.
pub const MAX_DRAWS: usize = 100_000;

/// One knob's range: `lo..hi` (equal for a fixed value).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KnobRange {
    /// The knob's name ([`Knob::name`]).
    pub knob: String,
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

/// The parsed `--perturb` value: the knobs that differ from nominal, in the order given.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PerturbSpec {
    /// The ranges.
    pub ranges: Vec<KnobRange>,
}

/// How the draws cover the ranges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Design {
    /// A Latin hypercube of `--draws` points per scenario point.
    LatinHypercube,
    /// Every combination of `--draws` levels per range (ends included).
    Grid,
}

impl KnobRange {
    /// The knob.
    pub fn knob(&self) -> Knob {
        Knob::from_name(&self.knob).expect("checked when parsed")
    }

    /// True when the range is wider than a point (the knob varies between draws).
    pub fn varies(&self) -> bool {
        self.hi > self.lo
    }
}

impl PerturbSpec {
    /// Parses `name=lo..hi` or `name=value` entries separated by commas; refuses an unknown
    /// name, a repeated one, `lo > hi` and values the plant cannot take, naming the entry.
    pub fn parse(text: &str) -> Result<Self> {
        let mut ranges: Vec<KnobRange> = Vec::new();
        for entry in text.split(',').map(str::trim).filter(|e| !e.is_empty()) {
            let range = parse_entry(entry)?;
            if ranges.iter().any(|r| r.knob == range.knob) {
                bail!("--perturb entry `{entry}`: `{}` is given twice", range.knob);
            }
            ranges.push(range);
        }
        Ok(Self { ranges })
    }

    /// True when no knob is perturbed.
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }

    /// The ranges wider than a point.
    pub fn varied(&self) -> impl Iterator<Item = &KnobRange> {
        self.ranges.iter().filter(|r| r.varies())
    }

    /// How many draws each scenario point gets: `draws` for the Latin hypercube, `draws` to the
    /// power of the varied knobs for the grid, 1 when no knob varies and no noise is set (the
    /// draws would be the same plant); `None` when that is more than [`MAX_DRAWS`].
    pub fn draw_count(&self, design: Design, draws: usize) -> Option<usize> {
        let noisy = self
            .mismatch_at(&vec![0.0; self.ranges.len()])
            .noise_sigma()
            .iter()
            .any(|&s| s > 0.0);
        let count = match design {
            _ if self.is_empty() || (self.varied().count() == 0 && !noisy) => Some(1),
            Design::LatinHypercube => Some(draws),
            Design::Grid => u32::try_from(self.varied().count())
                .ok()
                .and_then(|k| draws.checked_pow(k)),
        };
        count.filter(|&n| n <= MAX_DRAWS)
    }

    /// The draws of scenario point `point`: `draws` mismatches for the Latin hypercube (seeded
    /// by `seed` and `point`), `draws` to the power of the varied knobs for the grid (the same
    /// for every point); one nominal mismatch without ranges.
    pub fn draws(
        &self,
        design: Design,
        draws: usize,
        seed: u64,
        point: usize,
    ) -> Vec<PlantMismatch> {
        if self.is_empty() {
            return vec![PlantMismatch::nominal()];
        }
        if self.draw_count(design, draws) == Some(1) {
            return vec![self.mismatch_at(&vec![0.0; self.ranges.len()])];
        }
        let unit_points = match design {
            Design::LatinHypercube => {
                let mut rng = ChaCha8Rng::seed_from_u64(point_seed(seed, point));
                latin_hypercube_rows(draws, self.ranges.len(), &mut rng)
            }
            Design::Grid => {
                let varied: Vec<usize> = (0..self.ranges.len())
                    .filter(|&i| self.ranges[i].varies())
                    .collect();
                grid_levels(draws, varied.len())
                    .into_iter()
                    .map(|levels| {
                        let mut w = vec![0.0; self.ranges.len()];
                        for (&i, level) in varied.iter().zip(levels) {
                            w[i] = level;
                        }
                        w
                    })
                    .collect()
            }
        };
        unit_points.iter().map(|w| self.mismatch_at(w)).collect()
    }

    /// The mismatch at unit coordinates `w` (one per range, in [0, 1]).
    fn mismatch_at(&self, w: &[f64]) -> PlantMismatch {
        let mut m = PlantMismatch::nominal();
        for (range, &w) in self.ranges.iter().zip(w) {
            let value = range.lo + w * (range.hi - range.lo);
            m.set(range.knob(), value.clamp(range.lo, range.hi))
                .expect("both ends were checked");
        }
        m
    }
}

/// One `--perturb` entry.
fn parse_entry(entry: &str) -> Result<KnobRange> {
    let Some((name, value)) = entry.split_once('=') else {
        bail!("--perturb entry `{entry}`: expected name=lo..hi or name=value");
    };
    let name = name.trim();
    let Some(knob) = Knob::from_name(name) else {
        let known: Vec<&str> = Knob::ALL.iter().map(|k| k.name()).collect();
        bail!(
            "--perturb entry `{entry}`: unknown name `{name}` (known: {})",
            known.join(", ")
        );
    };
    let number = |s: &str| -> Result<f64> {
        match s.trim().parse::<f64>() {
            Ok(x) if !x.is_nan() => Ok(x),
            _ => bail!("--perturb entry `{entry}`: `{}` is not a number", s.trim()),
        }
    };
    let (lo, hi) = match value.split_once("..") {
        Some((lo, hi)) => (number(lo)?, number(hi)?),
        None => {
            let x = number(value)?;
            (x, x)
        }
    };
    if lo > hi {
        bail!("--perturb entry `{entry}`: the lower end {lo} is above the upper end {hi}");
    }
    if lo < hi && !(lo.is_finite() && hi.is_finite()) {
        bail!(
            "--perturb entry `{entry}`: a range needs finite ends (give `{name}=inf` alone for no limit)"
        );
    }
    for end in [lo, hi] {
        if let Err(reason) = knob.check(end) {
            bail!("--perturb entry `{entry}`: {reason}");
        }
    }
    Ok(KnobRange {
        knob: name.to_string(),
        lo,
        hi,
    })
}

/// The seed of scenario point `point`'s draws (and of its runs' measurement noise): the sweep's
/// seed and the point's index through SplitMix64, so neighbouring points do not share streams.
pub fn point_seed(seed: u64, point: usize) -> u64 {
    let mut z = seed ^ (point as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Every combination of `levels` evenly spaced unit coordinates (0 and 1 included; 0.5 for one
/// level) in `dims` dimensions, the first dimension changing slowest.
fn grid_levels(levels: usize, dims: usize) -> Vec<Vec<f64>> {
    let level = |i: usize| {
        if levels > 1 {
            i as f64 / (levels - 1) as f64
        } else {
            0.5
        }
    };
    let count = levels.pow(dims as u32);
    (0..count)
        .map(|mut k| {
            let mut w = vec![0.0; dims];
            for d in (0..dims).rev() {
                w[d] = level(k % levels);
                k /= levels;
            }
            w
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_ranges_and_single_values() {
        let spec = PerturbSpec::parse("mu=0.5..1.0, mass=0.9..1.3,delay_ms=20").unwrap();
        assert_eq!(spec.ranges.len(), 3);
        assert_eq!(
            spec.ranges[2],
            KnobRange {
                knob: "delay_ms".into(),
                lo: 20.0,
                hi: 20.0
            }
        );
        assert_eq!(spec.varied().count(), 2);
        assert!(PerturbSpec::parse("").unwrap().is_empty());
    }

    #[test]
    fn refuses_bad_entries_naming_them() {
        let err = |t: &str| PerturbSpec::parse(t).unwrap_err().to_string();
        assert!(err("grip=0.5..1").contains("unknown name `grip` (known: mu, mass"));
        assert!(err("mu=1.0..0.5").contains("`mu=1.0..0.5`: the lower end 1 is above"));
        assert!(err("mu=0..1").contains("mu = 0 must be in (0, 2]"));
        assert!(err("mu=-0.5").contains("must be in (0, 2]"));
        assert!(err("mu=a..1").contains("`a` is not a number"));
        assert!(err("mu").contains("expected name=lo..hi"));
        assert!(err("mu=0.5,mu=0.6").contains("given twice"));
        assert!(err("delay_ms=0..900").contains("delay_ms = 900"));
        assert!(err("steer_rate=30..inf").contains("a range needs finite ends"));
        assert!(PerturbSpec::parse("steer_rate=inf").is_ok());
    }

    #[test]
    fn latin_hypercube_draws_cover_each_range_once_per_stratum() {
        let spec = PerturbSpec::parse("mu=0.5..1.0,delay_ms=0..40").unwrap();
        let n = 8;
        let draws = spec.draws(Design::LatinHypercube, n, 7, 3);
        assert_eq!(draws.len(), n);
        for (knob, lo, hi) in [(Knob::Mu, 0.5, 1.0), (Knob::DelayMs, 0.0, 40.0)] {
            let mut strata: Vec<usize> = draws
                .iter()
                .map(|m| (((m.get(knob) - lo) / (hi - lo)) * n as f64).floor() as usize)
                .collect();
            strata.sort();
            assert_eq!(strata, (0..n).collect::<Vec<_>>(), "{knob:?}");
        }
        // Untouched knobs stay nominal; the same seed and point give the same draws.
        assert!(draws.iter().all(|m| m.get(Knob::Mass) == 1.0));
        assert_eq!(draws, spec.draws(Design::LatinHypercube, n, 7, 3));
        assert_ne!(draws, spec.draws(Design::LatinHypercube, n, 7, 4));
    }

    #[test]
    fn the_grid_design_is_every_combination_of_levels() {
        let spec = PerturbSpec::parse("mu=0.5..1.0,delay_ms=0..40,mass=1.1").unwrap();
        let draws = spec.draws(Design::Grid, 3, 0, 0);
        assert_eq!(draws.len(), 9, "3 levels of the two varied knobs");
        assert_eq!(spec.draw_count(Design::Grid, 3), Some(9));
        assert_eq!(spec.draw_count(Design::LatinHypercube, 3), Some(3));
        assert_eq!(spec.draw_count(Design::Grid, 1000), None, "10^6 draws");
        let fixed = PerturbSpec::parse("mu=0.7,mass=1.1").unwrap();
        assert_eq!(fixed.draw_count(Design::LatinHypercube, 10), Some(1));
        let noisy = PerturbSpec::parse("noise=1").unwrap();
        assert_eq!(noisy.draw_count(Design::LatinHypercube, 10), Some(10));
        let mut pairs: Vec<(f64, f64)> = draws
            .iter()
            .map(|m| (m.get(Knob::Mu), m.get(Knob::DelayMs)))
            .collect();
        pairs.sort_by(|a, b| a.partial_cmp(b).unwrap());
        pairs.dedup();
        assert_eq!(pairs.len(), 9);
        assert!(pairs.contains(&(0.75, 20.0)) && pairs.contains(&(1.0, 40.0)));
        assert!(draws.iter().all(|m| m.get(Knob::Mass) == 1.1));
    }
}
