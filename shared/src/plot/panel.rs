//! Drawing one [`Panel`]: axes via plotters' mesh, then series, vertical
//! lines, mode bands, frame and legend in device pixels.

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::{
    ChartBuilder, Circle, Cross, DrawingArea, DrawingBackend, PathElement, Rectangle, ShapeStyle,
    TextStyle,
};
use plotters::style::Color as _;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::axis::{self, Axis, Bounds, to_axis};
use super::draw::{
    BLACK, DARK_GREY, NOTE_GREY, WHITE, clean, fit, line_style, msg, px, sans, text, text_width,
    to_i32,
};
use super::figure::{Heatmap, Panel, Scale, Series, heat_color};
use super::geom::{self, Rect};
use super::style::{LineKind, Marker};

/// Sizes of one panel, in device pixels (already multiplied by `k`).
pub(super) struct Metrics {
    /// Supersampling factor.
    k: u32,
    title: f64,
    label: f64,
    tick: f64,
    small: f64,
}

impl Metrics {
    /// `v` logical pixels in device pixels.
    fn d(&self, v: u32) -> u32 {
        v * self.k
    }

    fn di(&self, v: i32) -> i32 {
        v * to_i32(self.k)
    }
}

pub(super) fn render_panel<DB: DrawingBackend>(
    cell: &DrawingArea<DB, Shift>,
    panel: &Panel,
    k: u32,
) -> Result<(), String> {
    let (cw, ch) = cell.dim_in_pixel();
    let kf = f64::from(k);
    let base = (f64::from(cw.min(ch)) / kf / 24.0).clamp(11.0, 22.0) * kf;
    let m = Metrics {
        k,
        title: base * 1.15,
        label: base,
        tick: base * 0.92,
        small: base * 0.86,
    };
    let (xs, ys) = (panel.x_scale, panel.y_scale);

    // Data in axis space, split at invalid points.
    let runs: Vec<Vec<Vec<(f64, f64)>>> = panel
        .series
        .iter()
        .map(|s| geom::runs(&s.points, xs, ys))
        .collect();
    let (mut bx, mut by) = (Bounds::default(), Bounds::default());
    for &(u, v) in runs.iter().flatten().flatten() {
        bx.add(u);
        by.add(v);
    }
    for map in &panel.heatmaps {
        map.x_edges
            .iter()
            .filter_map(|&x| to_axis(xs, x))
            .for_each(|u| bx.add(u));
        map.y_edges
            .iter()
            .filter_map(|&y| to_axis(ys, y))
            .for_each(|v| by.add(v));
    }
    let has_data = bx.get().is_some() && by.get().is_some();

    // Layout: margins, title, label areas.
    let margin = px(base * 0.7);
    let title = fit(
        &sans(m.title),
        &clean(&panel.title),
        cw.saturating_sub(2 * margin),
    );
    let title_h = if title.is_empty() {
        0
    } else {
        px(m.title * 1.7)
    };
    let (x_desc, y_desc) = (clean(&panel.x_label), clean(&panel.y_label));
    let desc_h = |d: &str| if d.is_empty() { 0 } else { px(m.label * 1.5) };
    let tick_len = m.d(5);
    let x_area = px(m.tick * 1.2) + 3 * tick_len + desc_h(&x_desc) + m.d(2);
    let top_margin = if title.is_empty() { margin } else { margin / 2 };
    let plot_h = ch.saturating_sub(top_margin + margin + title_h + x_area);
    let guess_w = cw.saturating_sub(2 * margin + px(m.tick * 4.0) + desc_h(&y_desc) + m.d(19));
    if guess_w < m.d(24) || plot_h < m.d(24) {
        return draw_frame(cell, &m);
    }
    let strip_h = px(m.small * 1.6).min(plot_h / 4);

    // Axes.
    let xr = axis::resolve(xs, panel.x_range, bx.get());
    let mut yr = axis::resolve(ys, panel.y_range, by.get());
    if !panel.bands.is_empty() && panel.y_range.is_none() {
        // Keep the data clear of the band strip.
        let free = f64::from(plot_h.saturating_sub(strip_h).max(1));
        yr.1 += (yr.1 - yr.0) * (f64::from(strip_h) / free).min(0.5);
    }
    let tick_font = sans(m.tick);
    let mut ya = Axis::new(ys, yr, (f64::from(plot_h) / (m.tick * 3.6)) as usize);
    given_ticks(&mut ya, ys, panel.y_ticks.as_deref());
    let y_label_w = ya
        .labels()
        .map(|s| text_width(&tick_font, s))
        .max()
        .unwrap_or(0);
    let y_area = y_label_w + 3 * tick_len + desc_h(&y_desc) + m.d(4);
    let plot_w = cw.saturating_sub(2 * margin + y_area);
    if plot_w < m.d(24) {
        return draw_frame(cell, &m);
    }
    let mut xa = Axis::new(xs, xr, (f64::from(plot_w) / (m.tick * 7.0)) as usize);
    let widest = |a: &Axis| {
        a.labels()
            .map(|s| text_width(&tick_font, s))
            .max()
            .unwrap_or(0)
    };
    let needed = f64::from(widest(&xa)) + m.tick * 1.5;
    if needed * xa.ticks.major.len() as f64 > f64::from(plot_w) {
        xa = Axis::new(xs, xr, (f64::from(plot_w) / needed) as usize);
    }
    given_ticks(&mut xa, xs, panel.x_ticks.as_deref());
    // The last x label is centred on the right edge: leave room for its half.
    let margin_right = margin.max(widest(&xa) / 2 + m.d(2));
    let plot_w = cw.saturating_sub(margin + margin_right + y_area);
    if plot_w < m.d(24) {
        return draw_frame(cell, &m);
    }
    let x_desc = fit(&sans(m.label), &x_desc, plot_w);
    let y_desc = fit(&sans(m.label), &y_desc, plot_h);

    // Title.
    let area = if title.is_empty() {
        cell.clone()
    } else {
        let (top, rest) = cell.split_vertically(title_h + top_margin);
        let pos = (to_i32(cw / 2), to_i32(top_margin + title_h / 2));
        text(&top, &title, pos, m.title, HPos::Center, &BLACK)?;
        rest
    };

    let mut chart = ChartBuilder::on(&area)
        .margin_top(top_margin)
        .margin_bottom(margin)
        .margin_left(margin)
        .margin_right(margin_right)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(xa.clone(), ya.clone())
        .map_err(msg)?;

    let tick_style = TextStyle::from(sans(m.tick)).color(&BLACK);
    let desc_style = TextStyle::from(sans(m.label)).color(&BLACK);
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(xa.ticks.major.len().max(1))
        .y_labels(ya.ticks.major.len().max(1))
        .max_light_lines(20)
        .set_all_tick_mark_size(tick_len)
        .light_line_style(line_style(BLACK.mix(0.05), k))
        .bold_line_style(line_style(BLACK.mix(0.14), k))
        .axis_style(line_style(BLACK.to_rgba(), k))
        .x_label_style(tick_style.clone())
        .y_label_style(tick_style)
        .axis_desc_style(desc_style);
    if !x_desc.is_empty() {
        mesh.x_desc(x_desc);
    }
    if !y_desc.is_empty() {
        mesh.y_desc(y_desc);
    }
    mesh.draw().map_err(msg)?;

    let plot = chart.plotting_area();
    let (pw, ph) = plot.dim_in_pixel();
    let (pw, ph) = (to_i32(pw), to_i32(ph));
    let origin = plot.get_base_pixel();
    let to_px = |(u, v): (f64, f64)| {
        let (x, y) = plot.map_coordinate(&(u, v));
        (x - origin.0, y - origin.1)
    };
    let pixels = plot.strip_coord_spec();

    // Heatmap cells under everything else.
    for map in &panel.heatmaps {
        draw_heatmap(&pixels, map, (xs, ys), &to_px, &m)?;
    }

    // Series, in device pixels relative to the plotting area.
    let view = Rect {
        x0: xa.lo,
        x1: xa.hi,
        y0: ya.lo,
        y1: ya.hi,
    };
    let min_step = 2 * to_i32(k);
    for (series, runs) in panel.series.iter().zip(&runs) {
        let (style, width) = series_style(series, &m);
        let kind = series.style.line;
        // An isolated point, or a piece that collapses onto one pixel, would
        // be invisible as a line: draw it as a dot of the line's width.
        let dots = kind != LineKind::None && series.style.marker.is_none();
        for run in runs {
            if let [p] = run.as_slice() {
                if dots && view.contains(*p) {
                    draw_dot(&pixels, to_px(*p), style, width, &m)?;
                }
                continue;
            }
            for piece in geom::clip_polyline(run, view) {
                let piece: Vec<(i32, i32)> = piece.into_iter().map(to_px).collect();
                let piece = geom::decimate(&piece, min_step);
                match piece.as_slice() {
                    [] => {}
                    [p] => {
                        if dots {
                            draw_dot(&pixels, *p, style, width, &m)?;
                        }
                    }
                    _ => draw_line(&pixels, piece, kind, style, width, &m)?,
                }
            }
        }
        if let Some(marker) = series.style.marker {
            let inside = runs.iter().flatten().filter(|p| view.contains(**p));
            for &p in inside {
                draw_marker(&pixels, to_px(p), marker, style, width, &m)?;
            }
        }
    }

    // Vertical lines with labels.
    let strip = if panel.bands.is_empty() {
        0
    } else {
        to_i32(strip_h)
    };
    let small = sans(m.small);
    for (x, label) in &panel.vlines {
        let Some(u) = to_axis(xs, *x).filter(|u| (xa.lo..=xa.hi).contains(u)) else {
            continue;
        };
        let (x, _) = to_px((u, ya.lo));
        let dash = DashedPathElement::new(
            vec![(x, strip), (x, ph - 1)],
            m.d(6),
            m.d(4),
            line_style(DARK_GREY.mix(0.8), k),
        );
        pixels.draw(&dash).map_err(msg)?;
        let label = fit(&small, &clean(label), u32::try_from(pw / 3).unwrap_or(0));
        if !label.is_empty() {
            let w = to_i32(text_width(&small, &label));
            let gap = m.di(4);
            let (tx, hpos) = if x + gap + w <= pw {
                (x + gap, HPos::Left)
            } else {
                (x - gap, HPos::Right)
            };
            let style = TextStyle::from(small.clone())
                .color(&DARK_GREY)
                .pos(Pos::new(hpos, VPos::Top));
            pixels
                .draw_text(&label, &style, (tx, strip + m.di(3)))
                .map_err(msg)?;
        }
    }

    // Mode bands along the top.
    for band in &panel.bands {
        let edge = |v: f64| -> Option<f64> {
            if v.is_nan() {
                None
            } else {
                let outside = if v > 0.0 { xa.hi } else { xa.lo };
                Some(to_axis(xs, v).map_or(outside, |u| u.clamp(xa.lo, xa.hi)))
            }
        };
        let (Some(a), Some(b)) = (edge(band.x0), edge(band.x1)) else {
            continue;
        };
        let (a, b) = (a.min(b), a.max(b));
        let (xa_px, xb_px) = (to_px((a, ya.lo)).0, to_px((b, ya.lo)).0);
        if xb_px <= xa_px {
            continue;
        }
        let c = band.color.rgb();
        let corners = [(xa_px, 0), (xb_px, strip)];
        pixels
            .draw(&Rectangle::new(corners, c.mix(0.35).filled()))
            .map_err(msg)?;
        pixels
            .draw(&Rectangle::new(corners, line_style(c.mix(0.9), k)))
            .map_err(msg)?;
        let room = u32::try_from(xb_px - xa_px - m.di(4)).unwrap_or(0);
        let label = fit(&small, &clean(&band.label), room);
        if !label.is_empty() {
            let style = TextStyle::from(small.clone())
                .color(&BLACK)
                .pos(Pos::new(HPos::Center, VPos::Center));
            pixels
                .draw_text(&label, &style, ((xa_px + xb_px) / 2, strip / 2))
                .map_err(msg)?;
        }
    }

    // Frame.
    let frame = [(0, 0), (pw - 1, ph - 1)];
    pixels
        .draw(&Rectangle::new(frame, line_style(BLACK.to_rgba(), k)))
        .map_err(msg)?;

    if has_data {
        let top = if strip > 0 { strip } else { 0 } + m.di(6);
        draw_legend(&pixels, panel, &m, (pw, ph), top)?;
    } else {
        let style = TextStyle::from(sans(m.label))
            .color(&NOTE_GREY)
            .pos(Pos::new(HPos::Center, VPos::Center));
        pixels
            .draw_text("no data", &style, (pw / 2, ph / 2))
            .map_err(msg)?;
    }
    Ok(())
}

