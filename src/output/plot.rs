//! A picture of a replay: the walk top-down with every predicted path, the
//! cue state along the way in colour, and each prediction's latency, so a
//! person can see why each cue fired.
//!
//! It is a tee sink beside the wearer's outputs (`Tee(outputs, plot)`), seeing
//! the same events, frames and predictions. The recorder keeps fixed-capacity tables reserved at start-up (a push past
//! capacity is counted, not grown), so recording stays off the allocator on
//! the predict thread; the SVG text is built once, after the run.

use std::fmt::Write as _;
use std::io;
use std::time::Duration;

use nalgebra::{Isometry3, Point3};

use crate::frame::{Frame, Micros};
use crate::geom::{iso_of, iso_of7};
use crate::guide::{CueEvent, CueState};
use crate::output::CueSink;
use crate::predict::{MAX_PRED, ModelInput, Path};

#[derive(Clone, Copy, Debug)]
pub struct PredRecord {
    pub t_us: Micros,
    pub(crate) latency_us: u32,
    /// World x, z of the predicted poses (`len` used); empty when the predictor failed.
    pub(crate) pts: [[f32; 2]; MAX_PRED],
    pub len: u8,
}

pub struct PlotRecorder {
    poses: Vec<(Micros, [f32; 2])>,
    preds: Vec<PredRecord>,
    events: Vec<(Micros, CueState)>,
    world_now: Option<Isometry3<f32>>,
    pub dropped: u64,
}

impl CueSink for PlotRecorder {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()> {
        self.on_event(ev.t_us, ev.state);
        Ok(())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
    fn on_frame(&mut self, frame: &Frame) {
        PlotRecorder::on_frame(self, frame);
    }
    fn on_prediction(
        &mut self,
        t_us: Micros,
        input: &ModelInput,
        path: Option<&Path>,
        latency: Duration,
    ) {
        let us = latency.as_micros().min(u32::MAX as u128) as u32;
        PlotRecorder::on_prediction(self, t_us, input, path, us);
    }
}

impl PlotRecorder {
    /// Room for `seconds` of a 30 Hz walk with 2 Hz predictions.
    pub fn with_capacity_s(seconds: u32) -> Self {
        let s = seconds.max(1) as usize;
        PlotRecorder {
            poses: Vec::with_capacity(30 * s),
            preds: Vec::with_capacity(2 * s + 8),
            events: Vec::with_capacity(4 * s + 8),
            world_now: None,
            dropped: 0,
        }
    }

    fn keep<T>(v: &mut Vec<T>, x: T, dropped: &mut u64) {
        if v.len() < v.capacity() {
            v.push(x);
        } else {
            *dropped += 1;
        }
    }

    pub(crate) fn on_frame(&mut self, f: &Frame) {
        let iso = iso_of(&f.pose);
        let t = iso.translation.vector;
        if !(t.x.is_finite() && t.z.is_finite()) {
            return;
        }
        self.world_now = Some(iso);
        Self::keep(&mut self.poses, (f.t_us, [t.x, t.z]), &mut self.dropped);
    }

    pub(crate) fn on_event(&mut self, t_us: Micros, state: CueState) {
        Self::keep(&mut self.events, (t_us, state), &mut self.dropped);
    }

    pub(crate) fn on_prediction(
        &mut self,
        t_us: Micros,
        input: &ModelInput,
        path: Option<&Path>,
        latency_us: u32,
    ) {
        let mut rec = PredRecord {
            t_us,
            latency_us,
            pts: [[0.0; 2]; MAX_PRED],
            len: 0,
        };
        if let (Some(path), Some(world_now), Some(last)) =
            (path, self.world_now, input.observed().last())
        {
            // Path poses are relative to the first observed tick; the newest
            // tick is (about) where the wearer is now.
            let world_first = world_now * iso_of7(last).inverse();
            for (k, p) in path.poses().iter().enumerate() {
                let q = world_first * Point3::new(p[0], p[1], p[2]);
                if q.x.is_finite() && q.z.is_finite() {
                    rec.pts[k] = [q.x, q.z];
                    rec.len = (k + 1) as u8;
                } else {
                    break;
                }
            }
        }
        Self::keep(&mut self.preds, rec, &mut self.dropped);
    }

