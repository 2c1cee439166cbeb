//! The navigation app's goal: where the wearer wants to go, a point (x, z)
//! in the SLAM frame of the poses. It reaches the guide through a channel
//! the predict thread drains before each message (no allocation there), so
//! the goal can change while frames flow.
//!
//! Two edges: `--goal X,Z` (one goal for the whole run) and `--goals PATH`
//! (a file or FIFO the app writes, a line per change: `X Z`, `X,Z`, or
//! `none` to aim along the forecast again). A regular file's first goal is
//! read before the run starts (a replay is the same every time); a FIFO or
//! device is opened and read on its own thread, so a writer that has not
//! come yet blocks nothing: guidance runs without a goal until the first
//! arrives, and when a writer closes the FIFO is opened again for the next.
//! A line that does not parse, is not UTF-8, or is longer than `MAX_LINE`
//! bytes (skipped as it comes, never held) is reported, naming the file and
//! line, and changes nothing: a goal the device cannot read must not point
//! the wearer anywhere new.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use crossbeam_channel::{Receiver, Sender};

/// Goal changes, in order (None: no goal).
pub type Goals = Receiver<Option<[f32; 2]>>;

/// Changes queued before the predict thread takes them.
const QUEUE: usize = 16;

/// The longest goal line, bytes (a goal is two numbers: a few dozen).
pub const MAX_LINE: usize = 256;

/// Bad lines reported on stderr; the rest are counted silently.
const REPORT: usize = 5;

/// The goal options of `egonav run` and `egonav replay`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct GoalArgs {
    /// Walk to this point of the SLAM frame, `X,Z` metres (the target
    /// bearing then comes from it, steered around people and obstacles).
    #[arg(long, allow_hyphen_values = true)]
    pub goal: Option<String>,
    /// Read goal changes from this file or FIFO, one per line: `X Z`, `X,Z`
    /// or `none`.
    #[arg(long)]
    pub goals: Option<PathBuf>,
}

impl GoalArgs {
    /// The channel the runtime takes goals from, or None with neither option.
    pub fn open(&self) -> Result<Option<Goals>, String> {
        if self.goal.is_none() && self.goals.is_none() {
            return Ok(None);
        }
        let (tx, rx) = crossbeam_channel::bounded(QUEUE);
        if let Some(g) = &self.goal {
            let goal = parse(g)
                .map_err(|e| format!("--goal {g}: {e}"))?
                .ok_or_else(|| format!("--goal {g}: expected X,Z"))?;
            let _ = tx.send(Some(goal));
        }
        if let Some(path) = &self.goals {
            let meta = std::fs::metadata(path)
                .map_err(|e| format!("{}: cannot open: {e}", path.display()))?;
            let path = path.clone();
            let mut reader = if meta.is_file() {
                // The first goal is in place before the first frame; the
                // changes after it arrive as the app writes them.
                let file = std::fs::File::open(&path)
                    .map_err(|e| format!("{}: cannot open: {e}", path.display()))?;
                let mut r = GoalReader::new(file, &path);
                r.follow(&tx, true);
                Some(r)
            } else {
                None
            };
            let fifo = {
                use std::os::unix::fs::FileTypeExt;
                meta.file_type().is_fifo()
            };
            std::thread::Builder::new()
                .name("egonav-goals".into())
                .spawn(move || {
                    if let Some(r) = reader.as_mut() {
                        r.follow(&tx, false);
                        return;
                    }
                    // A FIFO or device: opened here (a FIFO's open waits for
                    // its writer), and a FIFO again after each writer closes.
                    let mut line = 0;
                    loop {
                        let file = match std::fs::File::open(&path) {
                            Ok(f) => f,
                            Err(e) => {
                                crate::log::error!("{}: cannot open: {e}", path.display());
                                return;
                            }
                        };
                        let mut r = GoalReader::new(file, &path);
                        r.line = line;
                        if !r.follow(&tx, false) || !fifo {
                            return;
                        }
                        line = r.line;
                    }
                })
                .map_err(|e| format!("goals: cannot start the reader: {e}"))?;
        }
        Ok(Some(rx))
    }
}

/// One line read: its text, or why it is a bad line.
pub type Line<'a> = Result<&'a str, &'static str>;

/// Reads goal lines of at most `MAX_LINE` bytes from one input.
pub struct GoalReader<R: Read> {
    input: BufReader<R>,
    name: String,
    /// Lines read so far (the next is `line + 1`).
    line: usize,
    bad: usize,
    buf: [u8; MAX_LINE],
}

impl<R: Read> GoalReader<R> {
    pub fn new(input: R, path: &Path) -> Self {
        GoalReader {
            input: BufReader::new(input),
            name: path.display().to_string(),
            line: 0,
            bad: 0,
            buf: [0; MAX_LINE],
        }
    }

    /// Bad lines seen so far.
    pub fn bad_lines(&self) -> usize {
        self.bad
    }