/// Replace the automatic ticks by the given ones (data units; those the
/// scale cannot show, or outside the range, are skipped).
fn given_ticks(axis: &mut Axis, scale: Scale, given: Option<&[(f64, String)]>) {
    if let Some(given) = given {
        axis.ticks.major = given
            .iter()
            .filter_map(|(v, label)| to_axis(scale, *v).map(|u| (u, clean(label))))
            .filter(|(u, _)| (axis.lo..=axis.hi).contains(u))
            .collect();
        axis.ticks.minor.clear();
    }
}

/// Fill every cell of `map` with its colour and write its value in it
/// (white on dark cells, black on bright ones) when the text fits.
fn draw_heatmap<DB: DrawingBackend>(
    pixels: &DrawingArea<DB, Shift>,
    map: &Heatmap,
    (xs, ys): (Scale, Scale),
    to_px: &impl Fn((f64, f64)) -> (i32, i32),
    m: &Metrics,
) -> Result<(), String> {
    let font = sans(m.small);
    for (i, row) in map.values.iter().enumerate() {
        let (Some(&y0), Some(&y1)) = (map.y_edges.get(i), map.y_edges.get(i + 1)) else {
            continue;
        };
        for (j, &v) in row.iter().enumerate() {
            let (Some(&x0), Some(&x1)) = (map.x_edges.get(j), map.x_edges.get(j + 1)) else {
                continue;
            };
            let corners = [(x0, y0), (x1, y1)].map(|(x, y)| to_axis(xs, x).zip(to_axis(ys, y)));
            let [Some(a), Some(b)] = corners else {
                continue;
            };
            let (pa, pb) = (to_px(a), to_px(b));
            let c = heat_color(v, map.lo, map.hi);
            pixels
                .draw(&Rectangle::new([pa, pb], c.rgb().filled()))
                .map_err(msg)?;
            let label = if v.is_nan() {
                "n/a".to_owned()
            } else {
                format!("{v:.*}", map.decimals)
            };
            let room = u32::try_from((pb.0 - pa.0).abs() - m.di(4)).unwrap_or(0);
            let label = fit(&font, &label, room);
            if label.is_empty() || (pb.1 - pa.1).abs() < to_i32(px(m.small * 1.2)) {
                continue;
            }
            let bright =
                u32::from(c.0) * 299 + u32::from(c.1) * 587 + u32::from(c.2) * 114 > 140_000;
            let ink = if bright { BLACK } else { WHITE };
            let style = TextStyle::from(font.clone())
                .color(&ink)
                .pos(Pos::new(HPos::Center, VPos::Center));
            pixels
                .draw_text(&label, &style, ((pa.0 + pb.0) / 2, (pa.1 + pb.1) / 2))
                .map_err(msg)?;
        }
    }
    Ok(())
}

