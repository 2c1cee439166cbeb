//! Fault injection for replays and tests (`egonav replay --faults SPEC`).
//!
//! Faults are applied where they happen on a board: frame faults to the
//! frames the camera stack sends (before decoding and validation see them,
//! so the boundary checks are what is tested), inference overruns inside the
//! predictor, and output faults inside the cue log. A spec is a comma
//! separated list of `KIND@START[+DURATION][:ARG]`, times in seconds from
//! the first frame:
//!
//! | kind | what | ARG |
//! |---|---|---|
//! | `drop` | every ARG-th frame in the span is lost (1: a burst) | count, default 1 |
//! | `stall` | the camera sends nothing in the span | |
//! | `nan`, `inf` | a field becomes NaN / +Inf | `position`, `orientation`, `keypoint`, `bbox` |
//! | `lost` | tracker lost in the span, then relocalised ARG m away | metres, default 2 |
//! | `back` | one frame at START stamped ARG s earlier | seconds, default 1 |
//! | `repeat` | one frame at START repeats the previous timestamp | |
//! | `jump` | the clock jumps ARG s forward from START on | seconds, default 5 |
//! | `reset` | the camera clock restarts at 0 at START | |
//! | `overrun` | each prediction in the span takes ARG ms longer | ms, default 100 |
//! | `log-error` | the cue log fails from START on | |
//! | `log-block` | each cue log write in the span blocks ARG ms | ms, default 200 |
//!
//! Disconnects of the live source are made by the feeder, not here (see
//! `docs/faults.md`).

use std::io::{self, Read};
use std::time::{Duration, Instant};

use crate::frame::codec::{Header, RecordingReader, RecordingWriter};
use crate::frame::{Frame, Micros, TrackState};
use crate::guide::{CueEvent, Guide};
use crate::output::CueSink;
use crate::predict::{ModelInput, Path, PredictError, Predictor};

/// The longest injected overrun, ms (30 frame budgets at 30 Hz).
pub const MAX_OVERRUN_MS: u32 = 1000;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    Drop(u32),
    Stall,
    NotFinite(Field, f32),
    Lost(f32),
    Back(f32),
    Repeat,
    Jump(f32),
    Reset,
    Overrun(u32),
    LogError,
    LogBlock(u32),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    Position,
    Orientation,
    Keypoint,
    Bbox,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fault {
    pub kind: Kind,
    /// Seconds from the first frame, and the span's length.
    pub start_s: f32,
    pub dur_s: f32,
}

impl Fault {
    fn covers(&self, t_s: f32) -> bool {
        t_s >= self.start_s && t_s < self.start_s + self.dur_s
    }
}

/// A parsed `--faults` spec.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Faults {
    pub faults: Vec<Fault>,
}

