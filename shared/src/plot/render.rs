//! Writing a [`Figure`] as PNG: validation, supersampled rasterisation, and
//! the figure-level layout (title and panel grid; panels are in `panel.rs`).

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use plotters::coord::Shift;
use plotters::prelude::{BitMapBackend, DrawingArea, DrawingBackend, IntoDrawingArea};
use plotters::style::text_anchor::HPos;

use super::draw::{BLACK, WHITE, clean, fit, msg, px, sans, text, to_i32};
use super::error::{PlotError, one_line};
use super::figure::{Figure, Panel};
use super::font;
use super::panel::render_panel;

/// Smallest accepted image side, in pixels.
pub(crate) const MIN_SIDE: u32 = 32;
/// Largest accepted image side, in pixels (8192² RGB is 192 MiB already).
pub(crate) const MAX_SIDE: u32 = 8192;
/// Smallest grid cell, in pixels; finer grids are rejected.
const MIN_CELL: u64 = 16;

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// See [`Figure::save_png`].
pub(crate) fn save_png(fig: &Figure, path: &Path) -> Result<(), PlotError> {
    let owned = || path.to_path_buf();
    if path.file_name().is_none() {
        return Err(PlotError::InvalidPath { path: owned() });
    }
    let (width, height) = (fig.width, fig.height);
    let side_ok = |s: u32| (MIN_SIDE..=MAX_SIDE).contains(&s);
    if !side_ok(width) || !side_ok(height) {
        return Err(PlotError::InvalidSize {
            path: owned(),
            width,
            height,
        });
    }
    let cells_fit = |n: usize, side: u32| (n as u64).saturating_mul(MIN_CELL) <= u64::from(side);
    if !cells_fit(fig.cols, width) || !cells_fit(fig.rows, height) {
        return Err(PlotError::GridTooLarge {
            path: owned(),
            rows: fig.rows,
            cols: fig.cols,
            width,
            height,
        });
    }
    if !font::ensure_registered() {
        return Err(PlotError::Font { path: owned() });
    }

    let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
    if let Some(dir) = dir
        && !dir.is_dir()
    {
        fs::create_dir_all(dir).map_err(|source| PlotError::CreateDir {
            dir: dir.to_path_buf(),
            path: owned(),
            source,
        })?;
    }

    // Render under a temporary name with a `.png` extension (plotters picks
    // the encoder from the extension), then rename into place.
    let tmp_name = format!(
        ".refspread-plot-{}-{}.tmp.png",
        std::process::id(),
        TMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    );
    let tmp = dir.map_or_else(|| PathBuf::from(&tmp_name), |d| d.join(&tmp_name));
    if let Err(e) = fs::File::create(&tmp) {
        return Err(PlotError::Write {
            path: owned(),
            message: one_line(format!("cannot create {}: {e}", tmp.display())),
        });
    }
    let written = write_png(fig, &tmp, path);
    let renamed = written.and_then(|()| {
        fs::rename(&tmp, path).map_err(|e| PlotError::Write {
            path: owned(),
            message: one_line(format!("cannot move {} into place: {e}", tmp.display())),
        })
    });
    if renamed.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    renamed
}

fn write_png(fig: &Figure, tmp: &Path, path: &Path) -> Result<(), PlotError> {
    let rgb = rasterize(fig).map_err(|message| PlotError::Render {
        path: path.to_path_buf(),
        message,
    })?;
    let write_err = |e: String| PlotError::Write {
        path: path.to_path_buf(),
        message: e,
    };
    let mut backend = BitMapBackend::new(tmp, (fig.width, fig.height));
    backend
        .blit_bitmap((0, 0), (fig.width, fig.height), &rgb)
        .map_err(msg)
        .map_err(write_err)?;
    backend.present().map_err(msg).map_err(write_err)
}

/// Supersampling factor: everything is drawn at `SS` times the size and
/// averaged down, which anti-aliases lines, markers and text.
const SS: u32 = 2;
/// Figures above this many (final) pixels are drawn without supersampling.
const SS_MAX_PIXELS: u64 = 8 << 20;

/// Render `fig` to a `width x height` RGB buffer (row-major, 3 bytes/pixel).
pub(crate) fn rasterize(fig: &Figure) -> Result<Vec<u8>, String> {
    if !font::ensure_registered() {
        return Err("the embedded DejaVu Sans font failed to load".to_owned());
    }
    let (w, h) = (fig.width, fig.height);
    let k = if u64::from(w) * u64::from(h) <= SS_MAX_PIXELS {
        SS
    } else {
        1
    };
    let (bw, bh) = (w * k, h * k);
    let mut big = vec![255u8; bw as usize * bh as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut big, (bw, bh)).into_drawing_area();
        render(fig, &root, k)?;
        root.present().map_err(msg)?;
    }
    if k == 1 {
        return Ok(big);
    }
    // Averaged down in place: output pixel (x, y) is written below every
    // input byte still to be read (rows from k y, columns from k x), so the
    // figure never needs a second buffer (1.8 MB for the latency plot).
    let (w, h, k, bw) = (w as usize, h as usize, k as usize, bw as usize);
    let n = (k * k) as u32;
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0u32; 3];
            for dy in 0..k {
                let row = ((y * k + dy) * bw + x * k) * 3;
                for px in big[row..row + 3 * k].chunks_exact(3) {
                    for (a, &c) in acc.iter_mut().zip(px) {
                        *a += u32::from(c);
                    }
                }
            }
            let o = (y * w + x) * 3;
            for (dst, a) in big[o..o + 3].iter_mut().zip(acc) {
                *dst = ((a + n / 2) / n) as u8;
            }
        }
    }
    big.truncate(w * h * 3);
    big.shrink_to_fit();
    Ok(big)
}

/// Draw `fig` onto `root`, whose size is `k` times the figure size.
pub(crate) fn render<DB: DrawingBackend>(
    fig: &Figure,
    root: &DrawingArea<DB, Shift>,
    k: u32,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(msg)?;
    let (w, h) = root.dim_in_pixel();
    let kf = f64::from(k);
    let mut body = root.clone();
    let size = (f64::from(h) / kf / 32.0).clamp(12.0, 26.0) * kf;
    let title = fit(&sans(size), &clean(&fig.title), w.saturating_sub(16 * k));
    if !title.is_empty() {
        let th = px(size * 1.9);
        if h >= th.saturating_mul(4) {
            let (top, rest) = root.split_vertically(th);
            text(
                &top,
                &title,
                (to_i32(w / 2), to_i32(th / 2)),
                size,
                HPos::Center,
                &BLACK,
            )?;
            body = rest;
        }
    }
    let cols = fig.cols.max(1);
    let empty = Panel::default();
    for (i, cell) in body
        .split_evenly((fig.rows.max(1), cols))
        .iter()
        .enumerate()
    {
        let panel = fig.panels.get(&(i / cols, i % cols)).unwrap_or(&empty);
        render_panel(cell, panel, k)?;
    }
    Ok(())
}
