//! End-to-end tests: figures are written to unique directories under
//! `std::env::temp_dir()` and checked at the PNG byte level; pixel checks
//! render into memory.

use std::fs;
use std::path::{Path, PathBuf};

use plotters::prelude::{BitMapBackend, IntoDrawingArea, WHITE};

use super::*;

const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";

/// A fresh, empty, per-test directory.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("refspread-plot-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// Remove a scratch directory, unless `REFSPREAD_PLOT_KEEP` is set (to look
/// at the figures: `REFSPREAD_PLOT_KEEP=1 cargo test -p refspread plot`; the
/// directories are printed).
fn cleanup(dir: &Path) {
    if std::env::var_os("REFSPREAD_PLOT_KEEP").is_some() {
        println!("kept {}", dir.display());
    } else {
        fs::remove_dir_all(dir).unwrap();
    }
}

/// Check signature, IHDR and IEND; return (width, height).
fn png_dimensions(bytes: &[u8]) -> (u32, u32) {
    assert!(
        bytes.len() > 33 + 12,
        "PNG too short: {} bytes",
        bytes.len()
    );
    assert_eq!(&bytes[..8], PNG_SIGNATURE, "not a PNG");
    assert_eq!(&bytes[12..16], b"IHDR", "first chunk is not IHDR");
    assert_eq!(
        &bytes[bytes.len() - 8..bytes.len() - 4],
        b"IEND",
        "no IEND at the end"
    );
    let be = |r: std::ops::Range<usize>| u32::from_be_bytes(bytes[r].try_into().unwrap());
    (be(16..20), be(20..24))
}

/// Size of an all-white PNG of the given size, as encoded by the same backend.
fn blank_png_len(dir: &Path, w: u32, h: u32) -> u64 {
    let path = dir.join("blank.png");
    {
        let root = BitMapBackend::new(&path, (w, h)).into_drawing_area();
        root.fill(&WHITE).unwrap();
        root.present().unwrap();
    }
    let len = fs::metadata(&path).unwrap().len();
    fs::remove_file(&path).unwrap();
    len
}

/// Render into memory exactly as `save_png` does (RGB, row-major).
fn render_rgb(fig: &Figure) -> Vec<u8> {
    assert!(font::ensure_registered());
    let (w, h) = fig.dimensions();
    let buf = render::rasterize(fig).expect("render");
    assert_eq!(buf.len(), w as usize * h as usize * 3);
    buf
}

/// Number of pixels within `tol` (per channel) of `c`, inside the pixel box
/// `x0..x1, y0..y1`.
fn count_color(
    buf: &[u8],
    w: u32,
    c: Color,
    tol: u8,
    (x0, x1, y0, y1): (u32, u32, u32, u32),
) -> usize {
    let mut n = 0;
    for y in y0..y1 {
        for x in x0..x1 {
            let i = (y as usize * w as usize + x as usize) * 3;
            let close = |a: u8, b: u8| a.abs_diff(b) <= tol;
            if close(buf[i], c.0) && close(buf[i + 1], c.1) && close(buf[i + 2], c.2) {
                n += 1;
            }
        }
    }
    n
}

fn sine(n: usize, amp: f64, t_end: f64) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let t = t_end * i as f64 / (n - 1) as f64;
            (t, amp * (3.0 * t).sin())
        })
        .collect()
}

/// The 2x2 figure of the main test.
fn demo_figure() -> Figure {
    let mut fig = Figure::new("Reference spreading: demo", 2, 2);
    fig.panel_mut(0, 0)
        .title("Plank angle")
        .x_label("t [s]")
        .y_label("θ [rad]")
        .add(Series::new(
            "t = 1.2 s",
            sine(400, 1.0, 4.0),
            Style::solid(Color::RED),
        ))
        .add(Series::new(
            "reference",
            sine(400, 0.8, 4.0),
            Style::dashed(Color::BLACK),
        ))
        .vline(0.8, "impact")
        .vline(1.8, "release")
        .band(0.0, 0.8, "00", palette(2))
        .band(0.8, 1.8, "01", palette(1))
        .band(1.8, 4.0, "11", palette(4));
    fig.panel_mut(0, 1)
        .title("Convergence (log-log)")
        .x_label("h [s]")
        .y_label("error")
        .x_scale(Scale::Log10)
        .y_scale(Scale::Log10)
        .add(Series::new(
            "Euler",
            (0..30).map(|i| {
                let h = 10f64.powf(-4.0 + 0.1 * f64::from(i));
                (h, 3.0 * h)
            }),
            Style::solid(Color::BLUE).marker(Marker::Circle),
        ))
        .add(Series::new(
            "RK4",
            (0..30).map(|i| {
                let h = 10f64.powf(-4.0 + 0.1 * f64::from(i));
                (h, 0.5 * h.powi(4))
            }),
            Style::dotted(Color::MAGENTA).width(3),
        ));
    fig.panel_mut(1, 0)
        .title("Impacts")
        .x_label("t [s]")
        .y_label("λ [N s]")
        .add(Series::new(
            "impulses",
            [(0.8, 2.0), (1.2, 1.5), (1.8, 0.7), (3.0, 0.2)],
            Style::markers(Color::BEIGE, Marker::Cross).width(3),
        ))
        .add(Series::new(
            "",
            [(0.0, 0.0), (4.0, 2.0)],
            Style::solid(palette(7)).width(1),
        ));
    // (1, 1) stays empty: "no data".
    fig
}

