//! zenoh as a [`Wire`]: one [`ZenohSession`] per node (peer mode, no router,
//! no multicast scouting, TCP on loopback), the node's messages on the key
//! `refspread/<run>/<to>/<from>`, and every node subscribed to
//! `refspread/<run>/<role>/*` (one inbox).
//!
//! Each node listens on a free loopback port and publishes its locator
//! ([`publish_address`]); the analyzer connects to the plant, the controller
//! to the plant and the analyzer, so every pair that exchanges messages has
//! its own link. A node lacks a peer until its publisher to it is matched by
//! that peer's subscriber.

use super::{Sent, Wait, Wire, destinations, publish_address, read_address};
use crate::error::CliError;
use crate::latency::link::Result;
use refspread::transport::{Role, ZenohConfig, ZenohPublisher, ZenohSession, stop_requested};
use std::path::Path;
use std::time::{Duration, Instant};

/// One node's zenoh session and its publishers.
pub struct ZenohWire {
    session: ZenohSession,
    publishers: Vec<(Role, ZenohPublisher)>,
    /// Destinations whose subscriber has been seen.
    matched: Vec<Role>,
}

/// The zenoh key of messages from `from` to `to` in run `run_id`.
fn key(run_id: &str, to: Role, from: &str) -> String {
    format!("refspread/{run_id}/{}/{from}", to.name())
}

/// A TCP port on loopback that is free now.
fn free_port() -> Result<u16> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| CliError::internal(format!("latency-node: no free loopback port: {e}")))
}

/// The locators `role` connects to, once their nodes have published them.
fn locators_to_connect(role: Role, dir: &Path, timeout: Duration) -> Result<Vec<String>> {
    let peers = match role {
        Role::Plant => vec![],
        Role::Analyzer => vec![Role::Plant],
        Role::Controller => vec![Role::Plant, Role::Analyzer],
    };
    let started = Instant::now();
    let mut out = vec![];
    for p in peers {
        loop {
            if let Some(l) = read_address(dir, p) {
                out.push(l);
                break;
            }
            if stop_requested() || started.elapsed() > timeout {
                return Err(CliError::internal(format!(
                    "latency-node: zenoh: the {p} did not publish its locator within {:.0} s",
                    timeout.as_secs_f64()
                )));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    Ok(out)
}

impl ZenohWire {
    /// Open `role`'s session for run `run_id` (with shared memory if `shm`).
    pub fn open(
        shm: bool,
        role: Role,
        run_id: &str,
        dir: &Path,
        timeout: Duration,
    ) -> Result<ZenohWire> {
        let listen = format!("tcp/127.0.0.1:{}", free_port()?);
        let cfg = ZenohConfig {
            listen: vec![listen.clone()],
            connect: locators_to_connect(role, dir, timeout)?,
            shm,
        };
        let session = ZenohSession::open(&cfg)?;
        session.subscribe(&format!("refspread/{run_id}/{}/*", role.name()))?;
        let publishers = destinations(role)
            .into_iter()
            .map(|to| Ok((to, session.publisher(&key(run_id, to, role.name()))?)))
            .collect::<Result<Vec<_>>>()?;
        publish_address(dir, role, &listen)?;
        Ok(ZenohWire {
            session,
            publishers,
            matched: vec![],
        })
    }
}

impl Wire for ZenohWire {
    fn send(&mut self, to: Role, bytes: &[u8]) -> Result<Sent> {
        let (_, p) = self
            .publishers
            .iter()
            .find(|(r, _)| *r == to)
            .ok_or_else(|| {
                CliError::internal(format!("latency-node: zenoh: no publisher to the {to}"))
            })?;
        // zenoh drops a message that no subscriber takes.
        self.session.put(p, bytes)?;
        Ok(Sent::Delivered)
    }

    fn recv(&mut self, buf: &mut [u8], wait: Wait) -> Result<Option<usize>> {
        let m = match wait {
            Wait::No => self.session.recv(None),
            Wait::For(t) | Wait::Deadline(t) => self.session.recv(Some(t)),
        };
        let Some(m) = m else { return Ok(None) };
        let n = m.len().min(buf.len());
        buf[..n].copy_from_slice(&m[..n]);
        Ok(Some(n))
    }

    fn missing(&mut self) -> Result<Vec<String>> {
        let mut missing = vec![];
        for (to, p) in &self.publishers {
            if self.matched.contains(to) {
                continue;
            }
            if p.matched()? {
                self.matched.push(*to);
            } else {
                missing.push(format!("the {to}'s zenoh subscriber"));
            }
        }
        Ok(missing)
    }

    fn lossy_queue_bytes(&self) -> Option<usize> {
        // Reliable, blocking on congestion, into an unbounded inbox.
        None
    }
}
