//! The figure description: a grid of panels holding series and annotations.
//! Nothing here draws; see `render.rs`.

use std::collections::BTreeMap;
use std::path::Path;

use super::error::PlotError;
use super::style::{Color, Style};

/// Axis scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Scale {
    /// Linear axis.
    #[default]
    Linear,
    /// Base-10 logarithmic axis; non-positive values are not shown.
    Log10,
}

/// One named data series.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend entry; series with an empty name get no legend entry.
    pub name: String,
    /// `(x, y)` points in drawing order. NaN/inf points (and non-positive
    /// values on a log axis) are skipped and leave a gap in the line.
    pub points: Vec<(f64, f64)>,
    /// Appearance.
    pub style: Style,
}

impl Series {
    /// A series from `(x, y)` points.
    pub fn new(
        name: impl Into<String>,
        points: impl IntoIterator<Item = (f64, f64)>,
        style: Style,
    ) -> Self {
        Series {
            name: name.into(),
            points: points.into_iter().collect(),
            style,
        }
    }

    /// A series from separate x and y slices (truncated to the shorter one).
    pub fn from_xy(name: impl Into<String>, xs: &[f64], ys: &[f64], style: Style) -> Self {
        Series::new(name, xs.iter().copied().zip(ys.iter().copied()), style)
    }
}

/// A shaded interval `x0..x1` drawn as a labelled strip along the top of a
/// panel, e.g. the hybrid mode ("00", "01", "11") a trajectory is in.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Start of the interval (data units of the x axis).
    pub x0: f64,
    /// End of the interval.
    pub x1: f64,
    /// Text drawn inside the strip when it fits.
    pub label: String,
    /// Fill colour (drawn translucent).
    pub color: Color,
}

impl Band {
    /// A band from `x0` to `x1`.
    pub fn new(x0: f64, x1: f64, label: impl Into<String>, color: Color) -> Self {
        Band {
            x0,
            x1,
            label: label.into(),
            color,
        }
    }
}

/// One set of axes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    /// Title above the axes.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// x axis scale.
    pub x_scale: Scale,
    /// y axis scale.
    pub y_scale: Scale,
    /// Fixed x range in data units (`None`: data bounding box plus 5 %).
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range in data units (`None`: data bounding box plus 5 %).
    pub y_range: Option<(f64, f64)>,
    /// Data, drawn in order (later series on top).
    pub series: Vec<Series>,
    /// Vertical marker lines `(x, label)`, e.g. impact times.
    pub vlines: Vec<(f64, String)>,
    /// Shaded strips along the top.
    pub bands: Vec<Band>,
}

impl Panel {
    /// An empty panel (renders a "no data" note until a series is added).
    pub fn new() -> Self {
        Panel::default()
    }

    /// Set the panel title.
    pub fn title(&mut self, title: impl Into<String>) -> &mut Self {
        self.title = title.into();
        self
    }

    /// Set the x axis label.
    pub fn x_label(&mut self, label: impl Into<String>) -> &mut Self {
        self.x_label = label.into();
        self
    }

    /// Set the y axis label.
    pub fn y_label(&mut self, label: impl Into<String>) -> &mut Self {
        self.y_label = label.into();
        self
    }

    /// Set the x axis scale.
    pub fn x_scale(&mut self, scale: Scale) -> &mut Self {
        self.x_scale = scale;
        self
    }

    /// Set the y axis scale.
    pub fn y_scale(&mut self, scale: Scale) -> &mut Self {
        self.y_scale = scale;
        self
    }

    /// Fix the x range (data units; order does not matter). Unusable ends
    /// (NaN, inf, non-positive on a log axis) fall back to the automatic range.
    pub fn x_range(&mut self, lo: f64, hi: f64) -> &mut Self {
        self.x_range = Some((lo, hi));
        self
    }

    /// Fix the y range; see [`Panel::x_range`].
    pub fn y_range(&mut self, lo: f64, hi: f64) -> &mut Self {
        self.y_range = Some((lo, hi));
        self
    }

    /// Add a series.
    pub fn add(&mut self, series: Series) -> &mut Self {
        self.series.push(series);
        self
    }

    /// Add a labelled vertical line at `x` (skipped if outside the x range).
    pub fn vline(&mut self, x: f64, label: impl Into<String>) -> &mut Self {
        self.vlines.push((x, label.into()));
        self
    }

    /// Add a shaded, labelled strip from `x0` to `x1` along the top.
    pub fn band(&mut self, x0: f64, x1: f64, label: impl Into<String>, color: Color) -> &mut Self {
        self.bands.push(Band::new(x0, x1, label, color));
        self
    }
}

/// A PNG figure: an optional title above a `rows x cols` grid of panels.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    pub(crate) title: String,
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) rows: usize,
    pub(crate) cols: usize,
    /// Only panels that were touched are stored; the others render empty.
    pub(crate) panels: BTreeMap<(usize, usize), Panel>,
}

impl Figure {
    /// A `rows x cols` figure (each at least 1), 1200x800 pixels.
    pub fn new(title: &str, rows: usize, cols: usize) -> Self {
        Figure {
            title: title.to_owned(),
            width: 1200,
            height: 800,
            rows: rows.max(1),
            cols: cols.max(1),
            panels: BTreeMap::new(),
        }
    }

    /// Set the image size in pixels (checked by [`Figure::save_png`]).
    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.width = width;
        self.height = height;
        self
    }

    /// The panel at `(row, col)`, counted from the top left. Indices outside
    /// the grid grow it instead of panicking.
    pub fn panel_mut(&mut self, row: usize, col: usize) -> &mut Panel {
        self.rows = self.rows.max(row.saturating_add(1));
        self.cols = self.cols.max(col.saturating_add(1));
        self.panels.entry((row, col)).or_default()
    }

    /// The panel at `(row, col)` if it was ever accessed.
    pub fn panel(&self, row: usize, col: usize) -> Option<&Panel> {
        self.panels.get(&(row, col))
    }

    /// Figure title.
    pub fn title(&self) -> &str {
        &self.title
    }

    /// Image size `(width, height)` in pixels.
    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Grid shape `(rows, cols)`.
    pub fn grid(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// Render and write the figure as PNG to `path`, creating missing parent
    /// directories. The file is written under a temporary name in the same
    /// directory and renamed into place, so readers never see a partial PNG;
    /// the format is PNG whatever the extension of `path`.
    pub fn save_png(&self, path: &Path) -> Result<(), PlotError> {
        super::render::save_png(self, path)
    }
}