impl Faults {
    pub fn parse(spec: &str) -> Result<Faults, String> {
        let mut faults = Vec::new();
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            faults.push(parse_one(item).map_err(|e| format!("--faults `{item}`: {e}"))?);
        }
        Ok(Faults { faults })
    }

    /// The frames the camera would have sent under the frame faults; the
    /// original time of each frame sent.
    pub fn apply_to_frames(&self, frames: &mut Vec<Frame>) -> Vec<Micros> {
        let Some(t0) = frames.first().map(|f| f.t_us) else {
            return Vec::new();
        };
        let mut original = Vec::with_capacity(frames.len());
        let secs = |t: Micros| t.saturating_sub(t0) as f32 * 1e-6;
        let mut out = Vec::with_capacity(frames.len());
        let mut shift: i128 = 0;
        let mut offset_m = 0.0f32;
        let mut counts = vec![0u32; self.faults.len()];
        for mut f in frames.drain(..) {
            let t_s = secs(f.t_us);
            let mut keep = true;
            for (i, fault) in self.faults.iter().enumerate() {
                match fault.kind {
                    Kind::Drop(n) if fault.covers(t_s) => {
                        counts[i] += 1;
                        keep &= !counts[i].is_multiple_of(n.max(1));
                    }
                    Kind::Stall if fault.covers(t_s) => keep = false,
                    Kind::NotFinite(field, v) if fault.covers(t_s) => poison(&mut f, field, v),
                    Kind::Lost(m) => {
                        if fault.covers(t_s) {
                            f.pose.state = TrackState::Lost;
                        } else if t_s >= fault.start_s + fault.dur_s && counts[i] == 0 {
                            counts[i] = 1;
                            offset_m += m;
                        }
                    }
                    Kind::Jump(s) if t_s >= fault.start_s && counts[i] == 0 => {
                        counts[i] = 1;
                        shift += (s as f64 * 1e6) as i128;
                    }
                    Kind::Reset if t_s >= fault.start_s && counts[i] == 0 => {
                        counts[i] = 1;
                        shift = -(f.t_us as i128);
                    }
                    _ => {}
                }
            }
            f.pose.position[0] += offset_m;
            let raw = f.t_us;
            f.t_us = (f.t_us as i128 + shift).clamp(0, Micros::MAX as i128) as Micros;
            for (i, fault) in self.faults.iter().enumerate() {
                let first = counts[i] == 0 && t_s >= fault.start_s;
                match fault.kind {
                    Kind::Back(s) if first => {
                        counts[i] = 1;
                        f.t_us = f.t_us.saturating_sub((s as f64 * 1e6) as Micros);
                    }
                    Kind::Repeat if first => {
                        if let Some(p) = out.last().map(|p: &Frame| p.t_us) {
                            counts[i] = 1;
                            f.t_us = p;
                        }
                    }
                    _ => {}
                }
            }
            if keep {
                out.push(f);
                original.push(raw);
            }
        }
        *frames = out;
        original
    }

    /// A recording as the camera would have sent it under the frame faults,
    /// in memory, with its first frame's time and a note for the summary.
    #[allow(clippy::type_complexity)]
    pub fn apply_to_recording(
        &self,
        mut reader: RecordingReader<Box<dyn Read + Send>>,
    ) -> Result<(RecordingReader<Box<dyn Read + Send>>, Micros, String), String> {
        let header = reader.header().clone();
        let mut frames = Vec::new();
        let mut frame = Frame::empty();
        while reader.next_frame(&mut frame).map_err(|e| e.to_string())? {
            frames.push(frame.clone());
        }
        let t0 = frames.first().map_or(0, |f| f.t_us);
        let before = frames.len();
        self.apply_to_frames(&mut frames);
        let bytes = encode(&header, &frames)?;
        let r = RecordingReader::open(Box::new(io::Cursor::new(bytes)) as Box<dyn Read + Send>)
            .map_err(|e| e.to_string())?;
        let note = format!(
            "faults injected: {} ({} of {before} frames sent)",
            self.faults.len(),
            frames.len()
        );
        Ok((r, t0, note))
    }

    /// The predictor under the overrun faults (times from `t0_us`, the first frame).
    pub fn wrap_predictor(
        &self,
        inner: Box<dyn Predictor + Send>,
        t0_us: Micros,
    ) -> Box<dyn Predictor + Send> {
        let spans: Vec<_> = self
            .faults
            .iter()
            .filter_map(|f| match f.kind {
                Kind::Overrun(ms) => Some((*f, ms)),
                _ => None,
            })
            .collect();
        if spans.is_empty() {
            return inner;
        }
        Box::new(Overrun {
            inner,
            spans,
            t0_us,
        })
    }

    /// The cue log under the log faults.
    pub fn wrap_log<S: CueSink>(&self, inner: S, t0_us: Micros) -> FaultyLog<S> {
        FaultyLog {
            inner,
            faults: self
                .faults
                .iter()
                .copied()
                .filter(|f| matches!(f.kind, Kind::LogError | Kind::LogBlock(_)))
                .collect(),
            t0_us,
        }
    }
}

fn encode(header: &Header, frames: &[Frame]) -> Result<Vec<u8>, String> {
    let mut w = RecordingWriter::new(Vec::new(), header).map_err(|e| e.to_string())?;
    for f in frames {
        w.write_frame(f).map_err(|e| e.to_string())?;
    }
    w.finish().map_err(|e| e.to_string())
}

