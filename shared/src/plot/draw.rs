//! Small drawing helpers shared by the figure and panel renderers.

use plotters::coord::Shift;
use plotters::prelude::{
    DrawingArea, DrawingBackend, FontDesc, FontFamily, FontStyle, RGBColor, ShapeStyle, TextStyle,
};
use plotters::style::RGBAColor;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::error::one_line;

pub(super) const WHITE: RGBColor = RGBColor(255, 255, 255);
pub(super) const BLACK: RGBColor = RGBColor(0, 0, 0);
pub(super) const DARK_GREY: RGBColor = RGBColor(60, 60, 60);
pub(super) const NOTE_GREY: RGBColor = RGBColor(120, 120, 120);

/// A plotters error as a one-line message.
pub(super) fn msg(e: impl std::fmt::Display) -> String {
    one_line(e)
}

/// Unfilled stroke style.
pub(super) fn line_style(color: RGBAColor, width: u32) -> ShapeStyle {
    ShapeStyle {
        color,
        filled: false,
        stroke_width: width,
    }
}

/// Draw `s` centred vertically at `pos`.
pub(super) fn text<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &str,
    pos: (i32, i32),
    size: f64,
    hpos: HPos,
    color: &RGBColor,
) -> Result<(), String> {
    let style = TextStyle::from(sans(size))
        .color(color)
        .pos(Pos::new(hpos, VPos::Center));
    area.draw_text(s, &style, pos).map_err(msg)
}

/// The embedded sans-serif font at `size` pixels.
pub(super) fn sans(size: f64) -> FontDesc<'static> {
    FontDesc::new(FontFamily::SansSerif, size, FontStyle::Normal)
}

/// Pixel count from a (positive, moderate) float.
pub(super) fn px(v: f64) -> u32 {
    v.round().clamp(0.0, 1e6) as u32
}

/// Saturating conversion for pixel sizes.
pub(super) fn to_i32(v: u32) -> i32 {
    i32::try_from(v).unwrap_or(i32::MAX)
}

/// Control characters would render as boxes: they become spaces, runs of
/// whitespace collapse, and absurdly long strings are cut at 300 characters.
pub(super) fn clean(s: &str) -> String {
    const MAX_CHARS: usize = 300;
    let mut out = String::new();
    let (mut n, mut space) = (0, false);
    for c in s.chars() {
        if c.is_whitespace() || c.is_control() {
            space = !out.is_empty();
            continue;
        }
        if n >= MAX_CHARS {
            out.push('…');
            break;
        }
        if space {
            out.push(' ');
            n += 1;
            space = false;
        }
        out.push(c);
        n += 1;
    }
    out
}

/// Width of `s` in pixels (0 if the font is unavailable).
pub(super) fn text_width(f: &FontDesc, s: &str) -> u32 {
    f.box_size(s).map_or(0, |b| b.0)
}

/// `s`, or its longest prefix plus "…" that is at most `max_w` pixels wide
/// (empty if not even "…" fits).
pub(super) fn fit(f: &FontDesc, s: &str, max_w: u32) -> String {
    if text_width(f, s) <= max_w {
        return s.to_owned();
    }
    let cuts: Vec<usize> = s.char_indices().map(|(i, _)| i).collect();
    let candidate = |n: usize| format!("{}…", s[..cuts[n]].trim_end());
    // Invariant: candidate(lo) fits (or lo == 0), candidate(hi + 1) does not.
    let (mut lo, mut hi) = (0, cuts.len().saturating_sub(1));
    while lo < hi {
        let mid = (lo + hi).div_ceil(2);
        if text_width(f, &candidate(mid)) <= max_w {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    let best = candidate(lo);
    if text_width(f, &best) <= max_w {
        best
    } else {
        String::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_clean_strips_controls_and_caps_length() {
        assert_eq!(clean("  a\n\tb\u{7}c  "), "a b c");
        assert_eq!(clean(""), "");
        assert_eq!(clean("\n\n"), "");
        let long = clean(&"x".repeat(10_000));
        assert_eq!(long.chars().count(), 301);
        assert!(long.ends_with('…'));
    }

    #[test]
    fn plot_fit_truncates_to_width() {
        assert!(super::super::font::ensure_registered());
        let f = sans(20.0);
        let s = "a fairly long label that will not fit";
        assert_eq!(fit(&f, s, 10_000), s);
        let cut = fit(&f, s, 120);
        assert!(cut.ends_with('…') && text_width(&f, &cut) <= 120, "{cut}");
        assert!(cut.len() > 3);
        assert_eq!(fit(&f, s, 0), "");
        assert_eq!(fit(&f, "", 0), "");
    }
}
