//! Validation of received messages: nothing non-finite or out of order
//! crosses a component boundary.

use super::{Command, SCHEMA_VERSION, StateSample};

/// Why a received message was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// The sender speaks another schema version.
    #[error("schema version {got} received, this build speaks {expected}")]
    Schema {
        /// Received.
        got: u32,
        /// Ours.
        expected: u32,
    },
    /// A number in the message is NaN or infinite.
    #[error("non-finite value in field {0}")]
    NonFinite(&'static str),
    /// The tick is not the expected one.
    #[error("tick {got} out of order (expected {expected})")]
    OutOfOrder {
        /// Received.
        got: u64,
        /// Expected.
        expected: u64,
    },
    /// The same tick again.
    #[error("duplicate tick {0}")]
    Duplicate(u64),
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|e| e.is_finite())
}

impl<const NX: usize, const NU: usize> StateSample<NX, NU> {
    /// Schema and finiteness checks.
    pub fn check(&self) -> Result<(), WireError> {
        if self.schema != SCHEMA_VERSION {
            return Err(WireError::Schema {
                got: self.schema,
                expected: SCHEMA_VERSION,
            });
        }
        if !self.t.is_finite() {
            return Err(WireError::NonFinite("t"));
        }
        if !finite(&self.x) {
            return Err(WireError::NonFinite("x"));
        }
        Ok(())
    }
}

impl<const NX: usize, const NU: usize> Command<NX, NU> {
    /// Schema and finiteness checks (`e_r` may be NaN in unspecified modes and is not checked).
    pub fn check(&self) -> Result<(), WireError> {
        if self.schema != SCHEMA_VERSION {
            return Err(WireError::Schema {
                got: self.schema,
                expected: SCHEMA_VERSION,
            });
        }
        if !finite(&self.feedback) {
            return Err(WireError::NonFinite("feedback"));
        }
        Ok(())
    }
}

impl<const NX: usize, const NU: usize> StateSample<NX, NU> {
    /// FNV-1a over the bits of every field except the timestamps: equal
    /// digests mean bit-identical plant behaviour (lockstep runs over any
    /// transport must agree).
    pub fn science_digest(&self) -> u64 {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        let mut eat = |v: u64| {
            for b in v.to_le_bytes() {
                h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        eat(self.schema as u64 | (self.flags as u64) << 32);
        eat(self.tick);
        eat(self.t.to_bits());
        self.x.iter().for_each(|v| eat(v.to_bits()));
        eat(self.mode as u64 | (self.macro_index as u64) << 32);
        eat(self.micro_index as u64 | (self.n_events as u64) << 32);
        for e in &self.events {
            eat(e.t.to_bits());
            eat(e.guards as u64 | (e.mode_after as u64) << 32);
        }
        self.u_applied
            .iter()
            .chain(&self.feedback_applied)
            .for_each(|v| eat(v.to_bits()));
        eat(self.command_tick);
        eat(self.min_contact_force.to_bits());
        h
    }
}

/// Received messages refused, by reason (every receiver keeps one).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Rejects {
    /// Another schema version.
    pub schema: u64,
    /// A NaN or infinite number.
    pub non_finite: u64,
    /// The tick already taken (the same message again).
    pub duplicate: u64,
    /// A tick older than the last one taken.
    pub out_of_order: u64,
}

impl Rejects {
    /// Count `e`.
    pub fn count(&mut self, e: &WireError) {
        match e {
            WireError::Schema { .. } => self.schema += 1,
            WireError::NonFinite(_) => self.non_finite += 1,
            WireError::Duplicate(_) => self.duplicate += 1,
            WireError::OutOfOrder { .. } => self.out_of_order += 1,
        }
    }

    /// All refused messages.
    pub fn total(&self) -> u64 {
        self.schema + self.non_finite + self.duplicate + self.out_of_order
    }
}