fn parse_one(item: &str) -> Result<Fault, String> {
    let (kind, rest) = item.split_once('@').ok_or("expected KIND@START")?;
    let (when, arg) = match rest.split_once(':') {
        Some((w, a)) => (w, Some(a)),
        None => (rest, None),
    };
    let (start, dur) = match when.split_once('+') {
        Some((s, d)) => (s, Some(d)),
        None => (when, None),
    };
    let num = |s: &str, what: &str, max: f32| -> Result<f32, String> {
        let v = s
            .parse::<f32>()
            .ok()
            .filter(|v| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| format!("{what} `{s}` is not a non-negative number"))?;
        if v > max {
            return Err(format!("{what} `{s}` is more than {max}"));
        }
        Ok(v)
    };
    // What each kind takes: a duration, an argument (and its bound).
    let (takes_dur, arg_max) = match kind {
        "drop" => (true, Some(1e6)),
        "stall" => (true, None),
        "nan" | "inf" => (true, Some(0.0)),
        "lost" => (true, Some(1e4)),
        "back" => (false, Some(3600.0)),
        "repeat" | "reset" | "log-error" => (false, None),
        // Further than any stall: the validator takes it as a reset.
        "jump" => (false, Some(1e6)),
        // A few frame budgets: an overrun is a slow prediction, not a hang.
        "overrun" => (true, Some(MAX_OVERRUN_MS as f32)),
        "log-block" => (true, Some(10_000.0)),
        _ => (true, Some(f32::MAX)),
    };
    if dur.is_some() && !takes_dur {
        return Err(format!("`{kind}` takes no duration (+SECONDS)"));
    }
    if arg.is_some() && arg_max.is_none() {
        return Err(format!("`{kind}` takes no argument (:ARG)"));
    }
    let start_s = num(start, "start", 86_400.0)?;
    let dur_s = dur.map(|d| num(d, "duration", 86_400.0)).transpose()?;
    let arg_num = |default: f32| {
        arg.map_or(Ok(default), |a| {
            num(a, "argument", arg_max.unwrap_or(f32::MAX))
        })
    };
    let spanned = |k: Kind, d: Option<f32>| -> Result<(Kind, f32), String> {
        d.map(|d| (k, d))
            .ok_or_else(|| "needs a duration: KIND@START+SECONDS".into())
    };
    let (kind, dur_s) = match kind {
        "drop" => spanned(Kind::Drop(arg_num(1.0)? as u32), dur_s)?,
        "stall" => spanned(Kind::Stall, dur_s)?,
        "nan" | "inf" => {
            let field = match arg.unwrap_or("position") {
                "position" => Field::Position,
                "orientation" => Field::Orientation,
                "keypoint" => Field::Keypoint,
                "bbox" => Field::Bbox,
                other => {
                    return Err(format!(
                        "unknown field `{other}` (position, orientation, keypoint, bbox)"
                    ));
                }
            };
            let v = if kind == "nan" {
                f32::NAN
            } else {
                f32::INFINITY
            };
            spanned(Kind::NotFinite(field, v), dur_s)?
        }
        "lost" => spanned(Kind::Lost(arg_num(2.0)?), dur_s)?,
        "back" => (Kind::Back(arg_num(1.0)?), 0.0),
        "repeat" => (Kind::Repeat, 0.0),
        "jump" => (Kind::Jump(arg_num(5.0)?), 0.0),
        "reset" => (Kind::Reset, 0.0),
        "overrun" => spanned(Kind::Overrun(arg_num(100.0)? as u32), dur_s)?,
        "log-error" => (Kind::LogError, f32::INFINITY),
        "log-block" => spanned(Kind::LogBlock(arg_num(200.0)? as u32), dur_s)?,
        other => return Err(format!("unknown fault `{other}`")),
    };
    Ok(Fault {
        kind,
        start_s,
        dur_s,
    })
}

fn poison(f: &mut Frame, field: Field, v: f32) {
    match field {
        Field::Position => f.pose.position[0] = v,
        Field::Orientation => f.pose.orientation[3] = v,
        Field::Keypoint => {
            if let Some(p) = f.people.first_mut() {
                p.keypoints[0].x = v;
            }
        }
        Field::Bbox => {
            if let Some(p) = f.people.first_mut() {
                p.bbox[2] = v;
            }
        }
    }
}

struct Overrun {
    inner: Box<dyn Predictor + Send>,
    spans: Vec<(Fault, u32)>,
    t0_us: Micros,
}

impl Predictor for Overrun {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn predict(&mut self, input: &ModelInput, out: &mut Path) -> Result<(), PredictError> {
        let t_s = input.t0_us.saturating_sub(self.t0_us) as f32 * 1e-6;
        let extra: u32 = self
            .spans
            .iter()
            .filter(|(f, _)| f.covers(t_s))
            .map(|(_, ms)| ms)
            .sum();
        let start = Instant::now();
        let r = self.inner.predict(input, out);
        // Busy, like a slow model, not asleep.
        while start.elapsed() < Duration::from_millis(u64::from(extra)) {
            std::hint::spin_loop();
        }
        r
    }
    fn describe(&self) -> String {
        self.inner.describe()
    }
}

/// The cue log with injected failures and blocking.
pub struct FaultyLog<S> {
    inner: S,
    faults: Vec<Fault>,
    t0_us: Micros,
}

