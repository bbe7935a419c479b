//! Errors of [`Figure::save_png`](super::Figure::save_png).

use std::path::PathBuf;

/// Why a figure could not be written. Every message is one line and names the
/// file (or directory) involved.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The path has no file name (empty, `/`, `..`, ...).
    #[error("cannot save plot to {}: the path does not name a file", path.display())]
    InvalidPath {
        /// The offending path.
        path: PathBuf,
    },
    /// The requested image size is outside what we are willing to allocate.
    #[error(
        "cannot save plot to {}: image size {width}x{height} is outside {min}..={max} pixels per side",
        path.display(),
        min = super::render::MIN_SIDE,
        max = super::render::MAX_SIDE
    )]
    InvalidSize {
        /// Target file.
        path: PathBuf,
        /// Requested width in pixels.
        width: u32,
        /// Requested height in pixels.
        height: u32,
    },
    /// The grid has so many rows/columns that a panel would be smaller than a
    /// few pixels.
    #[error(
        "cannot save plot to {}: a {rows}x{cols} panel grid does not fit into {width}x{height} pixels",
        path.display()
    )]
    GridTooLarge {
        /// Target file.
        path: PathBuf,
        /// Rows of the grid.
        rows: usize,
        /// Columns of the grid.
        cols: usize,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
    },
    /// A missing parent directory could not be created.
    #[error("cannot create directory {} for plot {}: {source}", dir.display(), path.display())]
    CreateDir {
        /// The directory that `create_dir_all` failed on.
        dir: PathBuf,
        /// Target file.
        path: PathBuf,
        /// Underlying I/O error.
        source: std::io::Error,
    },
    /// The embedded font could not be parsed or registered.
    #[error("cannot render plot {}: the embedded DejaVu Sans font failed to load", path.display())]
    Font {
        /// Target file.
        path: PathBuf,
    },
    /// plotters reported an error while drawing.
    #[error("cannot render plot {}: {message}", path.display())]
    Render {
        /// Target file.
        path: PathBuf,
        /// One-line description from plotters.
        message: String,
    },
    /// Encoding or writing the PNG failed.
    #[error("cannot write plot {}: {message}", path.display())]
    Write {
        /// Target file.
        path: PathBuf,
        /// One-line description of the failure.
        message: String,
    },
}

/// Collapse a (possibly multi-line) error description into one line.
pub(crate) fn one_line(message: impl std::fmt::Display) -> String {
    let s = message.to_string();
    let mut out = String::with_capacity(s.len());
    for part in s
        .split(['\n', '\r'])
        .map(str::trim)
        .filter(|p| !p.is_empty())
    {
        if !out.is_empty() {
            out.push_str("; ");
        }
        out.push_str(part);
    }
    out
}
