//! Modes in the base-2 numbering convention of Section 4.1.1.
//!
//! Bit `i` of a [`Mode`] is set when contact `i + 1` is closed; written as a
//! string the rightmost character is contact 1, so for the plank-block `"01"`
//! is "left corner closed" (5.13) and `"10"` is "right corner closed".

use std::fmt;

/// A mode: the set of closed contacts (active guards), as a bitmask.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, PartialOrd, Ord)]
pub struct Mode(pub u32);

impl Mode {
    /// Free motion: no contact closed (`00`).
    pub const FREE: Mode = Mode(0);

    /// All `c` guards active (`11...1`): the nominal event is completed.
    pub fn full(c: usize) -> Mode {
        assert!(c <= 32, "at most 32 guards");
        Mode(if c == 32 { u32::MAX } else { (1u32 << c) - 1 })
    }

    /// The constraint indicator `s` of guard `i` (4.14): a mode with only bit `i` set.
    pub fn guard(i: usize) -> Mode {
        Mode(1 << i)
    }

    /// True when contact `i` (0-based) is closed.
    pub fn is_closed(self, i: usize) -> bool {
        self.0 & (1 << i) != 0
    }

    /// `sigma + s` (4.13): this mode with the guards of `other` also active.
    pub fn union(self, other: Mode) -> Mode {
        Mode(self.0 | other.0)
    }

    /// `num1(sigma)`: the number of active guards.
    pub fn count(self) -> u32 {
        self.0.count_ones()
    }

    /// True when every guard of `self` is also active in `other`.
    pub fn is_subset_of(self, other: Mode) -> bool {
        self.0 & !other.0 == 0
    }

    /// The open guards of this mode among `c`, in index order (the elements of
    /// the total guard vector `Gamma^k` (4.15)).
    pub fn open_guards(self, c: usize) -> impl Iterator<Item = usize> {
        (0..c).filter(move |&i| !self.is_closed(i))
    }

    /// Every mode `m` with `self ⊆ m ⊆ upper`, in increasing bitmask order:
    /// the Boolean lattice of one nominal event from its ante-event mode
    /// `self` to its completed mode `upper` (Section 4.1.1). It has
    /// `2^c` modes for an event closing `c` guards, whatever the system's
    /// number of guards (up to 32), so nothing enumerates all `2^NC` masks.
    /// Empty when `self` is not a subset of `upper`.
    pub fn lattice(self, upper: Mode) -> impl Iterator<Item = Mode> {
        let free = upper.0 & !self.0;
        // Submasks of `free` in increasing order: the next one is
        // ((s | !free) + 1) & free; the walk ends after `free` itself.
        let mut next = self.is_subset_of(upper).then_some(0u32);
        std::iter::from_fn(move || {
            let s = next?;
            next = (s != free).then(|| (s | !free).wrapping_add(1) & free);
            Some(Mode(self.0 | s))
        })
    }

    /// The modes reachable by closing exactly one more guard (Assumption 4.1).
    pub fn successors(self, c: usize) -> impl Iterator<Item = Mode> {
        self.open_guards(c).map(move |i| self.union(Mode::guard(i)))
    }

    /// The thesis's label, e.g. `"01"`, with `c` characters.
    pub fn label(self, c: usize) -> String {
        (0..c)
            .rev()
            .map(|i| if self.is_closed(i) { '1' } else { '0' })
            .collect()
    }

    /// Parse a label such as `"10"`; the length gives the number of guards.
    pub fn parse(label: &str) -> Option<Mode> {
        if label.is_empty() || label.len() > 32 {
            return None;
        }
        label
            .chars()
            .try_fold(0u32, |acc, ch| match ch {
                '0' => Some(acc << 1),
                '1' => Some((acc << 1) | 1),
                _ => None,
            })
            .map(Mode)
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:b}", self.0)
    }
}

/// A full mode sequence `sigma_c <- ... <- sigma_1 <- sigma_0` of one nominal
/// event, stored from `sigma_0` to `sigma_c` (each step closes one guard).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ModeSequence(pub Vec<Mode>);

