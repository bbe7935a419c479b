//! Drawing helpers shared by the figures: broken lines at jumps, mode
//! bars, exit markers, thesis colours.

use refspread::hybrid::Mode;
use refspread::plot::{Color, Marker, Panel, Series, Style};

use super::data::{LocalPt, PlantRun};
use crate::common::label;

/// The plant trajectory (thesis: red line).
pub const PLANT: Color = Color::RED;
/// The first-order approximation `alpha + eps z` (thesis: blue line).
pub const APPROX: Color = Color::BLUE;
/// Figure 5.25(b): the error `|x - alphabar|` (pink).
pub const PINK: Color = Color(225, 80, 170);
/// Figure 5.25(b): `|eps z|` (green).
pub const GREEN: Color = Color(30, 150, 60);
/// Figure F.10: the RS error (purple).
pub const PURPLE: Color = Color(120, 30, 170);

/// Unit note for norms of the full state.
pub const STATE_UNITS: &str = "(m, rad, m/s, rad/s mixed)";

/// Colour of contact gain number `i` of the legend. The thesis's legend is
/// not in the text; its Figure 5.18 discussion names beige and magenta as the
/// two gains whose prediction error grows (the lowest gains, K = 40 the worst)
/// and red, blue and black as converging, so the gains take these colours in
/// increasing order.
pub fn gain_color(i: usize) -> Color {
    const C: [Color; 5] = [
        Color::BEIGE,
        Color::MAGENTA,
        Color::RED,
        Color::BLUE,
        Color::BLACK,
    ];
    C[i % C.len()]
}

/// `(t, f(point))` with a NaN break before every post-jump point.
pub fn local_line(pts: &[LocalPt], f: impl Fn(&LocalPt) -> f64) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(pts.len() + 4);
    for p in pts {
        if p.jump {
            out.push((f64::NAN, f64::NAN));
        }
        out.push((p.t, f(p)));
    }
    out
}

/// `(t, f(point))` of a plant run with breaks at its events, from `from` on.
pub fn plant_line(
    run: &PlantRun,
    from: f64,
    f: impl Fn(&super::data::PlantPt) -> f64,
) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(run.pts.len() + 4);
    for p in run.pts.iter().filter(|p| p.t >= from) {
        if p.jump {
            out.push((f64::NAN, f64::NAN));
        }
        out.push((p.t, f(p)));
    }
    out
}

/// Like [`plant_line`], but the error `e_R` is left out (a gap) in the
/// unspecified modes, where it is not defined (Section 3.2.3).
pub fn error_line(
    run: &PlantRun,
    from: f64,
    f: impl Fn(&super::data::PlantPt) -> f64,
) -> Vec<(f64, f64)> {
    plant_line(run, from, |p| if p.unspecified { f64::NAN } else { f(p) })
}

/// Local-model series restricted to `t >= from`.
pub fn local_from(pts: &[LocalPt], from: f64) -> Vec<LocalPt> {
    pts.iter().copied().filter(|p| p.t >= from).collect()
}

/// Colour of a mode bar: free flight grey, single contact (unspecified) orange, both contacts red.
pub fn mode_color(m: Mode) -> Color {
    match m.count() {
        0 => Color(150, 150, 150),
        1 => Color(255, 140, 0),
        _ => PLANT,
    }
}

/// Mode bars of a plant run along the top of `p` (thesis: bars above the
/// figure; orange = the unspecified single-contact mode).
pub fn mode_bands(p: &mut Panel, run: &PlantRun, from: f64) {
    for (a, b, m) in run.mode_intervals() {
        if b <= from {
            continue;
        }
        let text = if m.count() == 1 {
            format!("x: {} (unspecified)", label(m))
        } else {
            format!("x: {}", label(m))
        };
        p.band(a.max(from), b, text, mode_color(m));
    }
}

/// A vertical line at the nominal event time, where `alpha` and `alpha + eps z` jump.
pub fn tau_line(p: &mut Panel, _tau: f64) {
    p.vline(_tau, "τ");
}

