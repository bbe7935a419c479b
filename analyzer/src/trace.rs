//! The analyzer's per-tick trace: one [`TraceRow`] per analysed sample, and
//! the one file ([`TraceFile`], `trace.csv`) that holds the rows of every
//! episode of a run, keyed by an `episode` column as the plant's trace is.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The science and flags of one tick.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TraceRow {
    /// Tick.
    pub tick: u64,
    /// `t_k`.
    pub t: f64,
    /// Plant mode bitmask.
    pub mode: u32,
    /// Sample flags.
    pub flags: u32,
    /// True while the nominal event is incomplete (unspecified modes).
    pub unspecified: bool,
    /// `|e_R|`, mode-matched.
    pub e_r: f64,
    /// `|e_C|`.
    pub e_euclid: f64,
    /// `|eps z|`.
    pub eps_z: f64,
    /// `|e_R - eps z|` (NaN when plant and local model are in different phases).
    pub prediction_error: f64,
    /// `|feedback|` applied over the previous tick.
    pub feedback: f64,
    /// Smallest closed-contact force over the previous tick.
    pub min_contact_force: f64,
}

impl TraceRow {
    /// CSV header of a row (without the file's `episode` column).
    pub const CSV_HEADER: &'static str =
        "tick,t,mode,flags,unspecified,e_R,e_euclid,eps_z,pred_err,feedback,min_contact_force";

    /// Write this row as one CSV line of `episode`.
    pub fn write_csv(&self, episode: u32, w: &mut impl Write) -> std::io::Result<()> {
        writeln!(
            w,
            "{episode},{},{:.9},{},{},{},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.6e}",
            self.tick,
            self.t,
            self.mode,
            self.flags,
            self.unspecified as u8,
            self.e_r,
            self.e_euclid,
            self.eps_z,
            self.prediction_error,
            self.feedback,
            self.min_contact_force
        )
    }
}

/// `trace.csv`: the rows of every episode in one file, appended one episode
/// at a time (so a run's directory holds one analyzer trace however many
/// episodes it runs, and the analyzer holds one episode's rows at most).
pub struct TraceFile {
    path: PathBuf,
    w: BufWriter<File>,
}

impl TraceFile {
    /// The file's header: the episode number, then [`TraceRow::CSV_HEADER`].
    pub fn header() -> String {
        format!("episode,{}", TraceRow::CSV_HEADER)
    }

    /// Start the trace of a run at `path`, replacing an earlier run's.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let mut w = BufWriter::new(File::create(path)?);
        writeln!(w, "{}", Self::header())?;
        w.flush()?;
        Ok(Self {
            path: path.to_owned(),
            w,
        })
    }

    /// Continue the trace at `path` (an analyzer that joined a running run):
    /// the rows of the episodes before the join stay. A last line cut short
    /// (the earlier analyzer was killed while writing) is dropped, so every
    /// line of the file is a whole row; a missing or empty file is started.
    pub fn append(path: &Path) -> std::io::Result<Self> {
        let mut f = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)?;
        let whole = whole_lines_len(&mut f)?;
        f.set_len(whole)?;
        f.seek(SeekFrom::Start(whole))?;
        let mut w = BufWriter::new(f);
        if whole == 0 {
            writeln!(w, "{}", Self::header())?;
            w.flush()?;
        }
        Ok(Self {
            path: path.to_owned(),
            w,
        })
    }

    /// Append the rows of `episode` and flush them to the file.
    pub fn write_episode(&mut self, episode: u32, rows: &[TraceRow]) -> std::io::Result<()> {
        for r in rows {
            r.write_csv(episode, &mut self.w)?;
        }
        self.w.flush()
    }

    /// Where it is.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The length of `f` up to and including its last newline.
fn whole_lines_len(f: &mut File) -> std::io::Result<u64> {
    const CHUNK: u64 = 4096;
    let mut end = f.metadata()?.len();
    let mut buf = vec![0u8; CHUNK as usize];
    while end > 0 {
        let start = end.saturating_sub(CHUNK);
        let n = (end - start) as usize;
        f.seek(SeekFrom::Start(start))?;
        f.read_exact(&mut buf[..n])?;
        if let Some(i) = buf[..n].iter().rposition(|&b| b == b'\n') {
            return Ok(start + i as u64 + 1);
        }
        end = start;
    }
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(tick: u64) -> TraceRow {
        TraceRow {
            tick,
            t: tick as f64 * 1e-3,
            mode: 0,
            flags: 0,
            unspecified: false,
            e_r: 0.5,
            e_euclid: 0.5,
            eps_z: 0.25,
            prediction_error: f64::NAN,
            feedback: 0.0,
            min_contact_force: f64::INFINITY,
        }
    }

    fn lines(path: &Path) -> Vec<String> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .map(str::to_owned)
            .collect()
    }

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("analyzer-trace-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join("trace.csv")
    }

    #[test]
    fn every_episode_goes_into_one_file_keyed_by_its_episode_number() {
        let path = scratch("episodes");
        std::fs::write(&path, "an earlier run's trace\n").unwrap();
        let mut t = TraceFile::create(&path).unwrap();
        t.write_episode(1, &[row(0), row(1)]).unwrap();
        t.write_episode(2, &[row(0)]).unwrap();
        let l = lines(&path);
        assert_eq!(l.len(), 4, "{l:?}");
        assert_eq!(l[0], TraceFile::header());
        let keys: Vec<(&str, &str)> = l[1..]
            .iter()
            .map(|s| {
                let mut f = s.split(',');
                (f.next().unwrap(), f.next().unwrap())
            })
            .collect();
        assert_eq!(keys, [("1", "0"), ("1", "1"), ("2", "0")]);
        // Every row has as many fields as the header.
        let n = l[0].split(',').count();
        assert!(l.iter().all(|s| s.split(',').count() == n), "{l:?}");
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }

    #[test]
    fn a_restarted_analyzer_appends_after_the_last_whole_row() {
        let path = scratch("append");
        let mut t = TraceFile::create(&path).unwrap();
        t.write_episode(1, &[row(0), row(1)]).unwrap();
        drop(t);
        // The killed analyzer left part of a row of episode 2 behind (longer
        // than the row that follows it).
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("2,0,0.000000000,0,0,0,");
        text.push_str(&"5".repeat(300));
        std::fs::write(&path, &text).unwrap();
        let mut t = TraceFile::append(&path).unwrap();
        t.write_episode(2, &[row(7)]).unwrap();
        let l = lines(&path);
        assert_eq!(l.len(), 4, "{l:?}");
        assert_eq!(l[0], TraceFile::header(), "no second header");
        assert!(l[3].starts_with("2,7,"), "{l:?}");
        let n = l[0].split(',').count();
        assert!(l.iter().all(|s| s.split(',').count() == n), "{l:?}");
        // Appending to nothing starts the file with its header.
        std::fs::remove_file(&path).unwrap();
        TraceFile::append(&path)
            .unwrap()
            .write_episode(3, &[row(0)])
            .unwrap();
        assert_eq!(lines(&path)[0], TraceFile::header());
        assert_eq!(lines(&path).len(), 2);
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }
}
