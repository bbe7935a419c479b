//! Writers: one JSON object on stdout, CSV files, plain-text tables.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use nalgebra::{SMatrix, SVector};
use serde_json::Value;

use crate::error::{CliError, io_error};

/// A vector as a JSON array (non-finite entries become `null`).
pub fn vec_json<const N: usize>(v: &SVector<f64, N>) -> Value {
    Value::Array(v.iter().map(|&x| num(x)).collect())
}

/// A number as JSON (`null` when not finite, as JSON has no NaN).
pub fn num(x: f64) -> Value {
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

/// A matrix as row-major nested JSON arrays.
pub fn mat_json<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Value {
    Value::Array(
        (0..R)
            .map(|r| Value::Array((0..C).map(|c| num(m[(r, c)])).collect()))
            .collect(),
    )
}

/// Print exactly one JSON object (pretty, newline-terminated) on stdout.
pub fn print_json(v: &Value) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(v)
        .map_err(|e| CliError::internal(format!("cannot format JSON: {e}")))?;
    println!("{text}");
    Ok(())
}

/// Create `dir` (and parents) for output files.
pub fn ensure_dir(dir: &Path) -> Result<(), CliError> {
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, &e))?;
    if !dir.is_dir() {
        return Err(CliError::bad(format!(
            "--out {}: not a directory",
            dir.display()
        )));
    }
    Ok(())
}

/// A CSV file written row by row. Fields are numbers or simple words; a
/// field containing a comma or a quote is quoted.
pub struct Csv {
    path: PathBuf,
    out: BufWriter<File>,
}

impl Csv {
    /// Create `path` and write the header.
    pub fn create(path: &Path, header: &[&str]) -> Result<Self, CliError> {
        let file = File::create(path).map_err(|e| io_error(path, &e))?;
        let mut csv = Csv {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
        };
        let fields: Vec<String> = header.iter().map(|s| (*s).to_owned()).collect();
        csv.row(&fields)?;
        Ok(csv)
    }

    /// Write one row.
    pub fn row(&mut self, fields: &[String]) -> Result<(), CliError> {
        let mut line = String::new();
        for (i, f) in fields.iter().enumerate() {
            if i > 0 {
                line.push(',');
            }
            if f.contains([',', '"', '\n']) {
                let _ = write!(line, "\"{}\"", f.replace('"', "\"\""));
            } else {
                line.push_str(f);
            }
        }
        line.push('\n');
        self.out
            .write_all(line.as_bytes())
            .map_err(|e| io_error(&self.path, &e))
    }

    /// Flush to disk.
    pub fn finish(mut self) -> Result<(), CliError> {
        self.out.flush().map_err(|e| io_error(&self.path, &e))
    }
}

/// A number for CSV: shortest round-trip form (scientific when tiny or
/// huge), `nan` when not finite.
pub fn f(x: f64) -> String {
    if x == 0.0 || (x.is_finite() && (1e-4..1e6).contains(&x.abs())) {
        format!("{x}")
    } else if x.is_finite() {
        format!("{x:e}")
    } else {
        "nan".to_owned()
    }
}

/// A plain-text table with right-aligned columns.
pub fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let n = header.len();
    let mut width: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (w, c) in width.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let mut out = String::new();
    let line = |cells: &[String], out: &mut String| {
        let mut s = String::new();
        for (i, c) in cells.iter().enumerate().take(n) {
            let pad = width[i].saturating_sub(c.chars().count());
            s.push_str("  ");
            s.push_str(&" ".repeat(pad));
            s.push_str(c);
        }
        out.push_str(s.trim_end());
        out.push('\n');
    };
    let head: Vec<String> = header.iter().map(|s| (*s).to_owned()).collect();
    line(&head, &mut out);
    let rule: Vec<String> = width.iter().map(|&w| "-".repeat(w)).collect();
    line(&rule, &mut out);
    for r in rows {
        line(r, &mut out);
    }
    out
}

/// `x` with `digits` decimals, without the sign of a value that rounds to zero.
pub fn fixed(x: f64, digits: usize) -> String {
    let s = format!("{x:.digits$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_owned(),
        _ => s,
    }
}

/// A vector as `(a, b, c)` with `digits` decimals.
pub fn vec_text<const N: usize>(v: &SVector<f64, N>, digits: usize) -> String {
    let items: Vec<String> = v.iter().map(|&x| fixed(x, digits)).collect();
    format!("({})", items.join(", "))
}

/// A number in engineering-friendly form: fixed for moderate, scientific otherwise.
pub fn g(x: f64) -> String {
    if !x.is_finite() {
        return "-".to_owned();
    }
    let a = x.abs();
    if a != 0.0 && !(1e-3..1e4).contains(&a) {
        format!("{x:.3e}")
    } else {
        format!("{x:.4}")
    }
}
