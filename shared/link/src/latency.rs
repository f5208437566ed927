//! Latency histograms for the process pair: HDR histograms (the `hdrhistogram` crate) with fixed
//! bounds, allocated once, recorded in the control loop without allocating; summaries in
//! microseconds and the HdrHistogram percentile-distribution text format (`.hgrm`, as Java's
//! `outputPercentileDistribution` writes it) for the run directory.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};
use std::io::Write;

/// Largest value a histogram tracks [ns] (60 s); larger values are clamped to it.
pub const MAX_TRACKED_NS: u64 = 60_000_000_000;

/// A named latency histogram in nanoseconds, 3 significant digits, 1 ns .. [`MAX_TRACKED_NS`].
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    name: &'static str,
    hist: Histogram<u64>,
}

/// Percentiles of one histogram in microseconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatencySummary {
    /// What was measured.
    pub name: String,
    /// Values recorded.
    pub count: u64,
    /// Smallest [us].
    pub min_us: f64,
    /// Median [us].
    pub p50_us: f64,
    /// 90th percentile [us].
    pub p90_us: f64,
    /// 99th percentile [us].
    pub p99_us: f64,
    /// 99.9th percentile [us].
    pub p999_us: f64,
    /// Largest [us].
    pub max_us: f64,
    /// Mean [us].
    pub mean_us: f64,
}

impl LatencyHistogram {
    /// An empty histogram named `name` (allocates its counters once, here).
    pub fn new(name: &'static str) -> Self {
        let hist = Histogram::new_with_bounds(1, MAX_TRACKED_NS, 3)
            .expect("constant, valid histogram bounds");
        Self { name, hist }
    }

    /// What the histogram measures.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// Records `ns` (clamped to the tracked range). Allocation-free: the bounds are fixed and
    /// auto-resize is off.
    pub fn record_ns(&mut self, ns: u64) {
        self.hist.saturating_record(ns);
    }

    /// Values recorded.
    pub fn count(&self) -> u64 {
        self.hist.len()
    }

    /// The value at quantile `q` in [0, 1] [ns].
    pub fn value_at_quantile_ns(&self, q: f64) -> u64 {
        self.hist.value_at_quantile(q)
    }

    /// The percentiles in microseconds (all zero for an empty histogram).
    pub fn summary(&self) -> LatencySummary {
        let h = &self.hist;
        let us = |ns: u64| ns as f64 / 1e3;
        let empty = h.is_empty();
        let at = |q: f64| {
            if empty {
                0.0
            } else {
                us(h.value_at_quantile(q))
            }
        };
        LatencySummary {
            name: self.name.to_string(),
            count: h.len(),
            min_us: if empty { 0.0 } else { us(h.min()) },
            p50_us: at(0.5),
            p90_us: at(0.9),
            p99_us: at(0.99),
            p999_us: at(0.999),
            max_us: if empty { 0.0 } else { us(h.max()) },
            mean_us: if empty { 0.0 } else { h.mean() / 1e3 },
        }
    }

    /// Writes the percentile distribution in microseconds, in the HdrHistogram text format
    /// (`Value Percentile TotalCount 1/(1-Percentile)`, 5 ticks per half distance, and the
    /// `#[Mean ...]` footer) that the HdrHistogram plotter reads.
    pub fn write_percentile_distribution(&self, w: &mut dyn Write) -> std::io::Result<()> {
        let h = &self.hist;
        let ratio = 1e3;
        writeln!(
            w,
            "{:>12} {:>14} {:>10} {:>14}\n",
            "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
        )?;
        let mut total = 0u64;
        if !h.is_empty() {
            for v in h.iter_quantiles(5) {
                total += v.count_since_last_iteration();
                let q = v.quantile_iterated_to();
                let value = h.highest_equivalent(v.value_iterated_to()) as f64 / ratio;
                if q < 1.0 {
                    writeln!(
                        w,
                        "{value:12.3} {q:2.12} {total:10} {:14.2}",
                        1.0 / (1.0 - q)
                    )?;
                } else {
                    writeln!(w, "{value:12.3} {q:2.12} {total:10}")?;
                }
            }
        }
        let (mean, stdev, max) = if h.is_empty() {
            (0.0, 0.0, 0.0)
        } else {
            (h.mean() / ratio, h.stdev() / ratio, h.max() as f64 / ratio)
        };
        writeln!(w, "#[Mean    = {mean:12.3}, StdDeviation   = {stdev:12.3}]")?;
        writeln!(
            w,
            "#[Max     = {max:12.3}, Total count    = {:12}]",
            h.len()
        )?;
        writeln!(
            w,
            "#[Buckets = {:12}, SubBuckets     = {:12}]",
            h.buckets(),
            h.distinct_values()
        )
    }
}

