//! The runtime's log lines, each with a syslog level. Under systemd stderr is
//! the journal's stream, which reads a leading `<N>` as the line's priority
//! (`journalctl -p warning` then filters); on a terminal or a pipe the lines
//! stay `egonav: ...`. A line is formatted straight into stderr, as
//! `eprintln!` does: logging allocates nothing, on any thread.

use std::fmt;
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};

/// syslog priorities (the numbers the journal reads in the prefix).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Level {
    /// Something the wearer loses: an output, a stage, the run.
    Error = 3,
    /// Degraded but going on: a reconnect, a missing optional program.
    Warning = 4,
    /// Normal but worth seeing in a filtered journal (start, stop).
    Notice = 5,
    Info = 6,
}

/// Whether stderr is the journal's stream (set once, at the binary's edge).
static JOURNAL: AtomicBool = AtomicBool::new(false);

/// Reads `JOURNAL_STREAM` (the binary's edge, once): the prefixes are used
/// only when stderr is the very stream systemd named there, not a terminal
/// or file a child of the service redirected it to.
pub fn init_from_env() {
    let named = std::env::var("JOURNAL_STREAM").ok();
    set_journal(named.as_deref().is_some_and(is_stderr));
}

/// Journal prefixes on or off (tests; `init_from_env` on the board).
pub fn set_journal(on: bool) {
    JOURNAL.store(on, Ordering::Relaxed);
}

/// `JOURNAL_STREAM` is `DEVICE:INODE` of the stream, in decimal.
pub fn names_stream(value: &str, dev: u64, ino: u64) -> bool {
    let mut it = value.trim().splitn(2, ':');
    let d = it.next().and_then(|s| s.parse::<u64>().ok());
    let i = it.next().and_then(|s| s.parse::<u64>().ok());
    d == Some(dev) && i == Some(ino)
}

fn is_stderr(value: &str) -> bool {
    // SAFETY: fstat writes into the zeroed struct we own; fd 2 may be closed (then it fails).
    let mut st: libc::stat = unsafe { std::mem::zeroed() };
    if unsafe { libc::fstat(2, &mut st) } != 0 {
        return false;
    }
    names_stream(value, st.st_dev as u64, st.st_ino as u64)
}

/// Writes one line at `level`: `<N>text` to the journal, `egonav: text`
/// elsewhere (the journal already names the program).
pub fn line(level: Level, args: fmt::Arguments) {
    let mut e = std::io::stderr().lock();
    let _ = if JOURNAL.load(Ordering::Relaxed) {
        writeln!(e, "<{}>{args}", level as u8)
    } else {
        writeln!(e, "egonav: {args}")
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! __log_error {
    ($($t:tt)*) => { $crate::log::line($crate::log::Level::Error, format_args!($($t)*)) };
}
#[doc(hidden)]
#[macro_export]
macro_rules! __log_warning {
    ($($t:tt)*) => { $crate::log::line($crate::log::Level::Warning, format_args!($($t)*)) };
}
#[doc(hidden)]
#[macro_export]
macro_rules! __log_notice {
    ($($t:tt)*) => { $crate::log::line($crate::log::Level::Notice, format_args!($($t)*)) };
}
#[doc(hidden)]
#[macro_export]
macro_rules! __log_info {
    ($($t:tt)*) => { $crate::log::line($crate::log::Level::Info, format_args!($($t)*)) };
}

/// `error!("...", ...)`: a line at level error (`<3>`).
pub use __log_error as error;
/// `info!("...", ...)`: a line at level info (`<6>`).
pub use __log_info as info;
/// `notice!("...", ...)`: a line at level notice (`<5>`).
pub use __log_notice as notice;
/// `warning!("...", ...)`: a line at level warning (`<4>`).
pub use __log_warning as warning;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn journal_stream_names_device_and_inode() {
        assert!(names_stream("8:1234", 8, 1234));
        assert!(names_stream("8:1234\n", 8, 1234));
        assert!(!names_stream("8:1235", 8, 1234));
        assert!(!names_stream("9:1234", 8, 1234));
        for bad in ["", "8", "8:", ":1234", "x:1234", "8:1234:5", "-8:1234"] {
            assert!(!names_stream(bad, 8, 1234), "{bad:?}");
        }
    }
}
