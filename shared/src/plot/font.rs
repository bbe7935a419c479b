//! The embedded font.
//!
//! plotters' `ab_glyph` backend never looks at the system: it only knows the
//! fonts registered with [`plotters::style::register_font`]. We embed DejaVu
//! Sans (see `shared/assets/DejaVu-LICENSE.txt`) and register it once, under
//! the family name `"sans-serif"` that every text style in this module uses.

use std::sync::Once;
use std::sync::atomic::{AtomicBool, Ordering};

use plotters::style::FontStyle;

/// DejaVu Sans 2.37, Bitstream Vera licence.
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// The family name all our text styles use.
pub(crate) const FAMILY: &str = "sans-serif";

static REGISTER: Once = Once::new();
static REGISTERED: AtomicBool = AtomicBool::new(false);

/// Register the embedded font (first call only) and report whether it is
/// available. Safe to call from many threads.
pub(crate) fn ensure_registered() -> bool {
    REGISTER.call_once(|| {
        let ok = plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok();
        REGISTERED.store(ok, Ordering::Release);
    });
    REGISTERED.load(Ordering::Acquire)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_font_registers_and_measures_text() {
        assert!(ensure_registered());
        assert!(ensure_registered(), "second call must not fail");
        let font = plotters::style::FontDesc::new(
            plotters::style::FontFamily::SansSerif,
            20.0,
            FontStyle::Normal,
        );
        let (w, h) = font.box_size("Hello").expect("font available");
        assert!(w > 20 && h > 5, "implausible text box {w}x{h}");
    }
}
