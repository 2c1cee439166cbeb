//! The wearer's controls on their way to the predict thread, as goals go
//! (`goals`): a bounded channel of `Action`s (small `Copy` values) drained
//! before each message, so applying one allocates nothing there.
//!
//! Two edges. Live runs listen on a Unix socket (`[control] socket`, mode
//! 0600, the service's user only; never a network socket): one action a
//! line, one reply line each (`ok pause`, or `error: ...` and nothing
//! changes). A replay takes `--controls FILE`: `T_SECONDS ACTION` lines,
//! T on the recording's clock counted from its first frame, each applied
//! at exactly that time, so a test can hear its effect in `--audio-out`.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, TrySendError};

use crate::frame::Micros;
use crate::output::{Action, CueSink};
use crate::runtime::Pipeline;
use crate::runtime::goals::GoalReader;

/// Actions queued before the predict thread takes them.
pub const QUEUE: usize = 16;
/// Connections served at once (a client that holds its connection open
/// keeps one; the rest are refused with one line).
const CONNECTIONS: usize = 4;
/// A connection that sends nothing for this long is closed.
const IDLE: Duration = Duration::from_secs(60);

/// What reaches the predict thread: live actions, and a replay's timed ones.
#[derive(Default)]
pub struct Controls {
    rx: Option<Receiver<Action>>,
    /// (time from the first frame, action), in time order.
    timed: Vec<(Micros, Action)>,
    next: usize,
    first: Option<Micros>,
}

impl Controls {
    /// Live actions from `rx` (the socket, buttons).
    pub fn live(rx: Receiver<Action>) -> Self {
        Controls {
            rx: Some(rx),
            ..Controls::default()
        }
    }

    /// A replay's actions, each at its time from the first frame.
    pub fn timed(mut timed: Vec<(Micros, Action)>) -> Self {
        timed.sort_by_key(|&(t, _)| t);
        Controls {
            timed,
            ..Controls::default()
        }
    }

    /// Applies the live actions waiting, at `now` (frame clock).
    pub fn apply_live<S: CueSink>(&self, p: &mut Pipeline<S>, now: Micros) {
        for a in self.rx.iter().flat_map(|rx| rx.try_iter()) {
            p.control(now, a);
        }
    }

    /// Applies the timed actions due by `t`, the time of the message about
    /// to be handled, each at its own time.
    pub fn apply_due<S: CueSink>(&mut self, p: &mut Pipeline<S>, t: Micros) {
        let first = *self.first.get_or_insert(t);
        while let Some(&(dt, a)) = self.timed.get(self.next) {
            let at = first.saturating_add(dt);
            if at > t {
                break;
            }
            p.control(at, a);
            self.next += 1;
        }
    }

    /// Timed actions never reached (after the recording's end).
    pub fn left(&self) -> usize {
        self.timed.len() - self.next
    }
}

/// One line of a `--controls` file: `T_SECONDS ACTION`; None for a blank
/// line or a `#` comment.
pub fn parse_timed(line: &str) -> Result<Option<(Micros, Action)>, String> {
    let line = line.trim();
    if line.is_empty() || line.starts_with('#') {
        return Ok(None);
    }
    let (t, rest) = line
        .split_once(char::is_whitespace)
        .ok_or("expected `T_SECONDS ACTION`")?;
    let t: f64 = match t.parse() {
        Ok(v) if f64::is_finite(v) && (0.0..=1e6).contains(&v) => v,
        _ => {
            return Err(format!(
                "`{t}` is not a time in seconds from the first frame"
            ));
        }
    };
    let a = Action::parse(rest)?;
    Ok(Some(((t * 1e6).round() as Micros, a)))
}

/// Reads a whole `--controls` file (before the run: a replay is the same
/// every time). A bad line is said, naming the file and line, and skipped.
pub fn read_timed(path: &Path) -> Result<Vec<(Micros, Action)>, String> {
    let file =
        std::fs::File::open(path).map_err(|e| format!("{}: cannot open: {e}", path.display()))?;
    let mut r = GoalReader::new(file, path);
    let mut out = Vec::new();
    let mut n = 0;
    loop {
        n += 1;
        let got = match r.next_line() {
            Ok(None) => return Ok(out),
            Ok(Some(Ok(text))) => parse_timed(text),
            Ok(Some(Err(why))) => Err(why.to_string()),
            Err(e) => return Err(format!("{}: line {n}: {e}", path.display())),
        };
        match got {
            Ok(Some(c)) => out.push(c),
            Ok(None) => {}
            Err(e) => crate::log::warning!("{}: line {n}: {e}", path.display()),
        }
    }
}

/// The reply to one line, after sending its action (or not).
pub fn reply(line: &str, tx: &Sender<Action>) -> String {
    match Action::parse(line) {
        Err(e) => format!("error: {e}"),
        Ok(a) => match tx.try_send(a) {
            Ok(()) => format!("ok {a}"),
            Err(TrySendError::Full(_)) => {
                "error: busy (too many actions waiting); try again".into()
            }
            Err(TrySendError::Disconnected(_)) => "error: guidance is not running".into(),
        },
    }
}

/// The control socket while it listens; removed when dropped.
pub struct ControlSocket {
    path: PathBuf,
}