#[test]
fn plot_2x2_figure_saves_a_real_png() {
    let dir = scratch("2x2");
    let path = dir.join("figures").join("deep").join("demo.png"); // parents missing
    let fig = demo_figure();
    fig.save_png(&path).expect("save");
    let bytes = fs::read(&path).unwrap();
    assert_eq!(png_dimensions(&bytes), (1200, 800));
    let blank = blank_png_len(&dir, 1200, 800);
    assert!(
        bytes.len() as u64 > 4 * blank,
        "figure PNG ({} bytes) hardly larger than a blank one ({blank} bytes)",
        bytes.len()
    );
    let distinct: std::collections::HashSet<u8> = bytes[33..].iter().copied().collect();
    assert!(distinct.len() > 200, "compressed data looks blank");

    // Other sizes are honoured, and an existing file is replaced.
    fig.clone()
        .size(640, 480)
        .save_png(&path)
        .expect("overwrite");
    assert_eq!(png_dimensions(&fs::read(&path).unwrap()), (640, 480));
    // No temporary files are left behind.
    let names: Vec<String> = fs::read_dir(path.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["demo.png"]);
    cleanup(&dir);
}

#[test]
fn plot_pixels_show_series_bands_and_legend() {
    let fig = demo_figure();
    let (w, h) = fig.dimensions();
    let buf = render_rgb(&fig);
    let (hw, hh) = (w / 2, h / 2);
    let top_left = (0, hw, 0, hh);
    let top_right = (hw, w, 0, hh);
    let bottom_left = (0, hw, hh, h);
    let bottom_right = (hw, w, hh, h);
    // Series colours appear where they were drawn, and only there.
    assert!(count_color(&buf, w, Color::RED, 10, top_left) > 500);
    assert!(count_color(&buf, w, Color::BLUE, 10, top_right) > 200);
    assert!(count_color(&buf, w, Color::MAGENTA, 10, top_right) > 100);
    assert!(count_color(&buf, w, Color::BEIGE, 10, bottom_left) > 30);
    for quadrant in [top_right, bottom_left, bottom_right] {
        assert_eq!(count_color(&buf, w, Color::RED, 10, quadrant), 0);
    }
    // The empty panel: frame, axes and the "no data" note, nothing coloured.
    let dark = count_color(&buf, w, Color::BLACK, 60, bottom_right);
    assert!(dark > 200, "empty panel not drawn ({dark} dark pixels)");
    for c in [Color::BLUE, Color::MAGENTA, Color::BEIGE] {
        assert_eq!(count_color(&buf, w, c, 10, bottom_right), 0);
    }
    // Legend: an opaque-ish white box in the upper right of the first panel
    // hides the grid; bands tint the strip under the title.
    let band = palette(1);
    let tinted = Color(
        (255.0 * 0.65 + f64::from(band.0) * 0.35) as u8,
        (255.0 * 0.65 + f64::from(band.1) * 0.35) as u8,
        (255.0 * 0.65 + f64::from(band.2) * 0.35) as u8,
    );
    assert!(
        count_color(&buf, w, tinted, 6, top_left) > 300,
        "band strip missing"
    );
}

