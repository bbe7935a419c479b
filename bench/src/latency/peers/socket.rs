//! Unix datagram sockets and UDP over loopback as a [`Wire`].
//!
//! Each node binds one receiving socket (UDS: `<run root>/peers/<role>.sock`;
//! UDP: `127.0.0.1`, a port the kernel picks) and publishes its address
//! ([`publish_address`]). It sends through one socket per destination,
//! connected once (no address lookup per message). The receive paths are the
//! cheapest the kernel offers: a blocking `recv` with `SO_RCVTIMEO` (set
//! only when the timeout changes) where the timeout may come late, `ppoll`
//! then `recv` where it must not (realtime's bound), and `recv` with
//! `MSG_DONTWAIT` to poll. A full Unix socket holds its sender back; a full
//! UDP socket drops, so UDP asks for a large receive buffer and reports its
//! size ([`Wire::lossy_queue_bytes`]) for the plant's flow control.

use super::{Sent, Transport, Wait, Wire, destinations, publish_address, read_address};
use crate::error::CliError;
use crate::latency::link::Result;
use refspread::transport::Role;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::{AsRawFd, RawFd};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A sending or receiving socket of either family.
enum Socket {
    Unix(UnixDatagram),
    Udp(UdpSocket),
}

impl Socket {
    fn fd(&self) -> RawFd {
        match self {
            Socket::Unix(s) => s.as_raw_fd(),
            Socket::Udp(s) => s.as_raw_fd(),
        }
    }
}

/// The receive buffer a UDP node asks for [bytes].
const UDP_RECEIVE_BUFFER: usize = 4 << 20;

/// One node's sockets.
pub struct SocketWire {
    transport: Transport,
    dir: PathBuf,
    receiver: Socket,
    /// `SO_RCVTIMEO` as last set.
    timeout: Option<Duration>,
    /// The connected sender to each destination, once its address is known.
    senders: Vec<(Role, Option<Socket>)>,
    receive_buffer: usize,
}

fn io(what: String) -> impl FnOnce(std::io::Error) -> CliError {
    move |e| CliError::internal(format!("latency-node: {what}: {e}"))
}

impl SocketWire {
    /// Bind `role`'s socket and publish its address in `dir`.
    pub fn open(transport: Transport, role: Role, dir: &Path) -> Result<SocketWire> {
        let dir = dir.to_path_buf();
        let (receiver, addr) = match transport {
            Transport::Uds => {
                let path = dir.join(format!("{}.sock", role.name()));
                let s =
                    UnixDatagram::bind(&path).map_err(io(format!("bind {}", path.display())))?;
                (Socket::Unix(s), path.display().to_string())
            }
            _ => {
                let s = UdpSocket::bind("127.0.0.1:0").map_err(io("bind 127.0.0.1:0".into()))?;
                let a = s.local_addr().map_err(io("local address".into()))?;
                (Socket::Udp(s), a.to_string())
            }
        };
        let receive_buffer = match transport {
            Transport::Udp => grow_receive_buffer(receiver.fd(), UDP_RECEIVE_BUFFER),
            _ => receive_buffer_of(receiver.fd()),
        };
        publish_address(&dir, role, &addr)?;
        Ok(SocketWire {
            transport,
            dir,
            receiver,
            timeout: None,
            senders: destinations(role).into_iter().map(|r| (r, None)).collect(),
            receive_buffer,
        })
    }

    /// A sender connected to `to`, if its address has been published.
    fn connect(&self, to: Role) -> Option<Socket> {
        let addr = read_address(&self.dir, to)?;
        match self.transport {
            Transport::Uds => {
                let s = UnixDatagram::unbound().ok()?;
                s.connect(Path::new(&addr)).ok()?;
                Some(Socket::Unix(s))
            }
            _ => {
                let peer: SocketAddr = addr.parse().ok()?;
                let s = UdpSocket::bind("127.0.0.1:0").ok()?;
                s.connect(peer).ok()?;
                Some(Socket::Udp(s))
            }
        }
    }

    fn set_timeout(&mut self, t: Duration) -> Result<()> {
        // A zero SO_RCVTIMEO would block for ever.
        let t = t.max(Duration::from_micros(1));
        if self.timeout == Some(t) {
            return Ok(());
        }
        let tv = libc::timeval {
            tv_sec: t.as_secs() as libc::time_t,
            tv_usec: t.subsec_micros() as libc::suseconds_t,
        };
        // SAFETY: a valid timeval for SO_RCVTIMEO on our own socket.
        let rc = unsafe {
            libc::setsockopt(
                self.receiver.fd(),
                libc::SOL_SOCKET,
                libc::SO_RCVTIMEO,
                (&tv as *const libc::timeval).cast(),
                size_of::<libc::timeval>() as libc::socklen_t,
            )
        };
        if rc != 0 {
            return Err(io("set SO_RCVTIMEO".into())(std::io::Error::last_os_error()));
        }
        self.timeout = Some(t);
        Ok(())
    }

    /// One `recv` into `buf` with `flags`: the length, or `None` on a timeout.
    fn recv_once(&self, buf: &mut [u8], flags: libc::c_int) -> Result<Option<usize>> {
        // SAFETY: `buf` is valid for `buf.len()` bytes.
        let n = unsafe {
            libc::recv(
                self.receiver.fd(),
                buf.as_mut_ptr().cast(),
                buf.len(),
                flags,
            )
        };
        if n >= 0 {
            return Ok(Some(n as usize));
        }
        let e = std::io::Error::last_os_error();
        match e.raw_os_error() {
            Some(libc::EAGAIN | libc::EINTR) => Ok(None),
            _ => Err(io(format!("{} recv", self.transport))(e)),
        }
    }
}

