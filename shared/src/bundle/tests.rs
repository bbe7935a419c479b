use super::*;
use crate::homogenization::LocalModel;
use crate::reference::SegmentKey;
use crate::scenario::{Case, Scenario};
use crate::sim::Tolerances;
use crate::study::PlankBlockSetup;
use nalgebra::SVector;
use std::sync::OnceLock;

fn setup() -> &'static (PlankBlockSetup, Bundle) {
    static S: OnceLock<(PlankBlockSetup, Bundle)> = OnceLock::new();
    S.get_or_init(|| {
        let s = PlankBlockSetup::new(&Scenario::builtin("thesis").unwrap()).unwrap();
        let t = std::time::Instant::now();
        let b = s.bundle();
        eprintln!("bundle built in {:?}", t.elapsed());
        (s, b)
    })
}

fn loaded() -> LoadedBundle<8, 3> {
    LoadedBundle::from_bundle(&setup().1).unwrap()
}

#[test]
fn tick_tables_are_the_reference_at_tick_times() {
    let (s, _) = setup();
    let b = loaded();
    assert_eq!(b.ticks(), 3000);
    for key in s.reference.keys() {
        let seg = b.segment(key).unwrap();
        for k in [0u64, 1, 999, 1000, 1001, 2999, 3000] {
            let t = b.tick_time(k);
            let same = b
                .alpha(seg, k)
                .iter()
                .zip(s.reference.state(key, t).iter())
                .all(|(p, q)| p.to_bits() == q.to_bits());
            assert!(same, "{key:?} tick {k}");
            assert_eq!(b.mu(seg, k), s.reference.input(key, t));
        }
    }
    let free = b
        .segment(SegmentKey {
            macro_index: 0,
            mode: crate::hybrid::Mode::FREE,
        })
        .unwrap();
    assert!(b.gain(free, 10).is_some());
    let inter = b
        .segment(SegmentKey {
            macro_index: 1,
            mode: crate::hybrid::Mode(1),
        })
        .unwrap();
    assert!(
        b.gain(inter, 10).is_none(),
        "no feedback in unspecified modes"
    );
}

#[test]
fn dense_feedforward_matches_the_reference_between_ticks() {
    // The free-motion feedforward (used by modes 00, 01, 10) is cubic in t,
    // so cubic Hermite reproduces it to rounding everywhere. The contact
    // feedforward is checked where it is used, from 0.2 s before tau on:
    // extended further back the contact segment reaches x_l = 0 (at about
    // t = 0.37 s), where the feedforward with tau_rot = 0 is singular (the
    // determinant of (F.21) is x_l), as it must be.
    let (s, _) = setup();
    let b = loaded();
    for key in s.reference.keys() {
        let seg = b.segment(key).unwrap();
        let contact = key.mode == crate::hybrid::Mode(3);
        let (from, tol) = if contact { (0.8, 1e-9) } else { (0.0, 1e-10) };
        let mut worst: f64 = 0.0;
        let mut t = from + 0.00003;
        while t < 3.0 {
            worst = worst.max((b.feedforward(seg, t) - s.reference.input(key, t)).amax());
            t += 0.0001;
        }
        assert!(
            worst < tol,
            "{key:?}: feedforward interpolation error {worst:e} N"
        );
    }
}

#[test]
fn per_tick_transitions_reproduce_the_continuous_local_model() {
    let (s, _) = setup();
    let b = loaded();
    for case in [Case::Case1, Case::Case2] {
        let z0 = SVector::<f64, 8>::from(case.direction());
        let lm = LocalModel {
            model: &s.model,
            reference: &s.reference,
            gains: std::slice::from_ref(&s.jump_gains),
            feedback: None,
        };
        let traj = lm
            .simulate(
                &z0,
                Tolerances {
                    rtol: 1e-12,
                    atol: 1e-12,
                },
            )
            .unwrap();
        let mut z = z0;
        for k in 0..b.ticks() as u64 {
            let tick = b.local_tick(k);
            z = tick.a.phi * z;
            if let Some(e) = tick.event {
                z = b.jump_gains(e).jump(&z).0;
            }
            z = tick.b.phi * z;
            let t = b.tick_time(k + 1);
            let want = traj.z(t);
            assert!(
                (z - want).norm() <= 1e-7 * (1.0 + want.norm()),
                "{case} at t = {t}: {} vs {}",
                z.norm(),
                want.norm()
            );
        }
    }
}

/// The test Bundle written to a file of its own, removed with its
/// directory when dropped (also when the test fails).
struct Written {
    dir: std::path::PathBuf,
    path: std::path::PathBuf,
}

