//! A user-space TCP relay that delays every byte by a fixed time, for the
//! netns tests of a delayed path (issue 17 item 4): the kernel here has no
//! `netem` queueing discipline and there is no iptables, so the delay comes
//! from a relay placed in the path. It listens (optionally inside a network
//! namespace, entered with `setns` by its own threads) and forwards each
//! connection to one address, each direction through a delay line: what it
//! reads at time t it writes at t + delay, in order. It never drops bytes:
//! dropping bytes of a TCP stream would corrupt zenoh's framing instead of
//! losing a message, so the netns test takes its losses from the plant's
//! own `--loss` hook (see `pipeline_zenoh_netns`).

use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A running relay; stopped (every connection shut, every thread joined) on drop.
pub struct Relay {
    stop: Arc<AtomicBool>,
    streams: Arc<Mutex<Vec<TcpStream>>>,
    accept: Option<JoinHandle<Vec<JoinHandle<()>>>>,
    /// Bytes forwarded (both directions; counted as they are written).
    pub forwarded: Arc<AtomicU64>,
    /// The address it listens on.
    pub addr: SocketAddr,
}

/// Enter network namespace `name` (`ip netns add name`) on this thread.
fn enter_netns(name: &str) {
    let path = format!("/run/netns/{name}");
    let f = std::fs::File::open(&path)
        .unwrap_or_else(|e| panic!("relay: cannot open {path} ({e}): no such network namespace"));
    use std::os::fd::AsRawFd;
    // SAFETY: setns on a valid namespace fd changes only this thread's namespace.
    let r = unsafe { libc::setns(f.as_raw_fd(), libc::CLONE_NEWNET) };
    assert_eq!(
        r,
        0,
        "relay: setns({path}): {} (needs root)",
        std::io::Error::last_os_error()
    );
}

impl Relay {
    /// Listen on `listen` (inside network namespace `netns`, if given) and
    /// forward every connection to `to` (reached from there), each direction
    /// delayed by `delay`.
    pub fn start(netns: Option<&str>, listen: &str, to: &str, delay: Duration) -> Relay {
        let stop = Arc::new(AtomicBool::new(false));
        let streams = Arc::new(Mutex::new(Vec::new()));
        let forwarded = Arc::new(AtomicU64::new(0));
        let (bound_tx, bound_rx) = channel();
        let (netns, listen, to) = (netns.map(str::to_owned), listen.to_owned(), to.to_owned());
        let (s, st, fw) = (stop.clone(), streams.clone(), forwarded.clone());
        let accept = std::thread::spawn(move || {
            if let Some(ns) = &netns {
                enter_netns(ns);
            }
            let l = TcpListener::bind(&listen)
                .unwrap_or_else(|e| panic!("relay: cannot listen on {listen}: {e}"));
            l.set_nonblocking(true).expect("nonblocking listener");
            bound_tx.send(l.local_addr().expect("bound")).expect("tell");
            let mut pumps = vec![];
            while !s.load(Ordering::Relaxed) {
                let Ok((down, _)) = l.accept() else {
                    std::thread::sleep(Duration::from_millis(5));
                    continue;
                };
                down.set_nonblocking(false).expect("blocking stream");
                let Ok(up) = TcpStream::connect(&to) else {
                    continue; // the peer is not up yet: the client retries
                };
                for x in [&down, &up] {
                    x.set_nodelay(true).expect("TCP_NODELAY");
                    st.lock().unwrap().push(x.try_clone().expect("clone"));
                }
                let (d2, u2) = (
                    down.try_clone().expect("clone"),
                    up.try_clone().expect("clone"),
                );
                pumps.extend(pump(down, up, delay, fw.clone()));
                pumps.extend(pump(u2, d2, delay, fw.clone()));
            }
            pumps
        });
        let addr = bound_rx
            .recv_timeout(Duration::from_secs(10))
            .unwrap_or_else(|_| match accept.is_finished() {
                true => panic!("relay: could not start (see the panic above)"),
                false => panic!("relay: not listening after 10 s"),
            });
        Relay {
            stop,
            streams,
            accept: Some(accept),
            forwarded,
            addr,
        }
    }
}

/// Forward `from` to `to` through a delay line: a reader stamps each chunk,
/// a writer writes it `delay` after its stamp.
fn pump(
    mut from: TcpStream,
    mut to: TcpStream,
    delay: Duration,
    forwarded: Arc<AtomicU64>,
) -> [JoinHandle<()>; 2] {
    let (tx, rx) = channel::<(Instant, Vec<u8>)>();
    let reader = std::thread::spawn(move || {
        let mut buf = vec![0u8; 1 << 16];
        while let Ok(n @ 1..) = from.read(&mut buf) {
            if tx.send((Instant::now(), buf[..n].to_vec())).is_err() {
                break;
            }
        }
    });
    let writer = std::thread::spawn(move || {
        write_delayed(&rx, &mut to, delay, &forwarded);
        let _ = to.shutdown(Shutdown::Write);
    });
    [reader, writer]
}

fn write_delayed(
    rx: &Receiver<(Instant, Vec<u8>)>,
    to: &mut TcpStream,
    delay: Duration,
    forwarded: &AtomicU64,
) {
    while let Ok((read_at, bytes)) = rx.recv() {
        let due = read_at + delay;
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        forwarded.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        if to.write_all(&bytes).is_err() {
            return;
        }
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        let pumps = self.accept.take().and_then(|a| a.join().ok());
        if let Ok(streams) = self.streams.lock() {
            for s in streams.iter() {
                let _ = s.shutdown(Shutdown::Both);
            }
        }
        for p in pumps.into_iter().flatten() {
            let _ = p.join();
        }
    }
}

#[test]
fn the_relay_delays_each_direction_by_its_delay_and_keeps_the_bytes_in_order() {
    // An echo server on loopback behind the relay: a round trip through it
    // takes at least twice the delay, and the bytes come back unchanged.
    let echo = TcpListener::bind("127.0.0.1:0").expect("echo");
    let echo_at = echo.local_addr().expect("addr").to_string();
    let server = std::thread::spawn(move || {
        let (mut s, _) = echo.accept().expect("accept");
        let mut buf = [0u8; 4096];
        while let Ok(n @ 1..) = s.read(&mut buf) {
            s.write_all(&buf[..n]).expect("echo");
        }
    });
    let delay = Duration::from_millis(3);
    let relay = Relay::start(None, "127.0.0.1:0", &echo_at, delay);
    let mut c = TcpStream::connect(relay.addr).expect("connect");
    c.set_nodelay(true).expect("nodelay");
    let mut rtts = vec![];
    for i in 0..20u8 {
        let msg = [i; 100];
        let t = Instant::now();
        c.write_all(&msg).expect("send");
        let mut back = [0u8; 100];
        c.read_exact(&mut back).expect("echoed");
        rtts.push(t.elapsed());
        assert_eq!(back, msg, "round {i}");
    }
    let fastest = rtts.iter().min().expect("rounds");
    assert!(
        *fastest >= 2 * delay,
        "a round trip through the relay took {fastest:?}, less than twice its delay {delay:?}"
    );
    assert_eq!(relay.forwarded.load(Ordering::Relaxed), 2 * 20 * 100);
    drop(c);
    drop(relay);
    server.join().expect("echo server");
}