impl<S: CueSink> CueSink for FaultyLog<S> {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()> {
        let t_s = ev.t_us.saturating_sub(self.t0_us) as f32 * 1e-6;
        for f in &self.faults {
            match f.kind {
                Kind::LogError if t_s >= f.start_s => {
                    return Err(io::Error::other("injected fault: log-error"));
                }
                Kind::LogBlock(ms) if f.covers(t_s) => {
                    std::thread::sleep(Duration::from_millis(u64::from(ms)))
                }
                _ => {}
            }
        }
        self.inner.emit(ev)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
    fn advance(&mut self, now: Micros, guide: &Guide) -> io::Result<()> {
        self.inner.advance(now, guide)
    }
    fn control(
        &mut self,
        now: Micros,
        action: crate::output::Action,
        guide: &Guide,
    ) -> io::Result<()> {
        self.inner.control(now, action, guide)
    }
}

/// One fault on one recording, replayed and checked (`fault_table`).
#[derive(Clone, Debug)]
pub struct Outcome {
    pub spec: String,
    pub recording: String,
    /// Seconds from the last accepted frame before the fault to FAIL, if FAIL came.
    pub fail_after_s: Option<f64>,
    /// Seconds from the fault's end to the next directional cue, if guidance resumed.
    pub resumed_after_s: Option<f64>,
    /// Seconds a directional state was on while the newest accepted frame
    /// was older than `fail_after_s` (stale input): must be zero.
    pub stale_directional_s: f64,
    pub rejected: u64,
    pub clock_resets: u32,
    pub output_failures: usize,
}

/// Collects cue events where the caller can read them after the run.
#[derive(Clone, Default)]
pub struct Collect(pub std::sync::Arc<std::sync::Mutex<Vec<CueEvent>>>);

impl CueSink for Collect {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()> {
        if let Ok(mut v) = self.0.lock() {
            v.push(*ev);
        }
        Ok(())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// Replays `frames` (a recording's, `header`) under `spec` with `predictor`
/// on the recorded clock, and measures what the wearer would have got.
pub fn outcome(
    recording: &str,
    header: &Header,
    frames: &[Frame],
    spec: &str,
    cfg: &crate::config::Config,
    predictor: Box<dyn Predictor + Send>,
) -> Result<Outcome, String> {
    use crate::frame::validate::Validator;
    use crate::output::Outputs;

    let faults = Faults::parse(spec)?;
    let t0 = frames.first().map_or(0, |f| f.t_us);
    let mut sent = frames.to_vec();
    let original = faults.apply_to_frames(&mut sent);
    let reader = RecordingReader::open(io::Cursor::new(encode(header, &sent)?))
        .map_err(|e| e.to_string())?;
    // The accepted frames' times on the stream's timeline, as the runtime's validator sees them.
    let mut v = Validator::new(&cfg.camera, &cfg.input).with_code_dim(header.code_dim as usize);
    let on_timeline: Vec<Option<Micros>> = sent
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let mut f = f.clone();
            v.check(i as u64, &mut f).ok().map(|_| f.t_us)
        })
        .collect();
    let accepted: Vec<Micros> = on_timeline.iter().flatten().copied().collect();
    let log = Collect::default();
    let outs = Outputs::new().with_events(faults.wrap_log(log.clone(), t0));
    let predictor = faults.wrap_predictor(predictor, t0);
    let clock: std::sync::Arc<dyn crate::runtime::Clock> =
        std::sync::Arc::new(crate::runtime::VirtualClock::default());
    let (report, outs) = crate::runtime::run(
        reader,
        recording.into(),
        cfg,
        predictor,
        outs,
        clock,
        crate::runtime::Mode::Replay,
    );
    let output_failures = outs.summary().failed.len();
    let events = log.0.lock().map(|v| v.clone()).unwrap_or_default();