/// `SO_RCVBUF` of `fd` [bytes].
fn receive_buffer_of(fd: RawFd) -> usize {
    let mut v: libc::c_int = 0;
    let mut len = size_of::<libc::c_int>() as libc::socklen_t;
    // SAFETY: an int-sized out parameter for SO_RCVBUF.
    let rc = unsafe {
        libc::getsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&mut v as *mut libc::c_int).cast(),
            &mut len,
        )
    };
    if rc == 0 { v.max(0) as usize } else { 0 }
}

/// Ask for a receive buffer of `bytes` (beyond `rmem_max` where permitted);
/// returns what the kernel granted.
fn grow_receive_buffer(fd: RawFd, bytes: usize) -> usize {
    let v = bytes as libc::c_int;
    for opt in [libc::SO_RCVBUFFORCE, libc::SO_RCVBUF] {
        // SAFETY: an int for SO_RCVBUF(FORCE) on our own socket.
        let rc = unsafe {
            libc::setsockopt(
                fd,
                libc::SOL_SOCKET,
                opt,
                (&v as *const libc::c_int).cast(),
                size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
        if rc == 0 {
            break;
        }
    }
    receive_buffer_of(fd)
}

impl Wire for SocketWire {
    fn send(&mut self, to: Role, bytes: &[u8]) -> Result<Sent> {
        let Some((_, Some(s))) = self.senders.iter().find(|(r, _)| *r == to) else {
            return Err(CliError::internal(format!(
                "latency-node: {}: no connection to the {to}",
                self.transport
            )));
        };
        let sent = match s {
            Socket::Unix(s) => s.send(bytes),
            Socket::Udp(s) => s.send(bytes),
        };
        match sent {
            Ok(n) if n == bytes.len() => Ok(Sent::Delivered),
            Ok(n) => Err(CliError::internal(format!(
                "latency-node: {}: sent {n} of {} bytes to the {to}",
                self.transport,
                bytes.len()
            ))),
            // A closed Unix socket refuses at once and disconnects the
            // sender, whose later sends find it not connected; a closed UDP
            // port answers with ICMP, reported at a later send.
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::ConnectionRefused | std::io::ErrorKind::NotConnected
                ) =>
            {
                Ok(Sent::Refused)
            }
            Err(e) => Err(io(format!("{} send to the {to}", self.transport))(e)),
        }
    }

    fn recv(&mut self, buf: &mut [u8], wait: Wait) -> Result<Option<usize>> {
        match wait {
            Wait::No => self.recv_once(buf, libc::MSG_DONTWAIT),
            Wait::For(t) => {
                self.set_timeout(t)?;
                self.recv_once(buf, 0)
            }
            Wait::Deadline(t) => {
                let mut pfd = libc::pollfd {
                    fd: self.receiver.fd(),
                    events: libc::POLLIN,
                    revents: 0,
                };
                let ts = libc::timespec {
                    tv_sec: t.as_secs() as libc::time_t,
                    tv_nsec: t.subsec_nanos() as libc::c_long,
                };
                // SAFETY: one valid pollfd and timespec, no signal mask change.
                if unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) } <= 0 {
                    return Ok(None);
                }
                self.recv_once(buf, libc::MSG_DONTWAIT)
            }
        }
    }

    fn missing(&mut self) -> Result<Vec<String>> {
        let mut missing = vec![];
        for i in 0..self.senders.len() {
            if self.senders[i].1.is_none() {
                let to = self.senders[i].0;
                self.senders[i].1 = self.connect(to);
                if self.senders[i].1.is_none() {
                    missing.push(format!("the {to}'s {} socket", self.transport));
                }
            }
        }
        Ok(missing)
    }

    fn lossy_queue_bytes(&self) -> Option<usize> {
        (self.transport == Transport::Udp).then_some(self.receive_buffer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The race `cli_latency`'s realtime test hit: in realtime the plant gives
    /// up on a late command and ends after its last sample, and the
    /// controller's late command then finds its socket closed. That is a lost
    /// message (`Sent::Refused`), not an error, for either family; the
    /// sender decides what a refusal means.
    #[test]
    fn a_message_to_a_node_that_has_gone_is_refused_not_an_error() {
        for transport in [Transport::Uds, Transport::Udp] {
            let dir = std::env::temp_dir().join(format!(
                "refspread-socket-test-{}-{transport}",
                std::process::id()
            ));
            std::fs::create_dir_all(&dir).unwrap();
            let plant = SocketWire::open(transport, Role::Plant, &dir).unwrap();
            let mut controller = SocketWire::open(transport, Role::Controller, &dir).unwrap();
            let _analyzer = SocketWire::open(transport, Role::Analyzer, &dir).unwrap();
            assert!(controller.missing().unwrap().is_empty(), "{transport}");
            assert_eq!(
                controller.send(Role::Plant, &[1; 64]).unwrap(),
                Sent::Delivered,
                "{transport}"
            );
            drop(plant);
            // Every later Unix send is refused (the first refusal disconnects
            // the sender); UDP learns of the closed port from an ICMP answer,
            // reported at the next send, which sends again.
            let sent: Vec<Sent> = (0..3)
                .map(|_| {
                    let s = controller.send(Role::Plant, &[2; 64]).unwrap();
                    std::thread::sleep(Duration::from_millis(5));
                    s
                })
                .collect();
            match transport {
                Transport::Uds => assert_eq!(sent, [Sent::Refused; 3]),
                _ => assert!(sent.contains(&Sent::Refused), "{transport}: {sent:?}"),
            }
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
}
