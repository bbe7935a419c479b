//! What the analyzer writes: HdrHistogram percentile files (`.hgrm`), the
//! latency plot, and the latency table.

use crate::{Hop, Latency, Percentiles};
use hdrhistogram::Histogram;
use refspread::plot::{Figure, PlotError, Scale, Series, Style, palette};
use std::fmt::Write;
use std::path::Path;

/// Percentile steps per halving of the distance to 100 % (HdrHistogram's default of 5).
pub const TICKS_PER_HALF_DISTANCE: u32 = 5;

/// The histogram in HdrHistogram's text format (Java's
/// `outputPercentileDistribution`, as `HistogramLogProcessor` writes `.hgrm`
/// files and the HdrHistogram plotter reads them): header, one row per
/// percentile step (value, percentile, total count, 1/(1-percentile)), then
/// the mean/std-deviation, max/total-count and buckets footer. Values are
/// divided by `unit_ns` (1000: microseconds).
pub fn percentile_distribution(h: &Histogram<u64>, unit_ns: f64) -> String {
    let digits = h.sigfig() as usize;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    if !h.is_empty() {
        let mut total = 0u64;
        for v in h.iter_quantiles(TICKS_PER_HALF_DISTANCE) {
            total += v.count_since_last_iteration();
            let value = v.value_iterated_to() as f64 / unit_ns;
            let q = v.quantile_iterated_to();
            if q < 1.0 {
                let _ = writeln!(
                    s,
                    "{value:12.digits$} {q:2.12} {total:10} {:14.2}",
                    1.0 / (1.0 - q)
                );
            } else {
                let _ = writeln!(s, "{value:12.digits$} {q:2.12} {total:10}");
            }
        }
    }
    let (mean, sd, max) = if h.is_empty() {
        (0.0, 0.0, 0.0)
    } else {
        (
            h.mean() / unit_ns,
            h.stdev() / unit_ns,
            h.max() as f64 / unit_ns,
        )
    };
    let _ = writeln!(
        s,
        "#[Mean    = {mean:12.digits$}, StdDeviation   = {sd:12.digits$}]"
    );
    let _ = writeln!(
        s,
        "#[Max     = {max:12.digits$}, Total count    = {:12}]",
        h.len()
    );
    let sub_buckets = {
        let largest = 2.0 * 10f64.powi(h.sigfig() as i32);
        1u64 << (largest.log2().ceil() as u32)
    };
    let _ = writeln!(
        s,
        "#[Buckets = {:12}, SubBuckets     = {sub_buckets:12}]",
        h.buckets()
    );
    s
}

/// Write one `<hop>.hgrm` per hop into `dir` (values in microseconds);
/// returns the files.
pub fn write_hgrm_files(latency: &Latency, dir: &Path) -> std::io::Result<Vec<String>> {
    std::fs::create_dir_all(dir)?;
    let mut files = vec![];
    for hop in Hop::ALL {
        let path = dir.join(format!("{}.hgrm", hop.key()));
        std::fs::write(
            &path,
            percentile_distribution(latency.histogram(hop), 1000.0),
        )?;
        files.push(path.display().to_string());
    }
    Ok(files)
}

/// The percentile distribution of every hop, one curve each, over
/// `1/(1-p)` on a log axis (the HdrHistogram plot), latency in
/// microseconds on a log axis.
pub fn latency_plot(latency: &Latency, title: &str, path: &Path) -> Result<(), PlotError> {
    let mut fig = Figure::new(title, 1, 1).size(1000, 600);
    let panel = fig
        .panel_mut(0, 0)
        .title("latency by percentile")
        .x_label("1/(1-percentile)   (10 = p90, 100 = p99, 1000 = p99.9)")
        .y_label("latency [us]")
        .x_scale(Scale::Log10)
        .y_scale(Scale::Log10);
    for (i, hop) in Hop::ALL.iter().enumerate() {
        let h = latency.histogram(*hop);
        if h.is_empty() {
            continue;
        }
        let points: Vec<(f64, f64)> = h
            .iter_quantiles(TICKS_PER_HALF_DISTANCE)
            .filter(|v| v.quantile_iterated_to() < 1.0)
            .map(|v| {
                (
                    1.0 / (1.0 - v.quantile_iterated_to()),
                    v.value_iterated_to() as f64 / 1000.0,
                )
            })
            .collect();
        panel.add(Series::new(
            hop.key(),
            points,
            Style::solid(palette(i)).width(2),
        ));
    }
    fig.save_png(path)
}

/// The latency table: one row per hop, microseconds.
pub fn latency_table<'a>(rows: impl IntoIterator<Item = (&'a str, Percentiles)>) -> String {
    let mut s = format!(
        "{:<22} {:>8} {:>10} {:>10} {:>10} {:>10} {:>10}\n",
        "latency [us]", "count", "p50", "p90", "p99", "p99.9", "max"
    );
    for (name, p) in rows {
        let _ = writeln!(
            s,
            "{name:<22} {:>8} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>10.1}",
            p.count, p.p50, p.p90, p.p99, p.p999, p.max
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hgrm_text_has_hdrhistograms_header_rows_and_footer() {
        let mut h = Histogram::<u64>::new_with_bounds(1, 100_000_000_000, 3).unwrap();
        for v in 1..=1000u64 {
            h.record(v * 1000).unwrap();
        }
        let text = percentile_distribution(&h, 1000.0);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "       Value     Percentile TotalCount 1/(1-Percentile)"
        );
        assert_eq!(lines[1], "");
        let first: Vec<&str> = lines[2].split_whitespace().collect();
        assert_eq!(first, ["1.000", "0.000000000000", "1", "1.00"]);
        let median = lines
            .iter()
            .find(|l| l.contains(" 0.500000000000 "))
            .expect("a p50 row");
        assert!(median.trim_start().starts_with("500."), "{median}");
        let last_row = lines[lines.len() - 4];
        let last: Vec<&str> = last_row.split_whitespace().collect();
        assert_eq!(last.len(), 3, "the 100% row has no 1/(1-p): {last_row}");
        assert_eq!(last[1], "1.000000000000");
        assert_eq!(last[2], "1000");
        assert!(lines[lines.len() - 3].starts_with("#[Mean    = "));
        assert!(lines[lines.len() - 2].contains("Total count    =         1000]"));
        assert!(lines[lines.len() - 1].starts_with("#[Buckets = "));
        assert!(lines[lines.len() - 1].ends_with("SubBuckets     =         2048]"));
    }
}
