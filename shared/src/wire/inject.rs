//! **Test-only** fault injection on the wire: the end-to-end tests in
//! `tests/pipeline_bad_input.rs` use it to put malformed messages next to the
//! real ones and check that every receiver refuses and counts them and that
//! none reaches the actuator command `u`.
//!
//! Read once from the environment (inherited by the children of
//! `refspread run`):
//! * `REFSPREAD_TEST_INJECT_SAMPLES` (read by the plant process): after the
//!   real sample of tick k of episode 1 it also publishes a bad one;
//! * `REFSPREAD_TEST_INJECT_COMMANDS` (read by the controller process):
//!   before the real command for tick k of episode 1 it publishes a bad one.
//!
//! Value: a comma-separated list of `KIND@TICK` with `KIND` one of `nan`
//! (a non-finite number), `schema` (another [`super::SCHEMA_VERSION`]),
//! `dup` (the previous message again: a duplicate tick), `ooo` (a message
//! three ticks older than the last one: a tick out of order). Unset (the
//! normal case) means nothing is injected; a malformed value is an error at
//! start-up. Nothing else in the pipeline reads these variables.

/// What to inject.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inject {
    /// A NaN in the payload's numbers.
    NonFinite,
    /// Another schema version.
    Schema,
    /// The previous message again (same tick).
    Duplicate,
    /// A message for a tick older than the last one.
    OutOfOrder,
}

/// The injection plan: (tick, kind), sorted by tick.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct InjectPlan(Vec<(u64, Inject)>);

impl InjectPlan {
    /// Parse `KIND@TICK,...`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut v = vec![];
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (kind, tick) = item
                .split_once('@')
                .ok_or_else(|| format!("{item:?}: expected KIND@TICK"))?;
            let kind = match kind {
                "nan" => Inject::NonFinite,
                "schema" => Inject::Schema,
                "dup" => Inject::Duplicate,
                "ooo" => Inject::OutOfOrder,
                _ => return Err(format!("{item:?}: KIND is one of nan, schema, dup, ooo")),
            };
            let tick: u64 = tick
                .parse()
                .map_err(|_| format!("{item:?}: TICK is not a tick number"))?;
            if tick < 4 {
                return Err(format!("{item:?}: TICK must be at least 4"));
            }
            v.push((tick, kind));
        }
        v.sort_by_key(|e| e.0);
        Ok(Self(v))
    }

    /// From the environment variable `var` (unset: empty plan).
    pub fn from_env(var: &str) -> Result<Self, String> {
        match std::env::var(var) {
            Ok(text) => Self::parse(&text).map_err(|e| format!("{var}: {e}")),
            Err(_) => Ok(Self::default()),
        }
    }

    /// What to inject at `tick` (episode 1 only).
    pub fn at(&self, episode: u32, tick: u64) -> impl Iterator<Item = Inject> + '_ {
        self.0
            .iter()
            .filter(move |(t, _)| episode <= 1 && *t == tick)
            .map(|(_, k)| *k)
    }

    /// Nothing to inject.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_parse_and_refuse_nonsense() {
        let p = InjectPlan::parse("dup@20, nan@10,ooo@30,schema@40").unwrap();
        assert_eq!(p.at(1, 10).collect::<Vec<_>>(), vec![Inject::NonFinite]);
        assert_eq!(p.at(2, 10).count(), 0);
        assert!(InjectPlan::parse("boom@3").is_err());
        assert!(InjectPlan::parse("nan@x").is_err());
        assert!(InjectPlan::parse("nan@2").is_err());
        assert!(InjectPlan::parse("").unwrap().is_empty());
    }
}
