//! A long synthetic walk seen by the sim's virtual camera, in memory or
//! streamed as a recording.

use std::f32::consts::TAU;

use egonav::frame::codec::RecordingWriter;
use egonav::frame::{Camera, Frame, Scene, TrackState};
use egonav::sim::camera::{Agent, Layout, Wearer, observe_people, render_maps};

use super::header;

/// A wearer walking a large loop at 1.2 m/s with two people walking alongside
/// ahead, and scene maps, for `seconds` at `fps`.
pub fn long_walk(seconds: f32, fps: u32) -> Vec<Frame> {
    let n = (seconds * fps as f32) as u64;
    (0..n).map(|k| long_walk_frame(k, fps)).collect()
}

/// Frame `k` of `long_walk` (for walks too long to hold in memory).
pub fn long_walk_frame(k: u64, fps: u32) -> Frame {
    let cam = Camera::default();
    let radius = 30.0f32;
    let layout = Layout {
        walls: vec![],
        pillars: vec![[0.0, 0.0, 1.0]],
    };
    let t_us = 5_000_000 + k * 1_000_000 / fps as u64;
    let t = (k as f32) / fps as f32;
    let ang = 1.2 * t / radius;
    let at = |a: f32, r: f32| (r * a.cos() - radius, r * a.sin());
    let (x, z) = at(ang, radius);
    let heading = -ang;
    let wearer = Wearer {
        x,
        z,
        heading,
        bob: 0.01 * (TAU * 1.8 * t).sin(),
    };
    let mut agents = Vec::new();
    for (id, lead, r) in [(1u32, 0.1f32, radius - 0.6), (2, 0.2, radius + 0.8)] {
        let (ax, az) = at(ang + lead, r);
        agents.push(Agent {
            id,
            x: ax,
            z: az,
            heading: -(ang + lead),
            phase: TAU * t,
            radius: 0.25,
        });
    }
    let pose = wearer.pose(TrackState::Tracking);
    let people = observe_people(&cam, &pose, &agents);
    let (sem, depth) = render_maps(&cam, &pose, &layout, &agents);
    Frame {
        t_us,
        pose,
        people,
        semantics: Scene::Map(sem),
        depth: Scene::Map(depth),
    }
}

/// `long_walk` as a recording's bytes, made frame by frame as they are read,
/// so an hour-long walk never sits in memory.
pub struct WalkReader {
    writer: RecordingWriter<Shared>,
    buf: Shared,
    pos: usize,
    k: u64,
    n: u64,
    fps: u32,
}

#[derive(Clone, Default)]
pub struct Shared(pub std::sync::Arc<std::sync::Mutex<Vec<u8>>>);

impl std::io::Write for Shared {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl WalkReader {
    pub fn new(seconds: f32, fps: u32) -> Self {
        let buf = Shared::default();
        let writer = RecordingWriter::new(buf.clone(), &header("soak: long walk")).expect("header");
        WalkReader {
            writer,
            buf,
            pos: 0,
            k: 0,
            n: (seconds * fps as f32) as u64,
            fps,
        }
    }
}

impl std::io::Read for WalkReader {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        loop {
            {
                let mut b = self.buf.0.lock().unwrap();
                if self.pos < b.len() {
                    let n = out.len().min(b.len() - self.pos);
                    out[..n].copy_from_slice(&b[self.pos..self.pos + n]);
                    self.pos += n;
                    if self.pos == b.len() {
                        b.clear();
                        self.pos = 0;
                    }
                    return Ok(n);
                }
            }
            if self.k == self.n {
                return Ok(0);
            }
            let f = long_walk_frame(self.k, self.fps);
            self.k += 1;
            self.writer
                .write_frame(&f)
                .map_err(|e| std::io::Error::other(e.to_string()))?;
        }
    }
}