    let start = faults
        .faults
        .iter()
        .map(|f| f.start_s)
        .fold(f32::INFINITY, f32::min);
    let end = faults
        .faults
        .iter()
        .map(|f| {
            if f.dur_s.is_finite() {
                f.start_s + f.dur_s
            } else {
                f.start_s
            }
        })
        .fold(0.0f32, f32::max);
    let fault_us = t0 + (start.max(0.0) as f64 * 1e6) as Micros;
    // The last frame accepted before the fault, and the first accepted at or after its end.
    let end_raw = t0 + (end as f64 * 1e6) as Micros;
    let last_good = original
        .iter()
        .zip(&on_timeline)
        .filter(|(o, _)| **o < fault_us)
        .filter_map(|(_, t)| *t)
        .max();
    let fail = events
        .iter()
        .find(|e| e.state == crate::guide::CueState::Fail && last_good.is_some_and(|g| e.t_us > g));
    let fail_after_s = match (fail, last_good) {
        (Some(e), Some(g)) => Some((e.t_us - g) as f64 / 1e6),
        _ => None,
    };
    let end_on_timeline = original
        .iter()
        .zip(&on_timeline)
        .filter(|(o, _)| **o >= end_raw)
        .find_map(|(_, t)| *t);
    // Zero when a direction was still (or again) on at the fault's end.
    let resumed_after_s = end_on_timeline.and_then(|e| {
        let on_at_end = events
            .iter()
            .rev()
            .find(|ev| ev.t_us <= e)
            .is_some_and(|ev| ev.state.is_directional());
        if on_at_end {
            return Some(0.0);
        }
        events
            .iter()
            .find(|ev| ev.t_us >= e && ev.state.is_directional())
            .map(|ev| (ev.t_us - e) as f64 / 1e6)
    });
    let stale_after = (cfg.cues.fail_after_s as f64 * 1e6) as Micros + 1_000;
    let mut stale_us = 0u64;
    let last_t = accepted.last().copied().unwrap_or(0);
    for (k, ev) in events.iter().enumerate() {
        if !ev.state.is_directional() {
            continue;
        }
        let until = events.get(k + 1).map_or(last_t, |n| n.t_us);
        // Inside [ev.t_us, until): time past `stale_after` since the newest accepted frame.
        let mut prev = accepted.iter().copied().filter(|&t| t <= ev.t_us).max();
        for &t in accepted
            .iter()
            .filter(|&&t| t > ev.t_us && t < until)
            .chain(std::iter::once(&until))
        {
            if let Some(p) = prev {
                let stale_from = (p + stale_after).max(ev.t_us);
                stale_us += t.saturating_sub(stale_from);
            }
            prev = Some(t);
        }
    }
    Ok(Outcome {
        spec: spec.into(),
        recording: recording.into(),
        fail_after_s,
        resumed_after_s,
        stale_directional_s: stale_us as f64 / 1e6,
        rejected: report.ingest.rejected,
        clock_resets: report.ingest.clock_resets,
        output_failures,
    })
}

/// The fault table of `docs/faults.md`: every fault class at 8 s into a
/// recording, and whether FAIL must come (`Some(true)`: no accepted frame,
/// or no prediction, for `fail_after_s`; a lost tracker makes frames that
/// cannot be predicted from), must not (`Some(false)`), or depends on the
/// scene (`None`: a NaN keypoint only hurts a frame with a person in it).
pub const TABLE: [(&str, Option<bool>); 17] = [
    ("drop@8+0.3", Some(false)),
    ("drop@8+3:2", Some(false)),
    ("stall@8+0.2", Some(false)),
    ("stall@8+2", Some(true)),
    ("stall@8+5", Some(true)),
    ("nan@8+2:position", Some(true)),
    ("inf@8+2:orientation", Some(true)),
    ("nan@8+2:keypoint", None),
    ("inf@8+2:bbox", None),
    ("lost@8+2:3", Some(true)),
    ("back@8:1", Some(false)),
    ("repeat@8", Some(false)),
    ("jump@8:3", Some(true)),
    ("jump@8:120", Some(true)),
    ("reset@8", Some(true)),
    ("overrun@8+1:60", Some(false)),
    ("log-error@8", None),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arguments_are_bounded_and_extra_ones_refused() {
        for (bad, why) in [
            ("overrun@5+1:1e30", "more than"),
            ("overrun@5+1:1001", "more than"),
            ("jump@5:1e30", "more than"),
            ("stall@5+2:3", "takes no argument"),
            ("reset@5+2", "takes no duration"),
            ("repeat@5:1", "takes no argument"),
            ("back@5+1", "takes no duration"),
            ("log-error@5:1", "takes no argument"),
            ("stall@1e30+1", "more than"),
        ] {
            let e = Faults::parse(bad).expect_err(bad);
            assert!(e.contains(why), "{bad}: {e}");
        }
        for good in [
            "overrun@5+1:1000",
            "jump@5:120",
            "stall@5+2",
            "reset@5",
            "nan@9+1:position",
        ] {
            Faults::parse(good).unwrap_or_else(|e| panic!("{good}: {e}"));
        }
    }
}