    pub fn predictions(&self) -> &[PredRecord] {
        &self.preds
    }

    fn state_at(&self, t: Micros) -> CueState {
        let mut s = CueState::Fail;
        for &(te, st) in &self.events {
            if te <= t {
                s = st;
            } else {
                break;
            }
        }
        s
    }

    /// Writes the SVG picture of the walk `name` to `path` (whole, then
    /// renamed); the line to say, or why it could not be written.
    pub fn write(&self, path: &std::path::Path, name: &str) -> Result<String, String> {
        crate::file::write_atomic(path, self.svg(name).as_bytes())
            .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
        Ok(format!(
            "plot: {} ({} predictions drawn)",
            path.display(),
            self.preds.len()
        ))
    }

    /// The SVG picture.
    pub(crate) fn svg(&self, title: &str) -> String {
        let (w, map_h, lat_h, pad) = (900.0f32, 640.0f32, 160.0f32, 40.0f32);
        let mut xs = (f32::INFINITY, f32::NEG_INFINITY);
        let mut zs = xs;
        let mut grow = |p: [f32; 2]| {
            xs = (xs.0.min(p[0]), xs.1.max(p[0]));
            zs = (zs.0.min(p[1]), zs.1.max(p[1]));
        };
        self.poses.iter().for_each(|&(_, p)| grow(p));
        for r in &self.preds {
            r.pts[..r.len as usize].iter().for_each(|&p| grow(p));
        }
        if !xs.0.is_finite() {
            xs = (-1.0, 1.0);
            zs = (-1.0, 1.0);
        }
        let span = (xs.1 - xs.0).max(zs.1 - zs.0).max(1.0);
        let scale = ((w - 2.0 * pad) / span).min((map_h - 2.0 * pad) / span);
        let cx = 0.5 * (xs.0 + xs.1);
        let cz = 0.5 * (zs.0 + zs.1);
        let px = |p: [f32; 2]| {
            (
                0.5 * w + (p[0] - cx) * scale,
                0.5 * map_h - (p[1] - cz) * scale,
            )
        };
        let total_h = map_h + lat_h + pad;
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{total_h}" viewBox="0 0 {w} {total_h}" font-family="sans-serif" font-size="12">"#
        );
        let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{pad}" y="20" font-size="14">{} — walk from above (x right, z forward), 1 m = {scale:.1} px</text>"#,
            escape(title)
        );
        // Scale bar: 1 m.
        let _ = writeln!(
            s,
            r#"<line x1="{pad}" y1="{y}" x2="{x2}" y2="{y}" stroke="black" stroke-width="2"/><text x="{pad}" y="{ty}">1 m</text>"#,
            y = map_h - 15.0,
            x2 = pad + scale,
            ty = map_h - 20.0
        );
        for r in &self.preds {
            if r.len == 0 {
                continue;
            }
            let col = colour(self.state_at(r.t_us));
            let start = self
                .poses
                .iter()
                .rev()
                .find(|(t, _)| *t <= r.t_us)
                .map(|&(_, p)| p);
            let _ = write!(
                s,
                r#"<polyline fill="none" stroke="{col}" stroke-opacity="0.45" stroke-width="1" points=""#
            );
            if let Some(p) = start {
                let (x, y) = px(p);
                let _ = write!(s, "{x:.1},{y:.1} ");
            }
            for &p in &r.pts[..r.len as usize] {
                let (x, y) = px(p);
                let _ = write!(s, "{x:.1},{y:.1} ");
            }
            let _ = writeln!(s, r#""/>"#);
        }
        for pair in self.poses.windows(2) {
            let (t, a) = pair[0];
            let (_, b) = pair[1];
            let (x1, y1) = px(a);
            let (x2, y2) = px(b);
            let col = colour(self.state_at(t));
            let _ = writeln!(
                s,
                r#"<line x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" stroke="{col}" stroke-width="4" stroke-linecap="round"/>"#
            );
        }
        let mut marks = 0;
        for &(t, st) in &self.events {
            if st != CueState::Stop && st != CueState::Fail && st != CueState::Uncertain {
                continue;
            }
            // Alternate label heights so neighbouring markers stay readable.
            let lift = 8.0 + 14.0 * (marks % 3) as f32;
            marks += 1;
            if let Some(&(_, p)) = self.poses.iter().rev().find(|(tp, _)| *tp <= t) {
                let (x, y) = px(p);
                let _ = writeln!(
                    s,
                    r#"<circle cx="{x:.1}" cy="{y:.1}" r="6" fill="none" stroke="{}" stroke-width="2"/><text x="{:.1}" y="{:.1}">{} {:.1} s</text>"#,
                    colour(st),
                    x + 8.0,
                    y - lift,
                    st.name(),
                    t as f64 / 1e6
                );
            }
        }
        // Legend.
        for (i, st) in CueState::ALL.iter().enumerate() {
            let y = 40.0 + 16.0 * i as f32;
            let _ = writeln!(
                s,
                r#"<rect x="{x}" y="{ry}" width="12" height="12" fill="{}"/><text x="{tx}" y="{y2}">{}</text>"#,
                colour(*st),
                st.name(),
                x = w - 120.0,
                ry = y - 10.0,
                tx = w - 102.0,
                y2 = y
            );
        }
        // Latency per prediction, on the frame clock.
        let t0 = self
            .poses
            .first()
            .map(|p| p.0)
            .or(self.preds.first().map(|r| r.t_us))
            .unwrap_or(0);
        let t1 = self
            .poses
            .last()
            .map(|p| p.0)
            .or(self.preds.last().map(|r| r.t_us))
            .unwrap_or(t0 + 1)
            .max(t0 + 1);
        let max_lat = self
            .preds
            .iter()
            .map(|r| r.latency_us)
            .max()
            .unwrap_or(1)
            .max(1);
        let top = map_h + 20.0;
        let tx =
            |t: Micros| pad + (t.saturating_sub(t0)) as f32 / (t1 - t0) as f32 * (w - 2.0 * pad);
        let _ = writeln!(
            s,
            r#"<text x="{pad}" y="{}">latency per prediction (window + predictor + cues), max {:.3} ms; band: cue state over time</text>"#,
            top - 4.0,
            max_lat as f64 / 1000.0
        );
        // The guide starts in FAIL before its first event.
        let first = self.events.first().map_or(t1, |e| e.0);
        let spans = std::iter::once((t0, CueState::Fail, first)).chain(
            self.events.iter().enumerate().map(|(i, &(t, st))| {
                let next = self.events.get(i + 1).map_or(t1, |e| e.0);
                (t, st, next)
            }),
        );
        for (t, st, next) in spans {
            if next <= t {
                continue;
            }
            let _ = writeln!(
                s,
                r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="8" fill="{}"/>"#,
                tx(t),
                top + lat_h - 8.0,
                (tx(next) - tx(t)).max(0.5),
                colour(st)
            );
        }
        for r in &self.preds {
            let h = (lat_h - 20.0) * r.latency_us as f32 / max_lat as f32;
            let _ = writeln!(
                s,
                r#"<line x1="{x:.1}" y1="{y1:.1}" x2="{x:.1}" y2="{y2:.1}" stroke="{}" stroke-width="2"/>"#,
                colour(self.state_at(r.t_us)),
                x = tx(r.t_us),
                y1 = top + lat_h - 10.0,
                y2 = top + lat_h - 10.0 - h
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="{pad}" y="{}">{:.1} s</text><text x="{}" y="{}" text-anchor="end">{:.1} s</text>"#,
            top + lat_h + 14.0,
            t0 as f64 / 1e6,
            w - pad,
            top + lat_h + 14.0,
            t1 as f64 / 1e6
        );
        s.push_str("</svg>\n");
        s
    }
}

/// One colour per state (red alarms, grey unknowns, greens to blues by zone).
pub(crate) fn colour(s: CueState) -> &'static str {
    match s {
        CueState::Fail => "#7f7f7f",
        CueState::Stop => "#d62728",
        CueState::Uncertain => "#bcbd22",
        CueState::Wait => "#9467bd",
        CueState::On => "#2ca02c",
        CueState::Bear => "#17becf",
        CueState::Turn => "#1f77b4",
        CueState::Back => "#ff7f0e",
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
