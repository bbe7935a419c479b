//! Streaming the plant's trace while it grows: the soak never holds rows,
//! only counters and one round-trip histogram per time bucket (a 1 h run at
//! 1 kHz is 3.6M rows).
//!
//! The round trip of tick k is `command_received_ns` of row k+1 (the command
//! that produced sample k+1) minus `sent_ns` of row k, unless row k+1 is
//! flagged `MISSED` (no command: nothing to measure, counted as missed). In
//! realtime it is recorded coordinated-omission corrected at the control
//! period, as the plant's own histogram is. `LATE`/`MISSED` flags are read
//! from the row that carries them (the sample after the late command).

use hdrhistogram::Histogram;
use refspread::wire::flags;
use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;

/// Round-trip histogram of the whole run (3 significant digits, 1 ns .. 100 s).
fn total_hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid histogram bounds")
}

/// Per-bucket histogram (2 significant digits, 1 ns .. 100 s: ~30 KiB each).
fn bucket_hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 2).expect("valid histogram bounds")
}

/// One time bucket (a minute by default) of the run.
pub struct Bucket {
    /// Samples published in the bucket.
    pub ticks: u64,
    /// Late commands (flag on samples published in the bucket).
    pub late: u64,
    /// Missed commands.
    pub missed: u64,
    /// Round trips of the ticks published in the bucket [ns].
    pub round_trip: Histogram<u64>,
}

#[derive(Clone, Copy)]
struct Cols {
    episode: usize,
    tick: usize,
    flags: usize,
    sent: usize,
    received: usize,
    max: usize,
}

impl Cols {
    fn of(header: &str) -> Option<Cols> {
        let names: Vec<&str> = header.trim().split(',').collect();
        let at = |n: &str| names.iter().position(|c| *c == n);
        let c = Cols {
            episode: at("episode")?,
            tick: at("tick")?,
            flags: at("flags")?,
            sent: at("sent_ns")?,
            received: at("command_received_ns")?,
            max: 0,
        };
        Some(Cols {
            max: [c.episode, c.tick, c.flags, c.sent, c.received]
                .into_iter()
                .max()
                .unwrap_or(0),
            ..c
        })
    }
}

#[derive(Clone, Copy)]
struct Row {
    episode: u32,
    tick: u64,
    flags: u32,
    sent: u64,
    received: u64,
}

/// Counters over the plant's trace, updated as it grows.
pub struct TraceTail {
    path: PathBuf,
    pos: u64,
    partial: Vec<u8>,
    cols: Option<Cols>,
    /// Samples `0..=ticks_per_episode` make an episode.
    pub ticks_per_episode: u64,
    period_ns: u64,
    realtime: bool,
    bucket_ns: u64,
    /// First sample's publication time [CLOCK_MONOTONIC ns].
    pub t0_ns: Option<u64>,
    /// Last sample's publication time.
    pub last_ns: u64,
    /// Time buckets from `t0_ns`.
    pub buckets: Vec<Bucket>,
    /// Round trip over the whole run [ns].
    pub round_trip: Histogram<u64>,
    /// Rows read.
    pub rows: u64,
    /// Commands flagged late.
    pub late: u64,
    /// Ticks flagged missed.
    pub missed: u64,
    /// Ticks flagged fallback (feedforward only).
    pub fallback: u64,
    /// Ticks missing from the trace (gaps inside an episode, or an episode cut short before its
    /// last tick while a later one started).
    pub lost: u64,
    /// Rows whose tick was already seen in its episode, or came out of order.
    pub duplicates: u64,
    /// Rows that could not be parsed.
    pub malformed: u64,
    /// Episodes seen to their last tick.
    pub episodes_complete: u32,
    /// Highest episode number seen.
    pub episodes_seen: u32,
    prev: Option<Row>,
    next_tick: u64,
}

