//! The navigation app's goal: where the wearer wants to go, a point (x, z)
//! in the SLAM frame of the poses. It reaches the guide through a channel
//! the predict thread drains before each message (no allocation there), so
//! the goal can change while frames flow.
//!
//! Two edges: `--goal X,Z` (one goal for the whole run) and `--goals PATH`
//! (a file or FIFO the app writes, a line per change: `X Z`, `X,Z`, or
//! `none` to aim along the forecast again; the first goal is read before
//! the run starts, the rest as they come). A line that does not parse is
//! reported once, naming the file and line, and changes nothing: a goal the
//! device cannot read must not point the wearer anywhere new.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use crossbeam_channel::{Receiver, Sender};

/// Goal changes, in order (None: no goal).
pub type Goals = Receiver<Option<[f32; 2]>>;

/// Changes queued before the predict thread takes them.
const QUEUE: usize = 16;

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
            let file = std::fs::File::open(path)
                .map_err(|e| format!("{}: cannot open: {e}", path.display()))?;
            // The first goal is in place before the first frame; the
            // changes after it arrive as the app writes them.
            let mut lines = BufReader::new(file).lines().enumerate();
            follow(&mut lines, path, &tx, true);
            let path = path.clone();
            std::thread::Builder::new()
                .name("egonav-goals".into())
                .spawn(move || follow(&mut lines, &path, &tx, false))
                .map_err(|e| format!("goals: cannot start the reader: {e}"))?;
        }
        Ok(Some(rx))
    }
}

/// Numbered lines of the goals file.
type Lines<'a> = &'a mut dyn Iterator<Item = (usize, std::io::Result<String>)>;

/// Sends each good line's goal until the input ends or the runtime is
/// gone (with `first`: until one goal is sent).
fn follow(lines: Lines, path: &Path, tx: &Sender<Option<[f32; 2]>>, first: bool) {
    for (k, line) in lines {
        let line = match line {
            Ok(l) => l,
            Err(e) => {
                eprintln!("egonav: {}: line {}: {e}", path.display(), k + 1);
                return;
            }
        };
        if line.trim().is_empty() {
            continue;
        }
        match parse(&line) {
            Ok(goal) => {
                if tx.send(goal).is_err() || first {
                    return;
                }
            }
            Err(e) => eprintln!("egonav: {}: line {}: {e}", path.display(), k + 1),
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
        let mut lines = BufRead::lines(text.as_bytes()).enumerate();
        follow(&mut lines, Path::new("g"), &tx, true);
        assert_eq!(rx.try_iter().collect::<Vec<_>>(), vec![Some([1.0, 2.0])]);
        follow(&mut lines, Path::new("g"), &tx, false);
        let rest: Vec<_> = rx.try_iter().collect();
        assert_eq!(rest, vec![None, Some([3.0, 4.0])]);
    }
}
