//! zenoh for the pipeline's messages, where iceoryx2 cannot go (another
//! host) and as a peer in `refspread latency`.
//!
//! One [`ZenohSession`] per process: peer mode, no router, multicast
//! scouting off (peers find each other only through the locators given:
//! nothing leaves the hosts named), the listen and connect locators of
//! [`ZenohConfig`]. Every key the process subscribes to delivers into one
//! inbox, which the process waits on with a timeout ([`ZenohSession::recv`]),
//! as it waits on an iceoryx2 event. Publishers ([`ZenohPublisher`]) are
//! reliable and block on congestion instead of dropping (lockstep loses
//! nothing), and send at once instead of batching (`express`: latency over
//! throughput); with [`ZenohConfig::shm`] each message is written into a
//! buffer of zenoh's shared memory, which a subscriber on the same host
//! maps instead of copying.
//!
//! Messages are the `#[repr(C)]` payloads of [`crate::wire`] as bytes, the
//! same bytes iceoryx2 moves.

use super::{Result, TransportError};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::Duration;
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::shm::{BlockOn, GarbageCollect, ShmProvider, ShmProviderBuilder};

/// How a process joins the zenoh network.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ZenohConfig {
    /// Locators to listen on, e.g. `tcp/0.0.0.0:7447`.
    pub listen: Vec<String>,
    /// Locators of peers to connect to, e.g. `tcp/HOST:7447`.
    pub connect: Vec<String>,
    /// Put every message into zenoh's shared memory (same-host peers map it).
    pub shm: bool,
}

/// Bytes of zenoh shared memory a process allocates its messages from.
const SHM_POOL_BYTES: usize = 4 << 20;

fn zenoh_error(what: &str) -> impl FnOnce(zenoh::Error) -> TransportError + '_ {
    move |e| TransportError::Other(format!("zenoh: {what}: {e}"))
}

fn json_list(v: &[String]) -> String {
    serde_json::to_string(v).expect("strings serialize")
}

/// One process's zenoh session and its inbox.
pub struct ZenohSession {
    session: zenoh::Session,
    inbox: Receiver<Vec<u8>>,
    to_inbox: Sender<Vec<u8>>,
    shm: Option<ShmProvider<zenoh::shm::PosixShmProviderBackend>>,
}

impl ZenohSession {
    /// Open a session (peer mode, no multicast scouting) with `cfg`'s locators.
    pub fn open(cfg: &ZenohConfig) -> Result<ZenohSession> {
        let mut config = zenoh::Config::default();
        let set = |config: &mut zenoh::Config, key: &str, value: &str| {
            config
                .insert_json5(key, value)
                .map_err(|e| TransportError::Refused(format!("zenoh: {key} = {value}: {e}")))
        };
        set(&mut config, "mode", "\"peer\"")?;
        set(&mut config, "scouting/multicast/enabled", "false")?;
        set(&mut config, "listen/endpoints", &json_list(&cfg.listen))?;
        set(&mut config, "connect/endpoints", &json_list(&cfg.connect))?;
        // A peer that is not up yet is retried every 100 ms at first, at
        // most every second (zenoh's default backs off to 4 s).
        set(
            &mut config,
            "connect/retry",
            "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}",
        )?;
        // A dropping publisher (a realtime plant's samples) waits at most
        // 100 us for room in zenoh's queue (default 1 ms: a whole period at 1 kHz).
        set(
            &mut config,
            "transport/link/tx/queue/congestion_control/drop/wait_before_drop",
            "100",
        )?;
        set(
            &mut config,
            "transport/shared_memory/enabled",
            if cfg.shm { "true" } else { "false" },
        )?;
        let session = zenoh::open(config)
            .wait()
            .map_err(zenoh_error("open a session"))?;
        let shm = if cfg.shm {
            Some(
                ShmProviderBuilder::default_backend(SHM_POOL_BYTES)
                    .wait()
                    .map_err(|e| TransportError::Other(format!("zenoh: shared memory: {e:?}")))?,
            )
        } else {
            None
        };
        let (to_inbox, inbox) = channel();
        Ok(ZenohSession {
            session,
            inbox,
            to_inbox,
            shm,
        })
    }

    /// Deliver every message published on `key` into this session's inbox.
    pub fn subscribe(&self, key: &str) -> Result<()> {
        let tx = self.to_inbox.clone();
        self.session
            .declare_subscriber(key.to_owned())
            .callback(move |sample| {
                let _ = tx.send(sample.payload().to_bytes().into_owned());
            })
            .background()
            .wait()
            .map_err(zenoh_error(key))
    }

    /// Deliver every message published on `key` into `to`, tagged with `tag`
    /// (a process's ports and its handshake each have their own inbox).
    pub fn subscribe_tagged(&self, key: &str, tag: u8, to: &Sender<(u8, Vec<u8>)>) -> Result<()> {
        let tx = to.clone();
        self.session
            .declare_subscriber(key.to_owned())
            .callback(move |sample| {
                let _ = tx.send((tag, sample.payload().to_bytes().into_owned()));
            })
            .background()
            .wait()
            .map_err(zenoh_error(key))
    }

    /// Declare a liveliness token on `key`: peers see it until this
    /// process ends or its link is lost (zenoh's lease).
    pub fn declare_alive(&self, key: &str) -> Result<zenoh::liveliness::LivelinessToken> {
        self.session
            .liveliness()
            .declare_token(key.to_owned())
            .wait()
            .map_err(zenoh_error(key))
    }