impl ModeSequence {
    /// The guard closed at step `k` (from `sigma_{k-1}` to `sigma_k`), `k >= 1`.
    pub fn guard_at(&self, k: usize) -> usize {
        (self.0[k].0 & !self.0[k - 1].0).trailing_zeros() as usize
    }

    /// Labels from first to last, e.g. `["00", "01", "11"]`.
    pub fn labels(&self, c: usize) -> Vec<String> {
        self.0.iter().map(|m| m.label(c)).collect()
    }

    /// The thesis's notation `11<-01<-00`.
    pub fn notation(&self, c: usize) -> String {
        self.0
            .iter()
            .rev()
            .map(|m| m.label(c))
            .collect::<Vec<_>>()
            .join("<-")
    }
}

/// Every admissible mode sequence from `00..0` to `11..1` through the Boolean
/// lattice, closing one guard at a time (Assumption 4.1): `c!` sequences, in
/// lexicographic order of the guards closed.
pub fn mode_sequences(c: usize) -> Vec<ModeSequence> {
    fn extend(c: usize, prefix: &mut Vec<Mode>, out: &mut Vec<ModeSequence>) {
        let last = *prefix.last().expect("prefix starts with sigma_0");
        if last == Mode::full(c) {
            out.push(ModeSequence(prefix.clone()));
            return;
        }
        for next in last.successors(c) {
            prefix.push(next);
            extend(c, prefix, out);
            prefix.pop();
        }
    }
    let mut out = Vec::new();
    extend(c, &mut vec![Mode::FREE], &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_follow_the_thesis_convention() {
        assert_eq!(Mode::guard(0).label(2), "01");
        assert_eq!(Mode::guard(1).label(2), "10");
        assert_eq!(Mode::full(2).label(2), "11");
        assert_eq!(Mode::parse("10"), Some(Mode::guard(1)));
        assert_eq!(Mode::parse("1x"), None);
        assert_eq!(Mode(0b0110).label(4), "0110");
    }

    #[test]
    fn successors_close_exactly_one_more_guard() {
        // Example 4.2: sigma_1 = 0011 may go to 1011 or 0111 (one guard at a time).
        let s: Vec<_> = Mode(0b0011).successors(4).collect();
        assert_eq!(s, vec![Mode(0b0111), Mode(0b1011)]);
        assert_eq!(Mode::full(3).successors(3).count(), 0);
    }

    #[test]
    fn the_lattice_of_an_event_lists_the_modes_between_its_ends() {
        let all: Vec<_> = Mode::FREE.lattice(Mode::full(3)).collect();
        assert_eq!(all, (0..8).map(Mode).collect::<Vec<_>>());
        let some: Vec<_> = Mode(0b0001).lattice(Mode(0b1011)).collect();
        assert_eq!(
            some,
            vec![Mode(0b0001), Mode(0b0011), Mode(0b1001), Mode(0b1011)]
        );
        assert_eq!(Mode(0b10).lattice(Mode(0b01)).count(), 0);
        assert_eq!(Mode(5).lattice(Mode(5)).collect::<Vec<_>>(), vec![Mode(5)]);
        // 32 guards: the two ends of a two-guard event among them, no overflow.
        let top = Mode(1 << 31);
        let wide: Vec<_> = Mode::FREE.lattice(top.union(Mode::guard(0))).collect();
        assert_eq!(wide, vec![Mode(0), Mode(1), top, Mode(top.0 | 1)]);
        assert_eq!(Mode::full(32).lattice(Mode::full(32)).count(), 1);
    }

    #[test]
    fn there_are_c_factorial_sequences() {
        for (c, n) in [(1, 1), (2, 2), (3, 6), (4, 24)] {
            let seqs = mode_sequences(c);
            assert_eq!(seqs.len(), n);
            for s in &seqs {
                assert_eq!(s.0.len(), c + 1);
                assert!(
                    s.0.windows(2)
                        .all(|w| w[0].is_subset_of(w[1]) && w[1].count() == w[0].count() + 1)
                );
            }
        }
        let two = mode_sequences(2);
        assert_eq!(two[0].notation(2), "11<-01<-00");
        assert_eq!(two[1].notation(2), "11<-10<-00");
        assert_eq!(two[1].guard_at(1), 1);
    }
}