impl Written {
    fn new(tag: &str) -> Self {
        let bundle = &setup().1;
        let dir =
            std::env::temp_dir().join(format!("refspread-bundle-{tag}-{}", std::process::id()));
        let path = dir.join(bundle_file_name(bundle.scenario_hash));
        bundle.write(&path).unwrap();
        Self { dir, path }
    }
}

impl Drop for Written {
    fn drop(&mut self) {
        std::fs::remove_dir_all(&self.dir).ok();
    }
}

#[test]
fn a_bundle_survives_the_file_round_trip() {
    let (_, bundle) = setup();
    let file = Written::new("trip");
    let a = LoadedBundle::<8, 3>::open(&file.path).unwrap();
    let b = loaded();
    assert_eq!(a.content_hash(), b.content_hash());
    assert_eq!(a.alpha(2, 1234), b.alpha(2, 1234));
    assert_eq!(a.local_tick(1000), b.local_tick(1000));
    a.check_scenario(bundle.scenario_hash).unwrap();
    let err = a
        .check_scenario(bundle.scenario_hash ^ 1)
        .unwrap_err()
        .to_string();
    assert!(err.contains("built for scenario hash"), "{err}");
}

/// Resident KiB of this process's mapping of the Bundle opened from `path`
/// (`/proc/self/smaps`; the mapping is of its sealed copy).
fn mapped_rss_kib(path: &std::path::Path) -> u64 {
    let smaps = std::fs::read_to_string("/proc/self/smaps").unwrap();
    let name = format!(
        "/memfd:{} (deleted)",
        super::sealed::memfd_name(path.to_str().unwrap())
            .to_str()
            .unwrap()
    );
    let mut lines = smaps.lines().skip_while(|l| !l.ends_with(&name));
    lines.next().expect("the Bundle is mapped");
    lines
        .find_map(|l| l.strip_prefix("Rss:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap()
}

#[test]
fn a_mapped_bundle_holds_only_the_pages_read_since_the_last_release() {
    let file = Written::new("rss");
    let path = &file.path;
    let file_kib = std::fs::metadata(path).unwrap().len() / 1024;
    let b = LoadedBundle::<8, 3>::open(path).unwrap();
    // Validation read every byte, but keeps none of the tables resident.
    let after_open = mapped_rss_kib(path);
    assert!(
        after_open < file_kib / 8,
        "{after_open} of {file_kib} KiB after open"
    );
    let mut sum = 0.0;
    for k in 0..b.ticks() as u64 {
        sum += b.local_tick(k).a.phi[(0, 0)] + b.alpha(0, k)[0] + b.mu(0, k)[0];
    }
    assert!(sum.is_finite());
    let walked = mapped_rss_kib(path);
    assert!(
        walked > file_kib / 2,
        "{walked} of {file_kib} KiB after reading the tables"
    );
    b.release_pages();
    let released = mapped_rss_kib(path);
    assert!(released < 64, "{released} KiB resident after release_pages");
    // The released pages read back the same bytes.
    assert_eq!(b.local_tick(1000), loaded().local_tick(1000));
}

#[test]
fn a_bundle_file_overwritten_or_truncated_in_place_changes_nothing_it_opened() {
    use std::io::Write;
    let file = Written::new("cp-over");
    let path = &file.path;
    let len = std::fs::metadata(path).unwrap().len();
    let b = LoadedBundle::<8, 3>::open(path).unwrap();
    let walk = |b: &LoadedBundle<8, 3>| {
        (0..b.ticks() as u64)
            .map(|k| (b.alpha(0, k), b.mu(0, k), b.local_tick(k)))
            .collect::<Vec<_>>()
    };
    let before = walk(&b);
    b.release_pages();
    // `cp other.rkyv bundle.rkyv` writes in place: truncate, then new bytes.
    let mut w = std::fs::OpenOptions::new().write(true).open(path).unwrap();
    w.write_all(&vec![0xA5; len as usize]).unwrap();
    w.sync_all().unwrap();
    assert_eq!(walk(&b), before, "an in-place overwrite reached the reader");
    b.release_pages();
    w.set_len(0).unwrap();
    assert_eq!(walk(&b), before, "a truncation reached the reader");
    assert_eq!(b.local_tick(1000), loaded().local_tick(1000));
}

#[test]
fn a_corrupted_or_truncated_bundle_file_is_refused() {
    let file = Written::new("bad");
    let path = &file.path;
    let bytes = std::fs::read(path).unwrap();
    let mut one = bytes.clone();
    one[bytes.len() / 3] ^= 0x10;
    std::fs::write(path, &one).unwrap();
    let e = LoadedBundle::<8, 3>::open(path).err().expect("refused");
    assert!(e.to_string().contains("checksum mismatch"), "{e}");
    std::fs::write(path, &bytes[..bytes.len() - 5]).unwrap();
    let e = LoadedBundle::<8, 3>::open(path).err().expect("refused");
    assert!(e.to_string().contains("no checksum trailer"), "{e}");
    std::fs::write(path, &bytes[..7]).unwrap();
    let e = LoadedBundle::<8, 3>::open(path).err().expect("refused");
    assert!(e.to_string().contains("too short"), "{e}");
}

#[test]
fn the_archive_fits_its_size_hint() {
    // to_bytes reserves the hint: a larger archive would be copied as it grows.
    let (_, bundle) = setup();
    assert!(bundle.to_bytes().len() <= bundle.size_hint() + TRAILER_LEN);
}

#[test]
fn truncated_or_corrupted_bytes_are_refused() {
    let bytes = setup().1.to_bytes();
    for cut in [0, 16, bytes.len() / 2, bytes.len() - 1] {
        let e = LoadedBundle::<8, 3>::from_bytes(&bytes[..cut], "cut")
            .err()
            .expect("refused");
        assert!(e.to_string().contains("bundle cut"), "{e}");
    }
    let mut bad = bytes.to_vec();
    let n = bad.len();
    for b in &mut bad[n - 64..] {
        *b ^= 0x5a;
    }
    assert!(LoadedBundle::<8, 3>::from_bytes(&bad, "flipped").is_err());
    // One bit of one number in the middle: rkyv's validation alone would
    // accept it; the checksum trailer does not.
    let mut one = bytes.to_vec();
    one[n / 2] ^= 0x01;
    let e = LoadedBundle::<8, 3>::from_bytes(&one, "bit")
        .err()
        .expect("refused");
    assert!(e.to_string().contains("checksum mismatch"), "{e}");
    // The archive without its trailer (an older build's file).
    let e = LoadedBundle::<8, 3>::from_bytes(&bytes[..n - 16], "old")
        .err()
        .expect("refused");
    assert!(e.to_string().contains("no checksum trailer"), "{e}");
    assert!(matches!(
        LoadedBundle::<6, 3>::from_bytes(&bytes, "dims"),
        Err(BundleError::Dimensions { .. })
    ));
}

mod robustness {
    use super::*;
    use proptest::prelude::*;

    fn small() -> &'static Vec<u8> {
        static B: OnceLock<Vec<u8>> = OnceLock::new();
        B.get_or_init(|| {
            let mut sc = Scenario::builtin("thesis").unwrap();
            sc.control.rate_hz = 20.0;
            PlankBlockSetup::new(&sc)
                .unwrap()
                .bundle()
                .to_bytes()
                .to_vec()
        })
    }

    fn with_trailer(mut bytes: Vec<u8>) -> Vec<u8> {
        let h = crate::bundle::content_hash(&bytes);
        bytes.extend_from_slice(&crate::bundle::TRAILER_MAGIC);
        bytes.extend_from_slice(&h.to_le_bytes());
        bytes
    }

    fn exercise(b: &LoadedBundle<8, 3>) {
        // Everything a component reads must work on an accepted Bundle.
        for k in 0..b.ticks() as u64 {
            let t = b.local_tick(k);
            if let Some(e) = t.event {
                let _ = b.jump_gains(e).jump(&SVector::from_element(0.1));
            }
            for seg in 0..4 {
                let _ = (
                    b.alpha(seg, k),
                    b.mu(seg, k),
                    b.gain(seg, k),
                    b.feedforward(seg, b.tick_time(k) + 1e-3),
                );
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
            let _ = LoadedBundle::<8, 3>::from_bytes(&bytes, "random");
        }

        #[test]
        fn arbitrary_archives_with_a_valid_trailer_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
            let _ = LoadedBundle::<8, 3>::from_bytes(&with_trailer(bytes), "random");
        }

        #[test]
        fn corrupted_archives_with_a_recomputed_trailer_are_refused_or_usable(flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8)) {
            // What rkyv's and the semantic validation must catch on their own
            // (a file corrupted before its checksum was written).
            let mut bytes = small().clone();
            bytes.truncate(bytes.len() - crate::bundle::TRAILER_LEN);
            for (i, v) in &flips {
                let i = i.index(bytes.len());
                bytes[i] ^= v | 1;
            }
            if let Ok(b) = LoadedBundle::<8, 3>::from_bytes(&with_trailer(bytes), "flipped") {
                exercise(&b);
            }
        }

        #[test]
        fn corrupted_bundles_are_refused_or_usable(flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8), cut in any::<prop::sample::Index>(), truncate in any::<bool>()) {
            let mut bytes = small().clone();
            for (i, v) in &flips {
                let i = i.index(bytes.len());
                bytes[i] ^= v | 1;
            }
            if truncate {
                bytes.truncate(cut.index(bytes.len()));
            }
            if let Ok(b) = LoadedBundle::<8, 3>::from_bytes(&bytes, "flipped") {
                exercise(&b);
            }
        }
    }
}
