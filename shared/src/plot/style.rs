//! Colours and line/marker styles.

/// An opaque sRGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Color(pub u8, pub u8, pub u8);

impl Color {
    /// Thesis colour of the t = 0.8 s curves (a beige that is still visible on
    /// white).
    pub const BEIGE: Color = Color(214, 176, 112);
    /// Thesis colour of the t = 1.2 s curves.
    pub const RED: Color = Color(220, 20, 30);
    /// Thesis colour of the t = 1.8 s curves.
    pub const MAGENTA: Color = Color(200, 0, 200);
    /// Thesis colour of the t = 3.0 s curves.
    pub const BLUE: Color = Color(20, 60, 220);
    /// Black, for references and annotations.
    pub const BLACK: Color = Color(0, 0, 0);
    /// Mid grey, for secondary annotations.
    pub const GREY: Color = Color(128, 128, 128);

    /// The thesis colours of the t = 0.8 / 1.2 / 1.8 / 3.0 s curves, in order.
    pub const THESIS: [Color; 4] = [Color::BEIGE, Color::RED, Color::MAGENTA, Color::BLUE];

    pub(crate) fn rgb(self) -> plotters::style::RGBColor {
        plotters::style::RGBColor(self.0, self.1, self.2)
    }
}

/// Eight colours that are easy to tell apart on white (the first eight of
/// the "tab10" scheme); `palette(i)` cycles for `i >= 8`.
pub fn palette(i: usize) -> Color {
    const P: [Color; 8] = [
        Color(31, 119, 180),  // blue
        Color(255, 127, 14),  // orange
        Color(44, 160, 44),   // green
        Color(214, 39, 40),   // red
        Color(148, 103, 189), // purple
        Color(140, 86, 75),   // brown
        Color(227, 119, 194), // pink
        Color(127, 127, 127), // grey
    ];
    P[i % P.len()]
}

/// How the points of a series are connected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum LineKind {
    /// Continuous line.
    #[default]
    Solid,
    /// Long dashes.
    Dashed,
    /// Short dots.
    Dotted,
    /// No line (use with a marker for a scatter plot).
    None,
}

/// Symbol drawn at every point of a series.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Marker {
    /// Filled circle.
    Circle,
    /// Diagonal cross.
    Cross,
}

/// Appearance of a series.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Style {
    /// Line and marker colour.
    pub color: Color,
    /// Line kind.
    pub line: LineKind,
    /// Optional marker at every point.
    pub marker: Option<Marker>,
    /// Line width in pixels (clamped to 1..=16 when drawing); markers scale
    /// with it.
    pub width: u32,
}

impl Default for Style {
    fn default() -> Self {
        Style::solid(palette(0))
    }
}

impl Style {
    /// Solid line, width 2.
    pub fn solid(color: Color) -> Self {
        Style {
            color,
            line: LineKind::Solid,
            marker: None,
            width: 2,
        }
    }

    /// Dashed line, width 2.
    pub fn dashed(color: Color) -> Self {
        Style {
            line: LineKind::Dashed,
            ..Style::solid(color)
        }
    }

    /// Dotted line, width 2.
    pub fn dotted(color: Color) -> Self {
        Style {
            line: LineKind::Dotted,
            ..Style::solid(color)
        }
    }

    /// Markers only, no line.
    pub fn markers(color: Color, marker: Marker) -> Self {
        Style {
            line: LineKind::None,
            marker: Some(marker),
            ..Style::solid(color)
        }
    }

    /// Same style with another line width.
    pub fn width(mut self, width: u32) -> Self {
        self.width = width;
        self
    }

    /// Same style with a marker at every point.
    pub fn marker(mut self, marker: Marker) -> Self {
        self.marker = Some(marker);
        self
    }

    /// Width actually used for drawing.
    pub(crate) fn draw_width(&self) -> u32 {
        self.width.clamp(1, 16)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_palette_has_eight_distinct_colours_and_cycles() {
        let colours: std::collections::HashSet<Color> = (0..8).map(palette).collect();
        assert_eq!(colours.len(), 8);
        assert_eq!(palette(8), palette(0));
        assert_eq!(palette(usize::MAX), palette(usize::MAX % 8));
    }

    #[test]
    fn plot_style_builders() {
        let s = Style::dashed(Color::RED).width(3).marker(Marker::Cross);
        assert_eq!(s.line, LineKind::Dashed);
        assert_eq!(s.marker, Some(Marker::Cross));
        assert_eq!(s.width, 3);
        assert_eq!(Style::solid(Color::BLUE).width(0).draw_width(), 1);
        assert_eq!(Style::solid(Color::BLUE).width(u32::MAX).draw_width(), 16);
    }
}