#[test]
fn plot_edge_cases_save_without_panicking() {
    let dir = scratch("edge");
    let nan = f64::NAN;
    let inf = f64::INFINITY;
    let mut cases: Vec<(&str, Figure)> = Vec::new();

    let mut f = Figure::new("empty series", 1, 1);
    f.panel_mut(0, 0)
        .add(Series::new("nothing", [], Style::default()));
    cases.push(("empty_series", f));

    let mut f = Figure::new("single point", 1, 2);
    f.panel_mut(0, 0)
        .add(Series::new("one", [(1.0, 2.0)], Style::solid(Color::RED)));
    f.panel_mut(0, 1)
        .x_scale(Scale::Log10)
        .y_scale(Scale::Log10)
        .add(Series::new(
            "one",
            [(1.0, 2.0)],
            Style::markers(Color::RED, Marker::Circle),
        ));
    cases.push(("single_point", f));

    let mut f = Figure::new("nan points", 1, 2);
    f.panel_mut(0, 0).add(Series::new(
        "gappy",
        [
            (0.0, 1.0),
            (1.0, nan),
            (2.0, 3.0),
            (nan, nan),
            (3.0, 2.0),
            (inf, 1.0),
            (4.0, -inf),
        ],
        Style::dashed(Color::BLUE).marker(Marker::Cross),
    ));
    f.panel_mut(0, 1)
        .add(Series::new("all nan", [(nan, nan); 10], Style::default()));
    cases.push(("nan_points", f));

    let mut f = Figure::new("non-positive on log axes", 1, 2);
    f.panel_mut(0, 0)
        .y_scale(Scale::Log10)
        .add(Series::new(
            "mixed",
            [
                (0.0, -1.0),
                (1.0, 0.0),
                (2.0, 10.0),
                (3.0, 100.0),
                (4.0, -5.0),
            ],
            Style::default(),
        ))
        .band(-1.0, 2.5, "00", Color::RED);
    f.panel_mut(0, 1)
        .x_scale(Scale::Log10)
        .y_scale(Scale::Log10)
        .x_range(0.0, 100.0)
        .y_range(-1.0, -0.5)
        .add(Series::new(
            "all non-positive",
            [(-1.0, -1.0), (0.0, 0.0)],
            Style::default(),
        ))
        .vline(-3.0, "invisible")
        .band(0.0, inf, "all", Color::BLUE);
    cases.push(("log_non_positive", f));

    let mut f = Figure::new("all equal and huge", 2, 2);
    f.panel_mut(0, 0)
        .add(Series::new("const", [(1.0, 5.0); 20], Style::default()));
    f.panel_mut(0, 1).add(Series::new(
        "huge",
        [
            (-f64::MAX, f64::MAX),
            (0.0, 0.0),
            (f64::MAX, -f64::MAX),
            (1e300, 1e-300),
        ],
        Style::solid(Color::RED).marker(Marker::Circle),
    ));
    f.panel_mut(1, 0)
        .x_scale(Scale::Log10)
        .y_scale(Scale::Log10)
        .add(Series::new(
            "tiny..huge",
            [
                (f64::MIN_POSITIVE, 1e-300),
                (1e300, f64::MAX),
                (5e-324, 1.0),
            ],
            Style::default(),
        ));
    f.panel_mut(1, 1)
        .x_range(nan, inf)
        .y_range(3.0, 3.0)
        .add(Series::new(
            "outside",
            [(10.0, 10.0), (20.0, 20.0)],
            Style::dotted(Color::BLACK),
        ))
        .vline(nan, "nan")
        .vline(15.0, "mid")
        .band(nan, 1.0, "nan band", Color::RED)
        .band(30.0, 12.0, "reversed", Color::MAGENTA);
    cases.push(("equal_and_huge", f));

    let mut f = Figure::new("", 0, 0).size(32, 32);
    f.panel_mut(0, 0)
        .title("tiny")
        .add(Series::new("x", sine(5, 1.0, 1.0), Style::default()));
    cases.push(("tiny_image", f));

    let mut f = Figure::new("strings\n\twith\u{7}control", 1, 1).size(300, 200);
    let long = "very long label ".repeat(200);
    f.panel_mut(0, 0)
        .title(long.clone())
        .x_label("\u{0}")
        .y_label(long.clone())
        .add(Series::new(
            long.clone(),
            sine(50, 1.0, 2.0),
            Style::default().width(0),
        ))
        .add(Series::new(
            "wide",
            sine(50, 0.5, 2.0),
            Style::default().width(u32::MAX),
        ))
        .vline(1.0, long.clone())
        .band(0.0, 2.0, long, Color::BEIGE);
    cases.push(("strings", f));

    let mut f = Figure::new("grown grid", 1, 1);
    f.panel_mut(2, 3)
        .add(Series::new("corner", sine(20, 1.0, 1.0), Style::default()));
    assert_eq!(f.grid(), (3, 4));
    cases.push(("grown_grid", f));

    let mut f = Figure::new("many points", 1, 1);
    f.panel_mut(0, 0).add(Series::new(
        "dense",
        sine(200_000, 1.0, 100.0),
        Style::dashed(Color::BLUE),
    ));
    cases.push(("many_points", f));

    for (name, fig) in cases {
        let path = dir.join(format!("{name}.png"));
        fig.save_png(&path)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let bytes = fs::read(&path).unwrap();
        assert_eq!(png_dimensions(&bytes), fig.dimensions(), "{name}");
    }
    cleanup(&dir);
}

