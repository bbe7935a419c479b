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

/// A grid of coloured cells, e.g. a success rate over (delay, rate): cell
/// `(i, j)` spans `x_edges[j]..x_edges[j + 1]` and `y_edges[i]..y_edges[i + 1]`
/// (data units) and is filled by its value on a dark-to-bright colour scale
/// from `lo` to `hi` ([`heat_color`]); its value is written in it with
/// `decimals` digits. NaN cells are light grey and read "n/a".
#[derive(Debug, Clone, PartialEq)]
pub struct Heatmap {
    /// Column edges (`values[i].len() + 1` of them, increasing).
    pub x_edges: Vec<f64>,
    /// Row edges (`values.len() + 1` of them, increasing).
    pub y_edges: Vec<f64>,
    /// `values[i][j]`: row `i` (y), column `j` (x).
    pub values: Vec<Vec<f64>>,
    /// The value drawn darkest.
    pub lo: f64,
    /// The value drawn brightest.
    pub hi: f64,
    /// Digits after the point in the cell labels.
    pub decimals: usize,
}

/// The colour of `v` on the heat scale from `lo` (dark blue) through teal
/// and green to `hi` (yellow), a perceptually ordered ramp (viridis'
/// anchors); values outside are clamped, NaN is light grey.
pub fn heat_color(v: f64, lo: f64, hi: f64) -> Color {
    const RAMP: [(u8, u8, u8); 5] = [
        (68, 1, 84),
        (59, 82, 139),
        (33, 145, 140),
        (94, 201, 98),
        (253, 231, 37),
    ];
    if v.is_nan() {
        return Color(220, 220, 220);
    }
    let t = if hi > lo {
        ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let x = t * (RAMP.len() - 1) as f64;
    let i = (x.floor() as usize).min(RAMP.len() - 2);
    let f = x - i as f64;
    let mix = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * f).round() as u8;
    let (a, b) = (RAMP[i], RAMP[i + 1]);
    Color(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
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
    /// Coloured cell grids, drawn under the series.
    pub heatmaps: Vec<Heatmap>,
    /// Labelled x ticks at these data values instead of the automatic ones.
    pub x_ticks: Option<Vec<(f64, String)>>,
    /// Labelled y ticks at these data values instead of the automatic ones.
    pub y_ticks: Option<Vec<(f64, String)>>,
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

    /// Add a grid of coloured cells (under the series).
    pub fn heatmap(&mut self, map: Heatmap) -> &mut Self {
        self.heatmaps.push(map);
        self
    }

    /// Label the x axis at these data values only (e.g. the columns of a heatmap).
    pub fn x_ticks(&mut self, ticks: Vec<(f64, String)>) -> &mut Self {
        self.x_ticks = Some(ticks);
        self
    }

    /// Label the y axis at these data values only (e.g. the rows of a heatmap).
    pub fn y_ticks(&mut self, ticks: Vec<(f64, String)>) -> &mut Self {
        self.y_ticks = Some(ticks);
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