/// Writes each histogram as `<dir>/<prefix>-<name>.hgrm` (percentile distribution in us).
pub fn write_histogram_files(
    dir: &std::path::Path,
    prefix: &str,
    hists: &[&LatencyHistogram],
) -> std::io::Result<()> {
    for h in hists {
        let path = dir.join(format!("{prefix}-{}.hgrm", h.name()));
        let mut w = std::io::BufWriter::new(std::fs::File::create(&path)?);
        h.write_percentile_distribution(&mut w)?;
        w.flush()?;
    }
    Ok(())
}

/// Reads the `(value [us], percentile in [0, 1])` rows of a percentile-distribution text as
/// [`LatencyHistogram::write_percentile_distribution`] writes it (header and footer skipped).
pub fn read_percentile_distribution(text: &str) -> Result<Vec<(f64, f64)>, String> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("Value") {
            continue;
        }
        let mut fields = line.split_whitespace();
        let mut next = |what: &str| -> Result<f64, String> {
            fields
                .next()
                .and_then(|f| f.parse().ok())
                .ok_or_else(|| format!("line {}: no {what}", i + 1))
        };
        rows.push((next("value")?, next("percentile")?));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_matches_known_values_to_three_digits() {
        let mut h = LatencyHistogram::new("t");
        for v in 1..=10_000u64 {
            h.record_ns(v * 1000); // 1 us .. 10 ms
        }
        let s = h.summary();
        assert_eq!(s.count, 10_000);
        let close = |a: f64, b: f64| (a - b).abs() <= b * 1e-3 + 1e-9;
        assert!(close(s.p50_us, 5000.0), "{}", s.p50_us);
        assert!(close(s.p99_us, 9900.0), "{}", s.p99_us);
        assert!(close(s.max_us, 10_000.0), "{}", s.max_us);
        assert!(close(s.min_us, 1.0), "{}", s.min_us);
        assert!(close(s.mean_us, 5000.5), "{}", s.mean_us);
    }

    #[test]
    fn distribution_text_round_trips_through_the_reader() {
        let mut h = LatencyHistogram::new("t");
        for v in [2_000u64, 3_000, 3_000, 50_000] {
            h.record_ns(v);
        }
        let mut out = Vec::new();
        h.write_percentile_distribution(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains("Total count    =            4"), "{text}");
        let rows = read_percentile_distribution(&text).unwrap();
        assert_eq!(rows.first().map(|r| r.1), Some(0.0));
        assert_eq!(rows.last().map(|r| r.1), Some(1.0));
        let last = rows.last().unwrap().0;
        assert!((last - 50.0).abs() < 0.05, "max {last} us");
        assert!(rows
            .windows(2)
            .all(|w| w[0].0 <= w[1].0 && w[0].1 <= w[1].1));
        assert!(read_percentile_distribution("Value\n1.0 x\n").is_err());
    }

    #[test]
    fn values_beyond_the_range_are_clamped_not_lost() {
        let mut h = LatencyHistogram::new("t");
        h.record_ns(u64::MAX);
        h.record_ns(0);
        assert_eq!(h.count(), 2);
        assert!(h.summary().max_us >= MAX_TRACKED_NS as f64 / 1e3 * 0.999);
    }
}