/// A cross at the last point of `line` below `top` when the run stopped
/// early, named for the legend ("off scale" when the run left the panel first).
pub fn exit_marker(p: &mut Panel, run: &PlantRun, line: &[(f64, f64)], color: Color, top: f64) {
    let Some(text) = run.stop_short() else {
        return;
    };
    let finite = |q: &&(f64, f64)| q.0.is_finite() && q.1.is_finite();
    let last = line.iter().rev().find(finite).copied();
    let shown = line
        .iter()
        .rev()
        .filter(finite)
        .find(|q| q.1 <= top)
        .copied();
    if let Some(at) = shown {
        let off = last.is_some_and(|l| l.1 > top);
        p.add(Series::new(
            if off {
                format!("× off scale; {text}")
            } else {
                format!("× {text}")
            },
            vec![at],
            Style::markers(color, Marker::Cross).width(4),
        ));
    }
}

/// The largest finite y of `lines` (for fixed ranges that keep diverging runs off scale).
pub fn y_max<'a>(lines: impl IntoIterator<Item = &'a [(f64, f64)]>) -> f64 {
    lines
        .into_iter()
        .flatten()
        .map(|p| p.1)
        .filter(|y| y.is_finite())
        .fold(0.0, f64::max)
}

/// One panel comparing the plant with its first-order approximation:
/// `|x|` (red) and `|alpha + eps z|` (blue, dashed), the plant's mode bars,
/// `tau`, and the exit when the run stopped early.
pub struct StatePanel<'a> {
    /// Panel title.
    pub title: String,
    /// The plant run.
    pub run: &'a PlantRun,
    /// The local model series.
    pub approx: &'a [LocalPt],
    /// Nominal event time.
    pub tau: f64,
    /// Legend of the approximation.
    pub approx_name: &'a str,
    /// Fixed top of the y axis (a diverging run then leaves the panel).
    pub y_top: Option<f64>,
}

impl StatePanel<'_> {
    /// Draw into `p`.
    pub fn draw(&self, p: &mut Panel) {
        let eps = self.run.eps;
        let x = plant_line(self.run, f64::NEG_INFINITY, |q| q.x.norm());
        let a = local_line(self.approx, |q| (q.alpha + q.z * eps).norm());
        p.title(self.title.clone())
            .x_label("t [s]")
            .y_label(format!("norm {STATE_UNITS}"));
        mode_bands(p, self.run, f64::NEG_INFINITY);
        tau_line(p, self.tau);
        p.add(Series::new("|x|", x.clone(), Style::solid(PLANT).width(2)));
        p.add(Series::new(
            self.approx_name,
            a.clone(),
            Style::dashed(APPROX).width(2),
        ));
        // Room above the data for the mode bars and the legend.
        let top = self
            .y_top
            .unwrap_or_else(|| y_max([x.as_slice(), a.as_slice()]) * 1.5);
        exit_marker(p, self.run, &x, PLANT, top);
        p.y_range(0.0, top);
    }
}

/// CSV rows (long format) of a plant run with its approximation evaluated at
/// the plant's times: `panel, t, post_event, mode, unspecified, |x|,
/// |alpha + eps z|, |e_R|, |eps z|, |e_R - eps z|, |e_C|`.
pub fn state_rows(
    panel: &str,
    run: &PlantRun,
    setup: &refspread::study::PlankBlockSetup,
    traj: &refspread::homogenization::LocalTrajectory<8>,
) -> Vec<Vec<String>> {
    use crate::output::f;
    let r = &setup.reference;
    run.pts
        .iter()
        .map(|q| {
            let approx = (r.nominal_state(q.t) + traj.z(q.t) * run.eps).norm();
            let ez = q.eps_z.map_or(f64::NAN, |z| z.norm());
            let pred = q.eps_z.map_or(f64::NAN, |z| (q.e_r - z).norm());
            vec![
                panel.to_owned(),
                f(q.t),
                if q.jump { "1" } else { "0" }.to_owned(),
                label(q.mode),
                if q.unspecified { "1" } else { "0" }.to_owned(),
                f(q.x.norm()),
                f(approx),
                f(q.e_r.norm()),
                f(ez),
                f(pred),
                f(q.e_c.norm()),
            ]
        })
        .collect()
}

/// Header of [`state_rows`].
pub const STATE_HEADER: [&str; 11] = [
    "panel",
    "t",
    "post_event",
    "mode",
    "unspecified",
    "abs_x",
    "abs_alpha_plus_eps_z",
    "abs_e_R",
    "abs_eps_z",
    "abs_e_R_minus_eps_z",
    "abs_e_C",
];