impl TraceTail {
    /// Follow `path` (it may not exist yet).
    pub fn new(
        path: PathBuf,
        ticks_per_episode: u64,
        period_ns: u64,
        realtime: bool,
        bucket_ns: u64,
    ) -> Self {
        Self {
            path,
            pos: 0,
            partial: vec![],
            cols: None,
            ticks_per_episode,
            period_ns,
            realtime,
            bucket_ns: bucket_ns.max(1),
            t0_ns: None,
            last_ns: 0,
            buckets: vec![],
            round_trip: total_hist(),
            rows: 0,
            late: 0,
            missed: 0,
            fallback: 0,
            lost: 0,
            duplicates: 0,
            malformed: 0,
            episodes_complete: 0,
            episodes_seen: 0,
            prev: None,
            next_tick: 0,
        }
    }

    /// Read what was appended since the last call (complete lines only).
    pub fn poll(&mut self) -> std::io::Result<()> {
        let mut f = match std::fs::File::open(&self.path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(e),
        };
        let len = f.metadata()?.len();
        if len < self.pos {
            // Rewritten from scratch (should not happen): start over.
            *self = Self::new(
                self.path.clone(),
                self.ticks_per_episode,
                self.period_ns,
                self.realtime,
                self.bucket_ns,
            );
        }
        f.seek(SeekFrom::Start(self.pos))?;
        let mut buf = Vec::with_capacity((len - self.pos.min(len)) as usize);
        f.read_to_end(&mut buf)?;
        self.pos += buf.len() as u64;
        let mut data = std::mem::take(&mut self.partial);
        data.extend_from_slice(&buf);
        let mut start = 0;
        while let Some(nl) = data[start..].iter().position(|&b| b == b'\n') {
            let line = String::from_utf8_lossy(&data[start..start + nl]).into_owned();
            start += nl + 1;
            self.line(&line);
        }
        self.partial = data[start..].to_vec();
        Ok(())
    }

    fn line(&mut self, line: &str) {
        let Some(c) = self.cols else {
            self.cols = Cols::of(line);
            if self.cols.is_none() {
                self.malformed += 1;
            }
            return;
        };
        let f: Vec<&str> = line.split(',').collect();
        if f.len() <= c.max {
            self.malformed += 1;
            return;
        }
        let row = (|| {
            Some(Row {
                episode: f[c.episode].parse().ok()?,
                tick: f[c.tick].parse().ok()?,
                flags: f[c.flags].parse().ok()?,
                sent: f[c.sent].parse().ok()?,
                received: f[c.received].parse().ok()?,
            })
        })();
        match row {
            Some(r) => self.row(r),
            None => self.malformed += 1,
        }
    }

    fn bucket(&mut self, sent: u64) -> &mut Bucket {
        let t0 = *self.t0_ns.get_or_insert(sent);
        let i = (sent.saturating_sub(t0) / self.bucket_ns) as usize;
        while self.buckets.len() <= i {
            self.buckets.push(Bucket {
                ticks: 0,
                late: 0,
                missed: 0,
                round_trip: bucket_hist(),
            });
        }
        &mut self.buckets[i]
    }