    /// The next line: Some(Ok(text)) or Some(Err(why)) for a bad one, None at the end.
    pub fn next_line(&mut self) -> std::io::Result<Option<Line<'_>>> {
        let (mut len, mut long, mut any) = (0usize, false, false);
        loop {
            let chunk = match self.input.fill_buf() {
                Ok(c) => c,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            };
            if chunk.is_empty() {
                if !any {
                    return Ok(None);
                }
                break;
            }
            any = true;
            let (take, end) = match chunk.iter().position(|&b| b == b'\n') {
                Some(i) => (i, true),
                None => (chunk.len(), false),
            };
            if !long && len + take <= MAX_LINE {
                self.buf[len..len + take].copy_from_slice(&chunk[..take]);
                len += take;
            } else {
                long = true;
            }
            self.input.consume(take + end as usize);
            if end {
                break;
            }
        }
        self.line += 1;
        if long {
            return Ok(Some(Err("longer than 256 bytes; skipped")));
        }
        Ok(Some(
            std::str::from_utf8(&self.buf[..len]).map_err(|_| "not UTF-8; skipped"),
        ))
    }

    /// Sends each good line's goal until the input ends (true) or the
    /// runtime is gone (false); with `first`, until one goal is sent.
    pub fn follow(&mut self, tx: &Sender<Option<[f32; 2]>>, first: bool) -> bool {
        loop {
            let goal = match self.next_line() {
                Ok(None) => return true,
                Err(e) => {
                    crate::log::warning!("{}: line {}: {e}", self.name, self.line + 1);
                    return true;
                }
                Ok(Some(Ok(text))) if text.trim().is_empty() => continue,
                Ok(Some(Ok(text))) => parse(text),
                Ok(Some(Err(why))) => Err(why.to_string()),
            };
            match goal {
                Ok(goal) => {
                    if tx.send(goal).is_err() {
                        return false;
                    }
                    if first {
                        return true;
                    }
                }
                Err(e) => {
                    self.bad += 1;
                    if self.bad <= REPORT {
                        crate::log::warning!(
                            "{}: line {}: {e}{}",
                            self.name,
                            self.line,
                            if self.bad == REPORT {
                                " (further bad lines are not reported)"
                            } else {
                                ""
                            }
                        );
                    }
                }
            }
        }
    }
}

/// `X Z`, `X,Z` (finite metres) or `none`.
pub fn parse(s: &str) -> Result<Option<[f32; 2]>, String> {
    let s = s.trim();
    if s.eq_ignore_ascii_case("none") {
        return Ok(None);
    }
    let mut it = s
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|p| !p.is_empty());
    let mut num = || -> Result<f32, String> {
        let p = it.next().ok_or("expected `X Z`, `X,Z` or `none`")?;
        match p.parse::<f32>() {
            Ok(v) if v.is_finite() && v.abs() <= 1e5 => Ok(v),
            _ => Err(format!("`{p}` is not a coordinate in metres")),
        }
    };
    let goal = [num()?, num()?];
    if it.next().is_some() {
        return Err("expected two numbers".into());
    }
    Ok(Some(goal))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goals_parse_or_name_the_problem() {
        assert_eq!(parse("1.5 -20"), Ok(Some([1.5, -20.0])));
        assert_eq!(parse(" 3,4 "), Ok(Some([3.0, 4.0])));
        assert_eq!(parse("NONE"), Ok(None));
        for bad in ["", "1", "1 2 3", "nan 2", "1 inf", "x 2", "1e9 0"] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_bad_line_changes_nothing_and_the_rest_go_through() {
        let (tx, rx) = crossbeam_channel::bounded(QUEUE);
        let text = "not a goal\n1 2\n\nnone\n3,4\n";
        let mut r = GoalReader::new(text.as_bytes(), Path::new("g"));
        assert!(r.follow(&tx, true));
        assert_eq!(rx.try_iter().collect::<Vec<_>>(), vec![Some([1.0, 2.0])]);
        assert!(r.follow(&tx, false));
        let rest: Vec<_> = rx.try_iter().collect();
        assert_eq!(rest, vec![None, Some([3.0, 4.0])]);
        assert_eq!(r.bad_lines(), 1);
    }

    /// `n` bytes of `b` without a newline, then `tail`, made as read.
    struct Long {
        left: u64,
        byte: u8,
        tail: &'static [u8],
    }

    impl Read for Long {
        fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
            if self.left > 0 {
                let n = (out.len() as u64).min(self.left) as usize;
                out[..n].fill(self.byte);
                self.left -= n as u64;
                return Ok(n);
            }
            let n = out.len().min(self.tail.len());
            out[..n].copy_from_slice(&self.tail[..n]);
            self.tail = &self.tail[n..];
            Ok(n)
        }
    }

    #[test]
    fn a_line_too_long_is_named_and_skipped_and_the_next_goal_counts() {
        let (tx, rx) = crossbeam_channel::bounded(QUEUE);
        // 64 MB without a newline (a `/dev/zero` would never end).
        let input = Long {
            left: 64 << 20,
            byte: 0,
            tail: b"\n1 2\n",
        };
        let mut r = GoalReader::new(input, Path::new("g"));
        assert!(matches!(
            r.next_line(),
            Ok(Some(Err("longer than 256 bytes; skipped")))
        ));
        assert!(r.follow(&tx, false));
        assert_eq!(rx.try_iter().collect::<Vec<_>>(), vec![Some([1.0, 2.0])]);
        // A line of exactly MAX_LINE bytes is still a line.
        let mut exact = vec![b' '; MAX_LINE - 3];
        exact.extend_from_slice(b"5 6\n");
        let mut r = GoalReader::new(&exact[..], Path::new("g"));
        assert!(r.follow(&tx, false));
        assert_eq!(rx.try_iter().collect::<Vec<_>>(), vec![Some([5.0, 6.0])]);
    }

    #[test]
    fn bytes_that_are_not_utf8_make_a_bad_line_not_the_end() {
        let (tx, rx) = crossbeam_channel::bounded(QUEUE);
        let text: &[u8] = b"1 2\n\xff\xfe 3\n4 5\n";
        let mut r = GoalReader::new(text, Path::new("g"));
        assert!(r.follow(&tx, false));
        let got: Vec<_> = rx.try_iter().collect();
        assert_eq!(got, vec![Some([1.0, 2.0]), Some([4.0, 5.0])]);
        assert_eq!(r.bad_lines(), 1);
    }
}