#[test]
fn plot_errors_are_one_line_and_name_the_file() {
    let dir = scratch("errors");
    let fig = demo_figure();

    let bad = dir.join("bad-size.png");
    for (w, h) in [(0, 0), (10, 800), (1200, 100_000)] {
        let e = fig.clone().size(w, h).save_png(&bad).unwrap_err();
        assert!(matches!(e, PlotError::InvalidSize { .. }), "{e}");
        assert!(e.to_string().contains(&bad.display().to_string()), "{e}");
    }
    assert!(!bad.exists());

    let e = fig.save_png(Path::new("")).unwrap_err();
    assert!(matches!(e, PlotError::InvalidPath { .. }), "{e}");

    let mut huge = Figure::new("too many panels", 1, 1);
    huge.panel_mut(usize::MAX - 1, 0);
    let e = huge.save_png(&dir.join("grid.png")).unwrap_err();
    assert!(matches!(e, PlotError::GridTooLarge { .. }), "{e}");

    // A parent "directory" that is a regular file cannot be created.
    let file = dir.join("not-a-dir");
    fs::write(&file, b"x").unwrap();
    let target = file.join("sub").join("fig.png");
    let e = fig.save_png(&target).unwrap_err();
    assert!(matches!(e, PlotError::CreateDir { .. }), "{e}");
    let text = e.to_string();
    assert!(text.contains(&target.display().to_string()), "{text}");
    assert!(!text.contains('\n'), "{text}");

    // The target is an existing directory: rendering works, the final rename
    // fails, and the temporary file is cleaned up.
    let as_dir = dir.join("is-a-dir.png");
    fs::create_dir(&as_dir).unwrap();
    fs::write(as_dir.join("keep"), b"x").unwrap();
    let e = fig.save_png(&as_dir).unwrap_err();
    assert!(matches!(e, PlotError::Write { .. }), "{e}");
    assert!(e.to_string().contains(&as_dir.display().to_string()), "{e}");
    assert!(!e.to_string().contains('\n'), "{e}");
    let leftovers: Vec<_> = fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    cleanup(&dir);
}

#[test]
fn plot_saves_concurrently() {
    let dir = scratch("threads");
    std::thread::scope(|s| {
        for i in 0..4 {
            let dir = &dir;
            s.spawn(move || {
                let mut fig = Figure::new(&format!("thread {i}"), 1, 1).size(400, 300);
                fig.panel_mut(0, 0).add(Series::new(
                    "s",
                    sine(100, 1.0, 3.0),
                    Style::solid(palette(i)),
                ));
                let path = dir.join(format!("t{i}.png"));
                fig.save_png(&path).unwrap();
                assert_eq!(png_dimensions(&fs::read(&path).unwrap()), (400, 300));
            });
        }
    });
    cleanup(&dir);
}

