//! One-line messages on stderr, each written with a single `write(2)`.
//!
//! The processes of a run share the launcher's stderr. `eprintln!` writes a
//! line in pieces (stderr is unbuffered: one write per formatted argument),
//! so two processes reporting the same fault at once interleaved mid-word
//! ("the the controller (pid controller5559 ..."). [`line`] formats into a
//! stack buffer of `PIPE_BUF` bytes first: a write of at most that many
//! bytes to a pipe is atomic, and nothing is allocated (faults are said
//! from inside the tick loops).

use std::io::{Cursor, Write};

/// Bytes that one `write(2)` to a pipe delivers without interleaving (Linux).
const PIPE_BUF: usize = 4096;

/// Write `args` and a newline to stderr in one `write(2)` when it fits in
/// [`PIPE_BUF`] bytes, else in pieces as `eprintln!` would. Errors writing
/// to stderr are ignored (there is nowhere left to report them).
pub fn line(args: std::fmt::Arguments<'_>) {
    let _ = line_to(&mut std::io::stderr().lock(), args);
}

fn line_to(w: &mut impl Write, args: std::fmt::Arguments<'_>) -> std::io::Result<()> {
    let mut buf = [0u8; PIPE_BUF];
    let mut c = Cursor::new(&mut buf[..]);
    if c.write_fmt(args).is_ok() && c.write_all(b"\n").is_ok() {
        let n = c.position() as usize;
        w.write_all(&buf[..n])
    } else {
        w.write_fmt(args)?;
        w.write_all(b"\n")
    }
}

/// `eprintln!` with the line written at once ([`line`]).
#[macro_export]
macro_rules! say {
    ($($arg:tt)+) => {
        $crate::say::line(format_args!($($arg)+))
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Records every `write` call separately.
    #[derive(Default)]
    struct Writes(Vec<Vec<u8>>);

    impl Write for Writes {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.push(b.to_vec());
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_line_is_one_write_where_write_fmt_makes_one_per_piece() {
        let (who, pid, tick) = ("the controller", 5559, 479);
        let mut pieces = Writes::default();
        writeln!(pieces, "plant: {who} (pid {pid}) died at tick {tick}").unwrap();
        assert!(pieces.0.len() > 1, "{} writes", pieces.0.len());
        let mut once = Writes::default();
        line_to(
            &mut once,
            format_args!("plant: {who} (pid {pid}) died at tick {tick}"),
        )
        .unwrap();
        assert_eq!(once.0.len(), 1);
        assert_eq!(once.0.concat(), pieces.0.concat());
    }

    #[test]
    fn a_line_longer_than_pipe_buf_is_written_whole_in_pieces() {
        let long = "x".repeat(PIPE_BUF + 10);
        let mut w = Writes::default();
        line_to(&mut w, format_args!("{long}")).unwrap();
        assert_eq!(w.0.concat(), format!("{long}\n").into_bytes());
    }
}
