//! systemd's readiness and watchdog protocol (sd_notify), spoken by hand: a
//! datagram `READY=1` once a live run guides, and `WATCHDOG=1` from the
//! runtime's own watchdog thread while both stages make progress, so that a
//! hung runtime (or one with no safety output left) is restarted by systemd.
//! The socket and the period are passed in; only `from_env` (the binary's
//! edge) reads `NOTIFY_SOCKET`, `WATCHDOG_USEC` and `WATCHDOG_PID`.

use std::ffi::OsStr;
use std::io;
use std::os::linux::net::SocketAddrExt;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::Duration;

// The datagrams, built once: a ping allocates nothing.
const READY: &[u8] = b"READY=1";
const WATCHDOG: &[u8] = b"WATCHDOG=1";

/// A connection to the service manager's notification socket.
#[derive(Debug)]
pub struct Notifier {
    sock: UnixDatagram,
    /// Ping this often (half the manager's watchdog timeout); None: no watchdog.
    every: Option<Duration>,
}

impl Notifier {
    /// Connects to `socket` (a path, or `@name` in the abstract namespace);
    /// `watchdog` is the manager's timeout (`WATCHDOG_USEC`), pinged at half.
    pub fn connect(socket: &OsStr, watchdog: Option<Duration>) -> io::Result<Notifier> {
        let bytes = socket.as_bytes();
        let addr = match bytes.split_first() {
            None => return Err(io::Error::new(io::ErrorKind::InvalidInput, "empty socket")),
            Some((b'@', name)) => SocketAddr::from_abstract_name(name)?,
            Some((b'/', _)) => SocketAddr::from_pathname(socket)?,
            Some(_) => {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    "neither an absolute path nor @abstract",
                ));
            }
        };
        let sock = UnixDatagram::unbound()?;
        sock.connect_addr(&addr)?;
        // Never block the watchdog thread (it also stops the motors on a
        // stall): a manager whose queue is full just misses that datagram.
        sock.set_nonblocking(true)?;
        Ok(Notifier {
            sock,
            every: watchdog.filter(|d| !d.is_zero()).map(|d| d / 2),
        })
    }

    /// The notifier systemd asked for in the environment, if any: None
    /// without `NOTIFY_SOCKET`; no watchdog unless `WATCHDOG_USEC` is set
    /// and `WATCHDOG_PID`, when set, is this process. An unusable value is
    /// an error line for the log; the run goes on without it.
    pub fn from_env() -> Result<Option<Notifier>, String> {
        let Some(socket) = std::env::var_os("NOTIFY_SOCKET") else {
            return Ok(None);
        };
        let ours = match std::env::var("WATCHDOG_PID") {
            Ok(pid) => pid.trim().parse::<u32>().ok() == Some(std::process::id()),
            Err(_) => true,
        };
        let watchdog = match std::env::var("WATCHDOG_USEC") {
            Ok(us) if ours => match us.trim().parse::<u64>() {
                Ok(us) => Some(Duration::from_micros(us)),
                Err(_) => return Err(format!("WATCHDOG_USEC={us}: not a number of microseconds")),
            },
            _ => None,
        };
        Notifier::connect(&socket, watchdog)
            .map(Some)
            .map_err(|e| format!("NOTIFY_SOCKET={}: {e}", socket.to_string_lossy()))
    }

    /// How often the watchdog thread pings; None when the manager set no watchdog.
    pub fn ping_every(&self) -> Option<Duration> {
        self.every
    }

    /// The run guides: the service is up.
    pub fn ready(&self) -> io::Result<()> {
        self.send(READY)
    }

    /// One watchdog keep-alive.
    pub fn ping(&self) -> io::Result<()> {
        self.send(WATCHDOG)
    }

    fn send(&self, msg: &[u8]) -> io::Result<()> {
        self.sock.send(msg).map(|_| ())
    }
}