    /// Call `seen(key, alive)` for every liveliness token matching `keys`,
    /// those that exist now (history) and those that come and go.
    pub fn watch_alive(
        &self,
        keys: &str,
        seen: impl Fn(&str, bool) + Send + Sync + 'static,
    ) -> Result<()> {
        self.session
            .liveliness()
            .declare_subscriber(keys.to_owned())
            .history(true)
            .callback(move |sample| {
                seen(
                    sample.key_expr().as_str(),
                    sample.kind() == zenoh::sample::SampleKind::Put,
                )
            })
            .background()
            .wait()
            .map_err(zenoh_error(keys))
    }

    /// A reliable publisher on `key`: a put waits while zenoh's queue is
    /// full (a cut path: until TCP moves again).
    pub fn publisher(&self, key: &str) -> Result<ZenohPublisher> {
        self.publisher_with(key, CongestionControl::Block)
    }

    /// A publisher on `key` whose put drops the message when zenoh's queue
    /// stays full for 100 us (a realtime plant keeps its rate over a cut
    /// path; a sample lost there is a missed tick).
    pub fn dropping_publisher(&self, key: &str) -> Result<ZenohPublisher> {
        self.publisher_with(key, CongestionControl::Drop)
    }

    fn publisher_with(&self, key: &str, cc: CongestionControl) -> Result<ZenohPublisher> {
        let publisher = self
            .session
            .declare_publisher(key.to_owned())
            .congestion_control(cc)
            .express(true)
            .wait()
            .map_err(zenoh_error(key))?;
        Ok(ZenohPublisher {
            key: key.to_owned(),
            publisher,
            readers: None,
        })
    }

    /// A reliable publisher on `key` that knows whether any subscriber of
    /// it is there without asking zenoh per message
    /// ([`ZenohPublisher::has_readers`]): a matching listener on zenoh's
    /// thread keeps the answer.
    pub fn watched_publisher(&self, key: &str) -> Result<ZenohPublisher> {
        let mut p = self.publisher(key)?;
        let readers = Arc::new(AtomicBool::new(false));
        let flag = readers.clone();
        p.publisher
            .matching_listener()
            .callback(move |status| flag.store(status.matching(), Ordering::Relaxed))
            .background()
            .wait()
            .map_err(zenoh_error(key))?;
        p.readers = Some(readers);
        Ok(p)
    }

    /// The next message of the inbox, waiting at most `wait` (`None`: not at all).
    pub fn recv(&self, wait: Option<Duration>) -> Option<Vec<u8>> {
        match wait {
            None => self.inbox.try_recv().ok(),
            Some(t) => self.inbox.recv_timeout(t).ok(),
        }
    }

    /// Publish `bytes` through `p`, in shared memory if the session has it.
    pub fn put(&self, p: &ZenohPublisher, bytes: &[u8]) -> Result<()> {
        let put = match &self.shm {
            Some(provider) => {
                let mut buf = provider
                    .alloc(bytes.len())
                    .with_policy::<BlockOn<GarbageCollect>>()
                    .wait()
                    .map_err(|e| {
                        TransportError::Other(format!("zenoh: {}: shared memory: {e:?}", p.key))
                    })?;
                buf.copy_from_slice(bytes);
                p.publisher.put(buf).wait()
            }
            None => p.publisher.put(bytes.to_vec()).wait(),
        };
        put.map_err(zenoh_error(&p.key))
    }
}

/// A publisher of one key.
pub struct ZenohPublisher {
    key: String,
    publisher: zenoh::pubsub::Publisher<'static>,
    /// Whether a subscriber is there ([`ZenohSession::watched_publisher`]).
    readers: Option<Arc<AtomicBool>>,
}

impl ZenohPublisher {
    /// A watched publisher: has a subscriber of its key been seen (and not
    /// gone)? Any other: true (it does not know, so it sends).
    pub fn has_readers(&self) -> bool {
        self.readers
            .as_ref()
            .is_none_or(|r| r.load(Ordering::Relaxed))
    }

    /// True once a subscriber of the key is known (a message would reach it).
    pub fn matched(&self) -> Result<bool> {
        self.publisher
            .matching_status()
            .wait()
            .map(|s| s.matching())
            .map_err(zenoh_error(&self.key))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_watched_publisher_knows_when_a_subscriber_of_its_key_comes() {
        let s = ZenohSession::open(&ZenohConfig {
            listen: vec![],
            connect: vec![],
            shm: false,
        })
        .unwrap();
        let key = format!("refspread/u{}-watch/z/report", std::process::id());
        let watched = s.watched_publisher(&key).unwrap();
        let plain = s.publisher(&key).unwrap();
        assert!(!watched.has_readers(), "no subscriber yet");
        assert!(plain.has_readers(), "an unwatched publisher always sends");
        s.subscribe(&key).unwrap();
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        while !watched.has_readers() {
            assert!(
                std::time::Instant::now() < deadline,
                "the subscriber was not seen within 5 s"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        s.put(&watched, b"report").unwrap();
        assert_eq!(
            s.recv(Some(Duration::from_secs(5))).as_deref(),
            Some(&b"report"[..])
        );
    }
}
