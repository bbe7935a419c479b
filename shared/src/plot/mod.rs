//! PNG plots for thesis-style figures.
//!
//! A thin layer over [plotters] that needs no system libraries: text is drawn
//! with DejaVu Sans embedded in the binary (`shared/assets/DejaVuSans.ttf`,
//! Bitstream Vera licence, see `shared/assets/DejaVu-LICENSE.txt`), registered
//! once through plotters' `ab_glyph` backend.
//!
//! A [`Figure`] is a grid of [`Panel`]s; each panel holds [`Series`] (lines,
//! dashed/dotted lines, markers), vertical marker lines, [`Band`]s (labelled
//! strips along the top, e.g. the hybrid mode a trajectory is in) and
//! [`Heatmap`]s (labelled coloured cells). Axes are linear or base-10
//! logarithmic ([`Scale`]), with automatic or given ticks.
//!
//! Robustness rules: NaN/inf points, and non-positive values on a log axis, are
//! skipped (leaving a gap in the line); default ranges are the data's bounding
//! box plus 5 % (in log space on log axes), degenerate ranges are widened; an
//! empty panel shows "no data". Rendering never panics; failures are
//! [`PlotError`]s whose one-line message names the file.
//!
//! ```
//! use refspread::plot::{Color, Figure, Marker, Scale, Series, Style, palette};
//!
//! let t: Vec<f64> = (0..200).map(|i| f64::from(i) * 0.02).collect();
//! let mut fig = Figure::new("Plank-block impact", 1, 2).size(900, 400);
//! fig.panel_mut(0, 0)
//!     .title("Position")
//!     .x_label("t [s]")
//!     .y_label("q [m]")
//!     .add(Series::new("q", t.iter().map(|&t| (t, t.sin())), Style::solid(Color::BLUE)))
//!     .add(Series::new("ref", t.iter().map(|&t| (t, 0.9 * t.sin())), Style::dashed(Color::BLACK)))
//!     .vline(1.2, "impact")
//!     .band(0.0, 1.2, "00", palette(0))
//!     .band(1.2, 4.0, "11", palette(1));
//! fig.panel_mut(0, 1)
//!     .title("Error")
//!     .x_scale(Scale::Log10)
//!     .y_scale(Scale::Log10)
//!     .add(Series::new(
//!         "|e|",
//!         t.iter().skip(1).map(|&t| (t, 1e-3 / t)),
//!         Style::markers(Color::RED, Marker::Circle),
//!     ));
//!
//! let dir = std::env::temp_dir().join(format!("refspread-plot-doc-{}", std::process::id()));
//! let path = dir.join("sub").join("example.png");
//! fig.save_png(&path)?; // creates `sub/`
//! assert!(std::fs::read(&path)?.starts_with(b"\x89PNG\r\n\x1a\n"));
//! # std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod axis;
mod draw;
mod error;
mod figure;
mod font;
mod geom;
mod panel;
mod render;
mod style;
#[cfg(test)]
mod tests;

pub use error::PlotError;
pub use figure::{Band, Figure, Heatmap, Panel, Scale, Series, heat_color};
pub use style::{Color, LineKind, Marker, Style, palette};
