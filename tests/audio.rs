//! The audio renderer on shipped recordings and scripted bearings: the WAV
//! is well formed and as long as the walk, the beacon's left/right energy
//! follows the live bearing window by window, STOP's 5-pulse 700 Hz burst
//! sits centred at each STOP event, and non-directional sounds are centred.

use std::f32::consts::TAU;
use std::fs::File;
use std::io::{self, BufReader};
use std::path::Path;
use std::sync::{Arc, Mutex};

use egonav::config::Config;
use egonav::frame::codec::RecordingReader;
use egonav::guide::{CueEvent, CueState, Guide};
use egonav::output::audio::pan_gains;
use egonav::output::wav::{WavWriter, read_stereo};
use egonav::output::{AudioOut, AudioRenderer};
use egonav::output::{CueSink, Outputs};
use egonav::predict::cv::ConstantVelocity;
use egonav::runtime::{self, Clock, Mode, VirtualClock};

#[derive(Default)]
struct Log {
    events: Vec<CueEvent>,
    /// Every `advance`: time and the guide's live bearing.
    bearings: Vec<(u64, Option<f32>)>,
}

#[derive(Clone, Default)]
struct Probe(Arc<Mutex<Log>>);

impl CueSink for Probe {
    fn emit(&mut self, ev: &CueEvent) -> io::Result<()> {
        self.0.lock().unwrap().events.push(*ev);
        Ok(())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
    fn advance(&mut self, now: u64, guide: &Guide) -> io::Result<()> {
        self.0
            .lock()
            .unwrap()
            .bearings
            .push((now, guide.bearing_deg()));
        Ok(())
    }
}

struct Replayed {
    rate: u32,
    samples: Vec<i16>,
    log: Log,
    origin: u64,
}

fn replay(recording: &str) -> Replayed {
    let cfg = Config::load(Path::new("firmware-config/audio.toml")).unwrap();
    let a = cfg.output.audio.clone().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("walk.wav");
    let probe = Probe::default();
    let outs = Outputs::new().with_events(probe.clone()).with_audio(
        AudioRenderer::new(a.sample_rate, a.volume),
        WavWriter::create(&wav, a.sample_rate).unwrap(),
    );
    let file = BufReader::new(File::open(recording).unwrap());
    let reader = RecordingReader::open(file).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(VirtualClock::default());
    let (report, outs) = runtime::run(
        reader,
        recording.into(),
        &cfg,
        Box::new(ConstantVelocity),
        outs,
        clock,
        Mode::Replay,
    );
    assert!(report.sink_error.is_none(), "{:?}", report.sink_error);
    drop(outs);
    let bytes = std::fs::read(&wav).unwrap();
    let (rate, samples) = read_stereo(&bytes).expect("a 16-bit stereo WAV");
    let log = std::mem::take(&mut *probe.0.lock().unwrap());
    let origin = log.bearings[0].0;
    Replayed {
        rate,
        samples,
        log,
        origin,
    }
}

impl Replayed {
    fn index(&self, t: u64) -> usize {
        ((t - self.origin) as u128 * self.rate as u128 / 1_000_000) as usize
    }
    /// Left and right energy over [from, to).
    fn energy(&self, from: u64, to: u64) -> (f64, f64) {
        let (a, b) = (self.index(from), self.index(to).min(self.samples.len() / 2));
        let (mut l, mut r) = (0.0, 0.0);
        for i in a..b {
            l += (self.samples[2 * i] as f64).powi(2);
            r += (self.samples[2 * i + 1] as f64).powi(2);
        }
        (l, r)
    }
    /// Power of the mono mix at `freq` over [from, to) (Goertzel), per sample.
    fn tone(&self, freq: f32, from: u64, to: u64) -> f64 {
        let (a, b) = (self.index(from), self.index(to).min(self.samples.len() / 2));
        let w = TAU * freq / self.rate as f32;
        let c = 2.0 * w.cos() as f64;
        let (mut s1, mut s2) = (0.0f64, 0.0f64);
        for i in a..b {
            let x = (self.samples[2 * i] as f64 + self.samples[2 * i + 1] as f64) / 2.0;
            let s0 = x + c * s1 - s2;
            s2 = s1;
            s1 = s0;
        }
        let p = s1 * s1 + s2 * s2 - c * s1 * s2;
        p / ((b - a).max(1) as f64).powi(2)
    }
    fn state_at(&self, t: u64) -> CueState {
        let mut s = CueState::Fail;
        for e in &self.log.events {
            if e.t_us <= t {
                s = e.state;
            }
        }
        s
    }
}

/// Right-minus-left energy balance of the equal-power pan of `sin(bearing)`.
fn expected_balance(bearing_deg: f32) -> f64 {
    let (l, r) = pan_gains(bearing_deg.to_radians().sin());
    ((r * r - l * l) / (r * r + l * l)) as f64
}

#[test]
fn the_wav_covers_the_whole_walk() {
    let r = replay("sim-inputs/corridor.egr");
    let last = r.log.bearings.last().unwrap().0;
    assert_eq!(r.samples.len() / 2, r.index(last));
    assert!(r.samples.iter().any(|&s| s != 0));
}

#[test]
fn beacon_pan_follows_the_bearing_window_by_window() {
    let (mut checked, mut sided) = (0, 0);
    for rec in ["sim-inputs/corridor.egr", "sim-inputs/turn.egr"] {
        let r = replay(rec);
        let (first, last) = (r.origin, r.log.bearings.last().unwrap().0);
        // Samples up to an `advance` are rendered with the bearing the guide
        // gave at that call: the bearing in force for a slice ending at `t`.
        let bearing_for = |t: u64| {
            r.log
                .bearings
                .iter()
                .find(|(x, _)| *x >= t)
                .and_then(|(_, b)| *b)
        };
        let (win, slice) = (500_000u64, 5_000u64);
        let mut t = first;
        while t + win <= last {
            let (from, to) = (t, t + win);
            t += win;
            if !(from..to)
                .step_by(slice as usize)
                .all(|x| r.state_at(x).is_directional())
            {
                continue;
            }
            // Expected balance: each slice's energy panned by its bearing.
            let (mut want, mut total, mut bmin, mut bmax) = (0.0, 0.0, f32::MAX, f32::MIN);
            let mut k = from;
            while k < to {
                let (l, rr) = r.energy(k, k + slice);
                if l + rr > 0.0 {
                    let b = bearing_for(k + slice).expect("directional states have a bearing");
                    want += (l + rr) * expected_balance(b);
                    total += l + rr;
                    bmin = bmin.min(b);
                    bmax = bmax.max(b);
                }
                k += slice;
            }
            if total < 1e9 {
                continue;
            }
            let (l, rr) = r.energy(from, from + (to - from) / slice * slice);
            let got = (rr - l) / (rr + l);
            let want = want / total;
            assert!(
                (got - want).abs() < 0.01,
                "{rec}: window at {from}: bearing {bmin:.1}..{bmax:.1}°, balance {got:.3}, expected {want:.3}"
            );
            checked += 1;
            if bmin > 10.0 || bmax < -10.0 {
                assert_eq!(got > 0.0, bmin > 0.0, "{rec}: window at {from}: wrong side");
                assert!(got.abs() > 0.2, "{rec}: window at {from}: {got}");
                sided += 1;
            }
        }
    }
    assert!(checked >= 20, "{checked} windows checked");
    assert!(sided >= 1, "{sided} windows with a clear side");
}

#[test]
fn stop_burst_is_centred_700_hz_five_pulses_at_each_stop() {
    for rec in ["sim-inputs/corridor.egr", "sim-inputs/turn.egr"] {
        let r = replay(rec);
        let stops: Vec<u64> = r
            .log
            .events
            .iter()
            .filter(|e| e.state == CueState::Stop)
            .map(|e| e.t_us)
            .collect();
        assert!(!stops.is_empty(), "{rec}: no STOP");
        for &t in &stops {
            let burst = r.tone(700.0, t, t + 460_000);
            assert!(burst > 1e5, "{rec}: no 700 Hz at STOP {t}: {burst}");
            let other = r.tone(523.0, t, t + 460_000);
            assert!(burst > 10.0 * other, "{rec}: the burst is a 700 Hz tone");
            let before = r.tone(700.0, t.saturating_sub(300_000), t);
            assert!(before < burst / 100.0, "{rec}: 700 Hz before STOP {t}");
            // Centred: both channels identical through the burst.
            let (a, b) = (r.index(t), r.index(t + 460_000));
            for i in a..b {
                assert_eq!(r.samples[2 * i], r.samples[2 * i + 1], "{rec}: STOP panned");
            }
            // Five pulses: count rising edges of the envelope in 10 ms steps.
            let mut pulses = 0;
            let mut on = false;
            let step = r.rate as usize / 100;
            for k in 0..50 {
                let s = a + k * step;
                let e: f64 = (s..s + step)
                    .map(|i| (r.samples[2 * i] as f64).powi(2))
                    .sum();
                let now_on = e > 1e6;
                if now_on && !on {
                    pulses += 1;
                }
                on = now_on;
            }
            assert_eq!(pulses, 5, "{rec}: STOP at {t}");
        }
    }
}

struct Mem(Vec<i16>);

impl AudioOut for Mem {
    fn write(&mut self, s: &[i16]) -> io::Result<()> {
        self.0.extend_from_slice(s);
        Ok(())
    }
}

#[test]
fn balance_sweeps_with_a_scripted_bearing() {
    let rate = 16_000;
    let mut last = -2.0;
    for b in [-90.0f32, -60.0, -30.0, -10.0, 0.0, 10.0, 30.0, 60.0, 90.0] {
        let mut a = AudioRenderer::new(rate, 1.0);
        let mut out = Mem(Vec::new());
        a.on_event(0, CueState::Turn, Some(b), &mut out).unwrap();
        a.advance(1_000_000, Some(b), Some(1_000_000), &mut out)
            .unwrap();
        let (mut l, mut r) = (0.0f64, 0.0f64);
        for s in out.0.chunks_exact(2) {
            l += (s[0] as f64).powi(2);
            r += (s[1] as f64).powi(2);
        }
        let bal = (r - l) / (r + l);
        assert!((bal - expected_balance(b)).abs() < 0.01, "{b}: {bal}");
        assert!(bal > last, "balance grows with the bearing");
        last = bal;
        // Four beats a second in TURN.
        assert_eq!(out.0.len(), 2 * rate as usize);
    }
    assert!((expected_balance(90.0) - 1.0).abs() < 1e-6);
}

#[test]
fn uncertain_is_centred_and_14_db_below_on() {
    let rate = 16_000;
    let power = |state: CueState, b: f32| {
        let mut a = AudioRenderer::new(rate, 1.0);
        let mut out = Mem(Vec::new());
        a.on_event(0, state, Some(b), &mut out).unwrap();
        a.advance(1_000_000, Some(b), Some(1_000_000), &mut out)
            .unwrap();
        let mut peak_l = 0i32;
        let mut peak_r = 0i32;
        for s in out.0.chunks_exact(2) {
            peak_l = peak_l.max((s[0] as i32).abs());
            peak_r = peak_r.max((s[1] as i32).abs());
        }
        (peak_l, peak_r)
    };
    let (ul, ur) = power(CueState::Uncertain, 60.0);
    assert_eq!(ul, ur, "UNCERTAIN is centred whatever the bearing");
    let (ol, or) = power(CueState::On, 0.0);
    let db = 20.0 * ((ol.max(or)) as f64 / ul as f64).log10();
    assert!((db - 14.0).abs() < 1.0, "{db} dB");
}
