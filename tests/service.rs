//! egonav as a systemd service: log levels as journal prefixes when stderr is
//! the journal's stream, and plain `egonav: ...` lines anywhere else.

use std::fs::File;
use std::io::Read;
use std::os::unix::fs::MetadataExt;
use std::process::{Command, Stdio};

/// Runs `egonav ARGS` with stderr on a pipe whose `DEVICE:INODE` goes into
/// `JOURNAL_STREAM` (or a wrong one), as systemd does for a service.
fn stderr_as_service(args: &[&str], right_stream: bool) -> String {
    let (mut reader, writer) = std::io::pipe().unwrap();
    let meta = File::from(std::os::fd::OwnedFd::from(writer.try_clone().unwrap()))
        .metadata()
        .unwrap();
    let ino = if right_stream {
        meta.ino()
    } else {
        meta.ino() + 1
    };
    let mut child = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(args)
        .env("JOURNAL_STREAM", format!("{}:{ino}", meta.dev()))
        .stdout(Stdio::null())
        .stderr(writer)
        .spawn()
        .unwrap();
    let mut err = String::new();
    reader.read_to_string(&mut err).unwrap();
    child.wait().unwrap();
    err
}

#[test]
fn lines_carry_their_level_for_the_journal_when_stderr_is_its_stream() {
    let args = ["replay", "no/such.egr", "--config", "firmware-config/default.toml"];
    let err = stderr_as_service(&args, true);
    let line = err.lines().next().unwrap_or("");
    // An unusable input is an error (3), and the journal names the program.
    assert!(line.starts_with("<3>no/such.egr"), "{err}");
    // The same run with stderr redirected elsewhere (a stale JOURNAL_STREAM) stays plain.
    let plain = stderr_as_service(&args, false);
    assert!(plain.starts_with("egonav: no/such.egr"), "{plain}");
    let o = Command::new(env!("CARGO_BIN_EXE_egonav"))
        .args(args)
        .env_remove("JOURNAL_STREAM")
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&o.stderr), plain);
}

#[test]
fn a_warning_is_level_4_and_the_summary_stays_unprefixed() {
    // A goals file with a line that does not parse: one warning, the run goes on.
    let dir = tempfile::tempdir().unwrap();
    let goals = dir.path().join("goals.txt");
    std::fs::write(&goals, "north\n30 5\n").unwrap();
    let args = [
        "replay",
        "sim-inputs/corridor.egr",
        "--goals",
        goals.to_str().unwrap(),
    ];
    let err = stderr_as_service(&args, true);
    let warning = err.lines().find(|l| l.contains("goals.txt: line 1"));
    assert!(warning.is_some_and(|l| l.starts_with("<4>")), "{err}");
    // The summary is not a log line: no level, the journal's default (info).
    assert!(err.lines().any(|l| l.starts_with("egonav summary: ")), "{err}");
}