/// Legend box in the upper-right corner of the plotting area.
fn draw_legend<DB: DrawingBackend>(
    pixels: &DrawingArea<DB, Shift>,
    panel: &Panel,
    m: &Metrics,
    (pw, ph): (i32, i32),
    top: i32,
) -> Result<(), String> {
    let f = sans(m.small);
    let row_h = to_i32(px(m.small * 1.5)).max(1);
    let pad = to_i32(px(m.small * 0.5));
    let sample_w = to_i32(px(m.small * 2.6));
    let inset = m.di(6);
    // Names may take at most ~60 % of the plot width.
    let max_text = u32::try_from(pw * 3 / 5 - 3 * pad - sample_w).unwrap_or(0);
    let entries: Vec<(&Series, String)> = panel
        .series
        .iter()
        .map(|s| (s, fit(&f, &clean(&s.name), max_text)))
        .filter(|(_, n)| !n.is_empty())
        .collect();
    if entries.is_empty() {
        return Ok(());
    }
    let text_w = entries
        .iter()
        .map(|(_, n)| to_i32(text_width(&f, n)))
        .max()
        .unwrap_or(0);
    let box_w = pad + sample_w + pad + text_w + pad;
    let fit = usize::try_from((ph - top - inset - 2 * pad) / row_h).unwrap_or(0);
    let rows = entries.len().min(fit);
    if rows == 0 || box_w > pw - 2 * inset {
        return Ok(());
    }
    let box_h = 2 * pad + row_h * i32::try_from(rows).unwrap_or(0);
    let (x0, y0) = (pw - inset - box_w, top);
    let corners = [(x0, y0), (x0 + box_w, y0 + box_h)];
    pixels
        .draw(&Rectangle::new(corners, WHITE.mix(0.85).filled()))
        .map_err(msg)?;
    pixels
        .draw(&Rectangle::new(corners, line_style(BLACK.mix(0.35), m.k)))
        .map_err(msg)?;
    let label_style = TextStyle::from(f.clone())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for (j, (series, name)) in entries.iter().take(rows).enumerate() {
        let cy = y0 + pad + row_h * i32::try_from(j).unwrap_or(0) + row_h / 2;
        let (style, width) = series_style(series, m);
        let (a, b) = ((x0 + pad, cy), (x0 + pad + sample_w, cy));
        draw_line(pixels, vec![a, b], series.style.line, style, width, m)?;
        if let Some(marker) = series.style.marker {
            draw_marker(pixels, ((a.0 + b.0) / 2, cy), marker, style, width, m)?;
        }
        pixels
            .draw_text(name, &label_style, (b.0 + pad, cy))
            .map_err(msg)?;
    }
    Ok(())
}