impl Drop for ControlSocket {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

impl ControlSocket {
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Listens on `path` (a socket left by a run that died is replaced; one a
/// live run answers on is not), mode 0600, and serves it on its own threads.
pub fn listen(path: &Path, tx: Sender<Action>) -> Result<ControlSocket, String> {
    let name = path.display();
    if let Ok(meta) = std::fs::symlink_metadata(path) {
        use std::os::unix::fs::FileTypeExt;
        if !meta.file_type().is_socket() {
            return Err(format!("{name}: exists and is not a socket"));
        }
        if UnixStream::connect(path).is_ok() {
            return Err(format!("{name}: another egonav is listening there"));
        }
        std::fs::remove_file(path).map_err(|e| format!("{name}: cannot replace: {e}"))?;
    }
    let listener = UnixListener::bind(path).map_err(|e| format!("{name}: cannot listen: {e}"))?;
    let sock = ControlSocket {
        path: path.to_owned(),
    };
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))
        .map_err(|e| format!("{name}: cannot set mode 0600: {e}"))?;
    let path = path.to_owned();
    std::thread::Builder::new()
        .name("egonav-control".into())
        .spawn(move || serve(listener, tx, &path))
        .map_err(|e| format!("control: cannot start the listener: {e}"))?;
    Ok(sock)
}

fn serve(listener: UnixListener, tx: Sender<Action>, path: &Path) {
    let open = Arc::new(AtomicUsize::new(0));
    for conn in listener.incoming() {
        let Ok(mut conn) = conn else { continue };
        if open.load(Ordering::Relaxed) >= CONNECTIONS {
            let _ = writeln!(conn, "error: too many control connections; try again");
            continue;
        }
        open.fetch_add(1, Ordering::Relaxed);
        let (tx, open, path) = (tx.clone(), open.clone(), path.to_owned());
        let spawned = std::thread::Builder::new()
            .name("egonav-control-conn".into())
            .spawn(move || {
                session(conn, &tx, &path);
                open.fetch_sub(1, Ordering::Relaxed);
            });
        if spawned.is_err() {
            crate::log::warning!("control: cannot serve a connection");
        }
    }
}

/// One connection: a reply line per line until it closes or idles.
fn session(conn: UnixStream, tx: &Sender<Action>, path: &Path) {
    let _ = conn.set_read_timeout(Some(IDLE));
    let Ok(mut w) = conn.try_clone() else { return };
    let mut r = GoalReader::new(conn, path);
    loop {
        let line = match r.next_line() {
            Ok(Some(Ok(text))) if text.trim().is_empty() => continue,
            Ok(Some(Ok(text))) => reply(text, tx),
            Ok(Some(Err(why))) => format!("error: {why}"),
            Ok(None) | Err(_) => return,
        };
        if writeln!(w, "{line}").is_err() {
            return;
        }
    }
}

/// `egonav ctl`: why a request got no reply.
#[derive(Debug)]
pub enum CtlError {
    /// Nothing listens at the path (exit 1).
    NoSocket(String),
    /// The socket answered badly or not at all.
    Io(String),
}

/// Sends one action line to the socket at `path` and returns its reply line.
pub fn request(path: &Path, action: &str) -> Result<String, CtlError> {
    let name = path.display();
    let mut conn = UnixStream::connect(path).map_err(|e| {
        CtlError::NoSocket(format!(
            "{name}: no control socket ({e}); is egonav running?"
        ))
    })?;
    let io = |e: std::io::Error| CtlError::Io(format!("{name}: {e}"));
    conn.set_read_timeout(Some(Duration::from_secs(5)))
        .map_err(io)?;
    writeln!(conn, "{}", action.trim()).map_err(io)?;
    // One line of at most 1 kB.
    let mut buf = Vec::new();
    BufReader::new(&conn)
        .take(1024)
        .read_until(b'\n', &mut buf)
        .map_err(io)?;
    let line = String::from_utf8_lossy(&buf).trim_end().to_string();
    if line.is_empty() {
        return Err(CtlError::Io(format!("{name}: closed without a reply")));
    }
    Ok(line)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timed_lines_parse_or_name_the_problem() {
        assert_eq!(
            parse_timed("1.5 pause"),
            Ok(Some((1_500_000, Action::Pause)))
        );
        assert_eq!(
            parse_timed(" 20 intensity down "),
            Ok(Some((20_000_000, Action::IntensityDown)))
        );
        assert_eq!(parse_timed("# a comment"), Ok(None));
        assert_eq!(parse_timed("   "), Ok(None));
        for bad in [
            "pause",
            "x pause",
            "-1 pause",
            "nan pause",
            "3 jump",
            "1e9 mute",
        ] {
            assert!(parse_timed(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_bad_command_gets_an_error_and_sends_nothing() {
        let (tx, rx) = crossbeam_channel::bounded(2);
        assert_eq!(reply("pause", &tx), "ok pause");
        let e = reply("launch", &tx);
        assert!(
            e.starts_with("error: unknown action \"launch\"; actions: "),
            "{e}"
        );
        assert_eq!(reply("mute", &tx), "ok mute");
        assert!(reply("repeat", &tx).starts_with("error: busy"));
        assert_eq!(
            rx.try_iter().collect::<Vec<_>>(),
            vec![Action::Pause, Action::Mute]
        );
        drop(rx);
        assert_eq!(reply("repeat", &tx), "error: guidance is not running");
    }

    #[test]
    fn the_socket_is_private_replies_per_line_and_goes_when_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.sock");
        let (tx, rx) = crossbeam_channel::bounded(QUEUE);
        let sock = listen(&path, tx.clone()).unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        assert_eq!(request(&path, "intensity up").unwrap(), "ok intensity up");
        assert!(
            request(&path, "x")
                .unwrap()
                .starts_with("error: unknown action")
        );
        assert_eq!(rx.try_iter().collect::<Vec<_>>(), vec![Action::IntensityUp]);
        // A second listener on a live socket is refused.
        let e = listen(&path, tx).err().unwrap();
        assert!(e.contains("another egonav is listening"), "{e}");
        drop(sock);
        assert!(!path.exists());
        assert!(matches!(
            request(&path, "pause"),
            Err(CtlError::NoSocket(_))
        ));
    }
}
