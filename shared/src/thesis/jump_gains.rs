//! The constant jump gains printed in (E.5) and (E.6), and their comparison
//! with computed ones entry by entry.

use nalgebra::SMatrix;

/// (E.5), `11<-01<-00 G(tau)`, as printed (row-major).
pub const E5: [[&str; 8]; 8] = [
    ["1", "0.041", "0.0017", "0", "0", "0", "0", "0"],
    ["0", "0", "0", "0", "0", "0", "0", "0"],
    ["0", "0", "0", "0", "0", "0", "0", "0"],
    ["0", "0.2736", "0.0114", "1", "0", "0", "0", "0"],
    [
        "-0.0865", "-0.2688", "0.3579", "0", "1", "0.0410", "0.0017", "0",
    ],
    ["0", "0", "0", "0", "0", "0", "0", "0"],
    ["0", "0", "0", "0", "0", "0", "0", "0"],
    [
        "-0.5769", "-0.0150", "2.1631", "0", "0", "0.2736", "0.0114", "1",
    ],
];

/// (E.6), `11<-10<-00 G(tau)`, as printed (row-major).
pub const E6: [[&str; 8]; 8] = [
    ["1", "0.041", "0.0017", "0", "0", "0", "0", "0"],
    ["0", "0", "0", "0", "0", "0", "0", "0"],
    ["0", "0", "0", "0", "0", "0", "0", "0"],
    ["0", "-0.2736", "0.0114", "1", "0", "0", "0", "0"],
    [
        "-0.0865", "-0.2688", "-0.7518", "0", "1", "0.0410", "0.0017", "0",
    ],
    ["0", "0", "0", "0", "0", "0", "0", "0"],
    ["0", "0", "0", "0", "0", "0", "0", "0"],
    [
        "-0.5769", "-0.0150", "-4.4044", "0", "0", "0.2736", "0.0114", "1",
    ],
];

/// How a computed entry relates to the printed one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Agreement {
    /// Equal to the printed digits (within half a unit of the last printed digit).
    Match,
    /// A typo in the thesis (ERRATA): (E.6) entry (4,2) is `+0.2736`.
    Typo,
    /// Depends on the accelerations of the contact-phase reference at `tau+`,
    /// which the thesis does not state (ERRATA): entries (5,2), (8,2), (5,3), (8,3).
    UnstatedChoice,
    /// Differs without a known reason.
    Mismatch,
}

/// One entry of the comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct GainComparison {
    /// `"E.5"` or `"E.6"`.
    pub matrix: &'static str,
    /// 1-based row.
    pub row: usize,
    /// 1-based column.
    pub col: usize,
    /// The printed text.
    pub printed: &'static str,
    /// The computed value.
    pub computed: f64,
    /// `computed - printed`.
    pub difference: f64,
    /// The verdict.
    pub agreement: Agreement,
}

/// Half a unit of the last printed digit of `text`.
fn resolution(text: &str) -> f64 {
    let decimals = text.split_once('.').map_or(0, |(_, d)| d.len()).max(4);
    0.5 * 10f64.powi(-(decimals as i32))
}

/// Compare the computed `11<-01<-00` and `11<-10<-00` gains with (E.5), (E.6).
pub fn compare_jump_gains(
    g_left_first: &SMatrix<f64, 8, 8>,
    g_right_first: &SMatrix<f64, 8, 8>,
) -> Vec<GainComparison> {
    let mut out = Vec::with_capacity(128);
    for (name, printed, g) in [("E.5", &E5, g_left_first), ("E.6", &E6, g_right_first)] {
        for r in 0..8 {
            for c in 0..8 {
                let text = printed[r][c];
                let value: f64 = text.parse().expect("printed numbers parse");
                let computed = g[(r, c)];
                let difference = computed - value;
                let unstated = matches!((r + 1, c + 1), (5, 2) | (8, 2) | (5, 3) | (8, 3));
                let agreement = if difference.abs() <= resolution(text) {
                    Agreement::Match
                } else if name == "E.6"
                    && (r + 1, c + 1) == (4, 2)
                    && (computed + value).abs() <= resolution(text)
                {
                    Agreement::Typo
                } else if unstated {
                    Agreement::UnstatedChoice
                } else {
                    Agreement::Mismatch
                };
                out.push(GainComparison {
                    matrix: name,
                    row: r + 1,
                    col: c + 1,
                    printed: text,
                    computed,
                    difference,
                    agreement,
                });
            }
        }
    }
    out
}