    fn row(&mut self, r: Row) {
        self.rows += 1;
        self.last_ns = self.last_ns.max(r.sent);
        let last_tick = self.ticks_per_episode;
        // Episode bookkeeping and lost ticks.
        let prev_episode = self.prev.map_or(0, |p| p.episode);
        if r.episode != prev_episode {
            if r.episode < prev_episode {
                self.duplicates += 1;
                return;
            }
            if let Some(p) = self.prev
                && p.flags & flags::DOMAIN_EXIT == 0
            {
                // The previous episode ended before its last tick.
                self.lost += (last_tick + 1).saturating_sub(self.next_tick);
            }
            // Whole episodes skipped.
            self.lost += u64::from(r.episode - prev_episode - 1) * (last_tick + 1);
            self.next_tick = 0;
            self.episodes_seen = r.episode;
        }
        if r.tick != self.next_tick {
            if r.tick < self.next_tick {
                self.duplicates += 1;
                return;
            }
            self.lost += r.tick - self.next_tick;
        }
        self.next_tick = r.tick + 1;
        let (late, missed) = (r.flags & flags::LATE != 0, r.flags & flags::MISSED != 0);
        self.late += u64::from(late);
        self.missed += u64::from(missed);
        self.fallback += u64::from(r.flags & flags::FALLBACK != 0);
        if r.tick == last_tick {
            self.episodes_complete += 1;
        }
        // The round trip of the previous tick of this episode.
        let rt = self.prev.and_then(|p| {
            (p.episode == r.episode && p.tick + 1 == r.tick && !missed && r.received > p.sent)
                .then(|| (p.sent, r.received - p.sent))
        });
        let (period, realtime) = (self.period_ns, self.realtime);
        if let Some((sent, rt)) = rt {
            let b = self.bucket(sent);
            if realtime {
                b.round_trip.record_correct(rt, period).ok();
            } else {
                b.round_trip.record(rt).ok();
            }
            if realtime {
                self.round_trip.record_correct(rt, period).ok();
            } else {
                self.round_trip.record(rt).ok();
            }
        }
        let b = self.bucket(r.sent);
        b.ticks += 1;
        b.late += u64::from(late);
        b.missed += u64::from(missed);
        self.prev = Some(r);
    }

    /// The p99 round trip so far [us].
    pub fn p99_us(&self) -> f64 {
        self.round_trip.value_at_quantile(0.99) as f64 / 1e3
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> &'static str {
        "episode,tick,t,flags,mode,macro_index,micro_index,n_events,command_tick,digest,sent_ns,command_received_ns,x"
    }

    fn line(ep: u32, tick: u64, fl: u32, sent: u64, recv: u64) -> String {
        format!("{ep},{tick},0,{fl},0,0,0,0,0,0,{sent},{recv},0")
    }

    #[test]
    fn counts_lost_duplicate_late_missed_and_round_trips() {
        let dir = std::env::temp_dir().join(format!("soak-tail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.csv");
        let ms = 1_000_000;
        let mut text = format!("{}\n", header());
        // Episode 1: ticks 0..=3 complete; tick 2's command late, tick 3 missed.
        text += &format!("{}\n", line(1, 0, 0, 0, 0));
        text += &format!("{}\n", line(1, 1, 0, ms, 10_000));
        text += &format!("{}\n", line(1, 2, flags::LATE, 2 * ms, ms + 300_000));
        text += &format!("{}\n", line(1, 3, flags::MISSED | flags::FINAL, 3 * ms, 0));
        // Episode 2: tick 1 lost, tick 2 duplicated, ends at 2 (cut: 3 lost when ep 3 starts).
        text += &format!("{}\n", line(2, 0, 0, 4 * ms, 0));
        text += &format!("{}\n", line(2, 2, 0, 6 * ms, 0));
        text += &format!("{}\n", line(2, 2, 0, 6 * ms, 0));
        text += &format!("{}\n", line(3, 0, 0, 7 * ms, 0));
        // Half a line: not read yet.
        text += "3,1,0,0";
        std::fs::write(&path, &text).unwrap();
        let mut t = TraceTail::new(path.clone(), 3, ms, true, 2 * ms);
        t.poll().unwrap();
        assert_eq!(t.rows, 8, "the duplicate is read too");
        assert_eq!((t.late, t.missed), (1, 1));
        assert_eq!(t.lost, 2, "tick 1 and tick 3 of episode 2");
        assert_eq!(t.duplicates, 1);
        assert_eq!(t.episodes_complete, 1);
        assert_eq!(t.episodes_seen, 3);
        // Round trips of ticks 0 (10 us) and 1 (300 us), not of the missed tick 2.
        assert_eq!(t.round_trip.len(), 2);
        assert_eq!(t.buckets.len(), 4);
        assert_eq!(t.buckets[0].ticks, 2);
        std::fs::write(&path, text + ",0,0,0,0,0,0,8000000,7010000,0\n").unwrap();
        t.poll().unwrap();
        assert_eq!(t.rows, 9);
        assert_eq!(t.malformed, 0);
        assert_eq!(t.round_trip.len(), 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