/// Values that tend to break plotting code.
fn nasty() -> impl proptest::strategy::Strategy<Value = f64> {
    use proptest::prelude::*;
    prop_oneof![
        any::<f64>(),
        -10.0..10.0f64,
        1e-300..1e300f64,
        Just(0.0),
        Just(-0.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(5e-324),
    ]
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 64, failure_persistence: None, ..proptest::prelude::ProptestConfig::default() })]

    /// Whatever the data, rendering succeeds (and so cannot panic).
    #[test]
    fn plot_random_panels_render(
        points in proptest::collection::vec((nasty(), nasty()), 0..40),
        scales in (proptest::bool::ANY, proptest::bool::ANY),
        x_range in proptest::option::of((nasty(), nasty())),
        y_range in proptest::option::of((nasty(), nasty())),
        vlines in proptest::collection::vec(nasty(), 0..3),
        bands in proptest::collection::vec((nasty(), nasty()), 0..3),
        kind in 0usize..8,
        size in (32u32..400, 32u32..300),
    ) {
        let scale = |log: bool| if log { Scale::Log10 } else { Scale::Linear };
        let style = match kind {
            0 => Style::solid(palette(kind)),
            1 => Style::dashed(palette(kind)),
            2 => Style::dotted(palette(kind)).width(5),
            3 => Style::markers(palette(kind), Marker::Circle),
            4 => Style::markers(palette(kind), Marker::Cross),
            5 => Style::solid(palette(kind)).marker(Marker::Circle).width(0),
            6 => Style { line: LineKind::None, marker: None, ..Style::default() },
            _ => Style::dashed(palette(kind)).width(1000),
        };
        let mut fig = Figure::new("random", 1, 2).size(size.0, size.1);
        let p = fig.panel_mut(0, 1);
        p.title("random").x_label("x").y_label("y").x_scale(scale(scales.0)).y_scale(scale(scales.1));
        p.x_range = x_range;
        p.y_range = y_range;
        p.add(Series::new("data", points.clone(), style));
        p.add(Series::new("reversed", points.into_iter().rev(), Style::default()));
        for x in vlines {
            p.vline(x, "v");
        }
        for (a, b) in bands {
            p.band(a, b, "b", Color::RED);
        }
        let rgb = render::rasterize(&fig);
        proptest::prop_assert!(rgb.is_ok(), "{:?}", rgb.err());
    }
}

#[test]
fn plot_heatmap_cells_take_their_colour_and_nan_is_grey() {
    // Two rows (log y: 250 and 1000 Hz), three columns (delays 0, 1, 2 ms).
    let mut fig = Figure::new("", 1, 1).size(600, 400);
    fig.panel_mut(0, 0)
        .x_label("delay [ms]")
        .y_label("rate [Hz]")
        .y_scale(Scale::Log10)
        .heatmap(Heatmap {
            x_edges: vec![-0.5, 0.5, 1.5, 2.5],
            y_edges: vec![125.0, 500.0, 2000.0],
            values: vec![vec![0.0, 0.5, f64::NAN], vec![1.0, 1.0, 1.0]],
            lo: 0.0,
            hi: 1.0,
            decimals: 2,
        })
        .x_ticks(vec![
            (0.0, "0".into()),
            (1.0, "1".into()),
            (2.0, "2".into()),
            (9.0, "off".into()),
        ])
        .y_ticks(vec![(250.0, "250".into()), (1000.0, "1000".into())]);
    let (w, h) = fig.dimensions();
    let buf = render_rgb(&fig);
    let all = (0, w, 0, h);
    let area = |c: Color| count_color(&buf, w, c, 3, all);
    let (dark, mid, bright, grey) = (
        area(heat_color(0.0, 0.0, 1.0)),
        area(heat_color(0.5, 0.0, 1.0)),
        area(heat_color(1.0, 0.0, 1.0)),
        area(heat_color(f64::NAN, 0.0, 1.0)),
    );
    // One cell each of lo, mid and NaN, three of hi: areas in about that ratio.
    assert!(
        dark > 5000 && mid > 5000 && grey > 5000,
        "{dark} {mid} {grey}"
    );
    let ratio = bright as f64 / dark as f64;
    assert!(
        (2.5..3.5).contains(&ratio),
        "three bright cells for one dark: {ratio}"
    );
    // The bright cells are the top row (1000 Hz, higher on the page).
    assert!(count_color(&buf, w, heat_color(1.0, 0.0, 1.0), 3, (0, w, 0, h / 2)) > bright / 2);
    // The ramp runs dark to bright and is clamped outside [lo, hi].
    let lum = |c: Color| u32::from(c.0) * 299 + u32::from(c.1) * 587 + u32::from(c.2) * 114;
    let steps: Vec<u32> = (0..=10)
        .map(|i| lum(heat_color(f64::from(i) / 10.0, 0.0, 1.0)))
        .collect();
    assert!(steps.windows(2).all(|p| p[0] < p[1]), "{steps:?}");
    assert_eq!(heat_color(-5.0, 0.0, 1.0), heat_color(0.0, 0.0, 1.0));
    assert_eq!(heat_color(7.0, 0.0, 1.0), heat_color(1.0, 0.0, 1.0));
}