/// Line style and logical width of a series.
fn series_style(series: &Series, m: &Metrics) -> (ShapeStyle, u32) {
    let width = series.style.draw_width();
    let color = series.style.color.rgb().to_rgba();
    (line_style(color, m.d(width)), width)
}

/// Draw a polyline (device pixels) with the given line kind; `width` is the
/// logical line width, which sets the dash pattern.
fn draw_line<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    points: Vec<(i32, i32)>,
    kind: LineKind,
    style: ShapeStyle,
    width: u32,
    m: &Metrics,
) -> Result<(), String> {
    let (dash, gap) = match kind {
        LineKind::None => return Ok(()),
        LineKind::Solid => return area.draw(&PathElement::new(points, style)).map_err(msg),
        LineKind::Dashed => (m.d(4 * width + 4), m.d(2 * width + 4)),
        LineKind::Dotted => (m.d(width), m.d(2 * width + 1)),
    };
    area.draw(&DashedPathElement::new(points, dash, gap, style))
        .map_err(msg)
}

fn draw_dot<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    at: (i32, i32),
    style: ShapeStyle,
    width: u32,
    m: &Metrics,
) -> Result<(), String> {
    let r = (m.d(width) * 3 / 4).max(1);
    area.draw(&Circle::new(at, r, style.filled())).map_err(msg)
}

fn draw_marker<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    at: (i32, i32),
    marker: Marker,
    style: ShapeStyle,
    width: u32,
    m: &Metrics,
) -> Result<(), String> {
    let r = m.d(width + 2);
    match marker {
        Marker::Circle => area.draw(&Circle::new(at, r, style.filled())),
        Marker::Cross => area.draw(&Cross::new(at, to_i32(r), style)),
    }
    .map_err(msg)
}

/// Thin frame for panels too small to hold axes.
fn draw_frame<DB: DrawingBackend>(
    cell: &DrawingArea<DB, Shift>,
    m: &Metrics,
) -> Result<(), String> {
    let (w, h) = cell.dim_in_pixel();
    let inset = m.di(1);
    let (w, h) = (to_i32(w), to_i32(h));
    if w <= 4 * inset || h <= 4 * inset {
        return Ok(());
    }
    let corners = [(inset, inset), (w - 1 - inset, h - 1 - inset)];
    cell.draw(&Rectangle::new(corners, line_style(BLACK.mix(0.3), m.k)))
        .map_err(msg)
}
