//! An egocentric benchmark from real bird's-eye-view ETH/UCY trajectories:
//! every pedestrian with a long enough walking track is the camera wearer in
//! turn, seen through the same virtual chest camera and sample builder as the
//! synthetic world, so real human motion comes with all of the paper's inputs.
//! It sees the world only through `sim::camera`; it must not import `train`.
//! The same rendering makes camera-rate walks for `egonav replay`
//! ([`walk_frames`]) and serves TrajNet (`super::trajnet`). Headings are
//! causal ([`headings`], `docs/real-data.md`): nothing observed uses the future.
//!
//! Coordinates: an ETH/UCY world point `(x, y)` on the ground plane is the
//! project's floor point `(x, z) = (x, y)`, with "up" mapped to camera −y.
//! That is a proper rotation (no mirror): walking from +y towards +x is a
//! right turn in both frames, so headings keep their sign convention
//! (positive to the right of +z).
//!
//! Time: tracks are linearly resampled onto the absolute 2 Hz grid using the
//! true step length (0.4 s per 10 frame ids, but about 0.667 s for
//! `biwi_eth*`, whose 0.4 s annotation was re-interpolated onto a 10-id grid).
//! Samples come from ticks at exactly the grid times, so the runtime window
//! takes every tick from one frame without interpolation.
//!
//! Against the bird's-eye constant-velocity reference (`docs/real-data.md`): the
//! egocentric poses are the world track in the first pose's frame, a rigid
//! motion, so a window's CV errors are the same; the windows differ a little.
//! Every person shares one absolute grid (the camera must see everyone at the
//! same instants), where the reference starts each track's grid at its first
//! annotation, so a track starting between ticks loses up to one tick (eth
//! 3,835 windows against 3,953); tracks are also split at gaps of more than
//! 1.5 steps. Scene geometry comes from `obstacles_world.txt` alone
//! (`map.png` and `H.txt` are image-space views of the same obstacles).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::build::{BuildConfig, BuildStats, Origin, SampleBuilder};
use super::format::{DataError, DatasetWriter, FileHeader, Manifest, SplitEntry, VERSION};
use super::{
    CODE_DIM, Sample, SceneForm, SceneSeq, Snapshot, SnapshotPerson, Split, T_OBS, T_PRED, TICK_HZ,
};
use crate::frame::{Camera, Frame, Scene, SemanticClass, TrackState};
use crate::sim::camera::{
    Agent, Layout, Wearer, observe_people, observe_people_occluded, render_maps,
};

pub(crate) const GENERATOR: &str = "egonav-eth-ucy 2";
/// Seconds per annotation step (10 frame ids) in the ETH/UCY files.
pub(crate) const STEP_S: f64 = 0.4;
/// `biwi_eth*`: the 6-id, 0.4 s annotation stretched onto a 10-id grid.
pub(crate) const ETH_STEP_S: f64 = 0.4 * 10.0 / 6.0;
/// Body radius of every pedestrian (the datasets give only centre points).
pub(crate) const BODY_RADIUS: f32 = 0.25;
/// Below this speed (m/s) a heading from velocity is noise; the last one is kept.
pub(crate) const MIN_HEADING_SPEED: f32 = 0.2;
/// Below this median speed (m/s) a track stands more than it walks.
pub(crate) const WALKING_SPEED: f32 = 0.3;
/// Same gait length as the synthetic world, so skeletons swing alike.
const STRIDE_M: f32 = 1.4;
/// People further away are neither seen nor kept in the ground truth.
const VIEW_RANGE_M: f32 = 26.0;

mod parse;
use parse::err;
pub use parse::*;

#[derive(Clone, Debug)]
pub struct ConvertConfig {
    pub camera: Camera,
    pub occlusion: bool,
    /// A sample every `stride` ticks of a wearer's track.
    pub stride: usize,
    /// Render semantic and depth maps (the slow part).
    pub maps: bool,
    /// `Meta::source` and the manifest's source (`eth-ucy`, `trajnet`).
    pub source: String,
    /// A track whose median speed (m/s) is below this is never the wearer
    /// (it is still seen by the others' cameras); 0 keeps every track.
    pub min_wearer_speed: f32,
    /// A track whose median speed is above this (running, cycling) is never
    /// the wearer; infinite keeps every track.
    pub max_wearer_speed: f32,
    /// Appended to the settings line of files and manifests (licences).
    pub note: String,
}

impl Default for ConvertConfig {
    fn default() -> Self {
        ConvertConfig {
            camera: Camera::default(),
            occlusion: true,
            stride: 1,
            maps: true,
            source: "eth-ucy".into(),
            min_wearer_speed: 0.0,
            max_wearer_speed: f32::INFINITY,
            note: String::new(),
        }
    }
}

pub(crate) fn settings(cfg: &ConvertConfig) -> String {
    let mut s = format!(
        "tick_hz={} stride={} occlusion={} maps={} body_radius={BODY_RADIUS} eth_step_s={ETH_STEP_S:.4} step_s={STEP_S} headings=causal wearer_speed={}..{}",
        TICK_HZ, cfg.stride, cfg.occlusion, cfg.maps, cfg.min_wearer_speed, cfg.max_wearer_speed
    );
    if !cfg.note.is_empty() {
        s.push(' ');
        s.push_str(&cfg.note);
    }
    s
}

/// Every track resampled to one grid (`tick_s` apart: the 2 Hz ticks for
/// samples, the camera rate for recordings), with causal headings and gait phases.
struct Prepared {
    tick_s: f64,
    tracks: Vec<TickTrack>,
    heading: Vec<Vec<Option<f32>>>,
    phase: Vec<Vec<f32>>,
}

fn prepare(rec: &Recording, tick_s: f64) -> Prepared {
    let tracks = resample(rec, tick_s);
    let heading = tracks
        .iter()
        .map(|t| headings(&t.pos, tick_s as f32))
        .collect();
    let phase = tracks
        .iter()
        .map(|t| {
            let mut walked = 0.0f32;
            let mut out = Vec::with_capacity(t.pos.len());
            for (i, p) in t.pos.iter().enumerate() {
                if i > 0 {
                    let q = t.pos[i - 1];
                    walked += ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                }
                // Each pedestrian starts at its own gait phase.
                out.push(
                    (std::f32::consts::TAU * walked / STRIDE_M + t.id as f32)
                        % std::f32::consts::TAU,
                );
            }
            out
        })
        .collect();
    Prepared {
        tick_s,
        tracks,
        heading,
        phase,
    }
}

impl Prepared {
    /// Grid point k on the frame clock (1 s offset keeps the clock above 0).
    fn t_us(&self, k: i64) -> u64 {
        1_000_000 + (k.max(0) as f64 * self.tick_s * 1e6).round() as u64
    }

    /// Index of track w's first sample with a heading: where it can start
    /// as the wearer (before it, its orientation would need the future).
    fn first_heading(&self, w: usize) -> Option<usize> {
        self.heading[w].iter().position(|h| h.is_some())
    }

    /// Track w can be the wearer: walking, long enough from its first heading.
    fn wearer_start(&self, w: usize, need: usize, cfg: &ConvertConfig) -> Option<usize> {
        let first = self.first_heading(w)?;
        let t = &self.tracks[w];
        let v = median_speed(&t.pos, self.tick_s as f32);
        (t.pos.len() - first >= need && v >= cfg.min_wearer_speed && v <= cfg.max_wearer_speed)
            .then_some(first)
    }
}

/// Median speed (m/s) over a track's steps, 0 for a single position.
pub(crate) fn median_speed(pos: &[[f32; 2]], dt: f32) -> f32 {
    let mut v: Vec<f32> = pos
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) / dt)
        .collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

/// Why the tracks of a recording were or were not the wearer.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct WearerCount {
    /// Tracks of ≥ T_OBS + T_PRED ticks.
    pub long: u64,
    /// Of those, never walking (no heading) or too short from their first heading.
    pub no_start: u64,
    /// Of the rest, below `min_wearer_speed`.
    pub slow: u64,
    /// Of the rest, above `max_wearer_speed`.
    pub fast: u64,
}

/// Counts the tracks [`recording_samples`] takes and leaves as wearers.
pub(crate) fn wearer_count(rec: &Recording, cfg: &ConvertConfig) -> WearerCount {
    let p = prepare(rec, 1.0 / TICK_HZ as f64);
    let need = T_OBS + T_PRED;
    let none = ConvertConfig {
        min_wearer_speed: 0.0,
        max_wearer_speed: f32::INFINITY,
        ..cfg.clone()
    };
    let not_slow = ConvertConfig {
        max_wearer_speed: f32::INFINITY,
        ..cfg.clone()
    };
    let mut c = WearerCount::default();
    for (w, t) in p.tracks.iter().enumerate() {
        if t.pos.len() < need {
            continue;
        }
        c.long += 1;
        if p.wearer_start(w, need, &none).is_none() {
            c.no_start += 1;
        } else if p.wearer_start(w, need, &not_slow).is_none() {
            c.slow += 1;
        } else if p.wearer_start(w, need, cfg).is_none() {
            c.fast += 1;
        }
    }
    c
}

/// The samples of one recording: every walking track of ≥ T_OBS + T_PRED
/// ticks from its first heading is the wearer in turn, from that heading on
/// (a wearer standing at the start begins when it first walks).
/// `episode_base` makes `Meta::episode` unique across recordings (episode =
/// base + track id).
pub(crate) fn recording_samples(
    rec: &Recording,
    geo: &SceneGeometry,
    cfg: &ConvertConfig,
    split: Split,
    episode_base: u64,
    out: &mut Vec<Sample>,
) -> BuildStats {
    let p = prepare(rec, 1.0 / TICK_HZ as f64);
    let mut stats = BuildStats::default();
    let need = T_OBS + T_PRED;
    let statics = (geo.layout.walls.clone(), geo.layout.pillars.clone());
    for (w, track) in p.tracks.iter().enumerate() {
        let Some(first) = p.wearer_start(w, need, cfg) else {
            continue;
        };
        let origin = Origin {
            source: cfg.source.clone(),
            scene: rec.base_name().to_string(),
            episode: episode_base + track.id as u64,
            split,
        };
        let bcfg = BuildConfig {
            stride: cfg.stride,
            ..BuildConfig::default()
        };
        let mut b = SampleBuilder::new(bcfg, origin, statics.clone());
        for i in first..track.pos.len() {
            if let Some((frame, snap)) = frame_at(&p, w, i, geo, cfg) {
                b.push(&frame, Some(&snap), out);
            }
        }
        b.close(out);
        let s = &b.stats;
        stats.frames += s.frames;
        stats.observations += s.observations;
        stats.samples += s.samples;
        stats.cut_short += s.cut_short;
        stats.mismatches += s.mismatches;
    }
    stats
}

/// The camera frame and ground truth of wearer track `w` at its i-th grid
/// point; None before the wearer's first heading.
fn frame_at(
    p: &Prepared,
    w: usize,
    i: usize,
    geo: &SceneGeometry,
    cfg: &ConvertConfig,
) -> Option<(Frame, Snapshot)> {
    let track = &p.tracks[w];
    let (pos, heading) = (*track.pos.get(i)?, p.heading[w][i]?);
    let k = track.k0 + i as i64;
    let phase = p.phase[w][i];
    // The same chest sway and bob as the synthetic wearer.
    let wearer = Wearer {
        x: pos[0],
        z: pos[1],
        heading: heading + 0.02 * phase.sin(),
        bob: 0.015 * (2.0 * phase).sin(),
    };
    let pose = wearer.pose(TrackState::Tracking);
    let mut agents = Vec::new();
    let mut people = Vec::new();
    for (j, t) in p.tracks.iter().enumerate() {
        if j == w {
            continue;
        }
        let Some(q) = t.at(k) else { continue };
        if (q[0] - pos[0]).hypot(q[1] - pos[1]) > VIEW_RANGE_M {
            continue;
        }
        let ti = (k - t.k0) as usize;
        agents.push(Agent {
            id: t.id,
            x: q[0],
            z: q[1],
            // Not yet walking: facing the wearer, a guess that needs only the present.
            heading: p.heading[j][ti].unwrap_or_else(|| (pos[0] - q[0]).atan2(pos[1] - q[1])),
            phase: p.phase[j][ti],
            radius: BODY_RADIUS,
        });
        people.push(SnapshotPerson {
            id: t.id,
            pos: q,
            radius: BODY_RADIUS,
        });
    }
    let cam = &cfg.camera;
    let seen = if cfg.occlusion {
        observe_people_occluded(cam, &pose, &agents, &geo.layout)
    } else {
        observe_people(cam, &pose, &agents)
    };
    let (semantics, depth) = if cfg.maps {
        let (s, d) = render_maps(cam, &pose, &geo.layout, &agents);
        (Scene::Map(s), Scene::Map(d))
    } else {
        (Scene::Absent, Scene::Absent)
    };
    let frame = Frame {
        t_us: p.t_us(k),
        pose,
        people: seen,
        semantics,
        depth,
    };
    let snap = Snapshot {
        wearer: [pos[0], pos[1], heading],
        wearer_radius: BODY_RADIUS,
        people,
        goal: None,
    };
    Some((frame, snap))
}

/// A wearer chosen for a camera-rate walk: the track, its pedestrian id and
/// how long it walks (s) from its first heading.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct WalkChoice {
    pub track: usize,
    pub ped: u32,
    pub seconds: f64,
}

/// The `n` longest walks of at least `min_s` seconds from their first
/// heading and a median speed of at least [`WALKING_SPEED`] (zara2's
/// longest tracks stand at a shop window for minutes), one per pedestrian,
/// longest first (ties by pedestrian id), on the `fps` grid: deterministic
/// for a file.
pub(crate) fn choose_walkers(rec: &Recording, fps: f64, n: usize, min_s: f64) -> Vec<WalkChoice> {
    let p = prepare(rec, 1.0 / fps);
    let mut v: Vec<WalkChoice> = (0..p.tracks.len())
        .filter_map(|w| {
            let first = p.first_heading(w)?;
            let t = &p.tracks[w];
            let seconds = (t.pos.len() - 1 - first) as f64 / fps;
            let walking = median_speed(&t.pos, (1.0 / fps) as f32) >= WALKING_SPEED;
            (seconds >= min_s && walking).then_some(WalkChoice {
                track: w,
                ped: p.tracks[w].ped,
                seconds,
            })
        })
        .collect();
    v.sort_by(|a, b| b.seconds.total_cmp(&a.seconds).then(a.ped.cmp(&b.ped)));
    let mut seen = std::collections::BTreeSet::new();
    v.retain(|c| seen.insert(c.ped));
    v.truncate(n);
    v
}

/// Camera-rate frames of one real pedestrian as the wearer (a choice of
/// [`choose_walkers`] at the same `fps`): every track linearly interpolated
/// between its annotations, rendered as the samples are, from the wearer's
/// first heading for at most `max_s` seconds (0: the whole track).
pub(crate) fn walk_frames(
    rec: &Recording,
    geo: &SceneGeometry,
    cfg: &ConvertConfig,
    fps: f64,
    track: usize,
    max_s: f64,
) -> Vec<Frame> {
    let p = prepare(rec, 1.0 / fps);
    let Some(first) = p.tracks.get(track).and_then(|_| p.first_heading(track)) else {
        return Vec::new();
    };
    let mut end = p.tracks[track].pos.len();
    if max_s > 0.0 {
        end = end.min(first + (max_s * fps).round() as usize + 1);
    }
    (first..end)
        .filter_map(|i| frame_at(&p, track, i, geo, cfg).map(|(f, _)| f))
        .collect()
}

/// Constant-velocity ADE and FDE (m) of a sample, on the floor plane: the
/// velocity of the last two observed ticks continued in a straight line (the
/// reference protocol of `docs/real-data.md`).
pub(crate) fn cv_errors(s: &Sample) -> Option<(f32, f32)> {
    let n = s.t_obs();
    if n < 2 || s.t_pred() == 0 {
        return None;
    }
    let xz = |p: &crate::predict::Pose7| [p[0], p[2]];
    let (a, b) = (xz(&s.poses[n - 2]), xz(&s.poses[n - 1]));
    let v = [b[0] - a[0], b[1] - a[1]];
    let mut sum = 0.0;
    let mut last = 0.0;
    for (i, f) in s.future().iter().enumerate() {
        let m = (i + 1) as f32;
        let g = xz(f);
        last = (b[0] + m * v[0] - g[0]).hypot(b[1] + m * v[1] - g[1]);
        sum += last;
    }
    Some((sum / s.t_pred() as f32, last))
}

/// What a split holds, for the converter's report.
#[derive(Clone, Debug, Default)]
pub struct Coverage {
    pub samples: u64,
    /// Samples with at least one person seen at some observed tick.
    pub with_people: u64,
    /// Person slots summed over samples (mean = people_slots / samples).
    pub(crate) people_slots: u64,
    /// Observed (slot, tick) pairs with a detection, over all slots' ticks.
    pub(crate) seen_ticks: u64,
    pub(crate) slot_ticks: u64,
    pub(crate) semantics_maps: u64,
    pub(crate) depth_maps: u64,
    pub truth: u64,
    /// Semantic cells per class (floor, wall, obstacle, person, other).
    pub classes: [u64; SemanticClass::COUNT as usize],
    /// Depth cells with a hit.
    pub(crate) depth_hits: u64,
    pub(crate) depth_cells: u64,
    pub(crate) cv_ade_sum: f64,
    pub(crate) cv_fde_sum: f64,
    pub(crate) cv_n: u64,
    pub(crate) per_recording: BTreeMap<String, u64>,
}

impl Coverage {
    pub(crate) fn add(&mut self, s: &Sample) {
        self.samples += 1;
        *self.per_recording.entry(s.meta.scene.clone()).or_default() += 1;
        let mut any = false;
        for t in &s.people {
            self.people_slots += 1;
            for o in &t.obs {
                self.slot_ticks += 1;
                if o.is_some() {
                    self.seen_ticks += 1;
                    any = true;
                }
            }
        }
        self.with_people += any as u64;
        if let SceneSeq::Maps(m) = &s.semantics {
            self.semantics_maps += 1;
            for c in m.iter().flat_map(|m| m.cells.iter()) {
                if let Some(n) = self.classes.get_mut(*c as usize) {
                    *n += 1;
                }
            }
        }
        if let SceneSeq::Maps(m) = &s.depth {
            self.depth_maps += 1;
            for c in m.iter().flat_map(|m| m.cells.iter()) {
                self.depth_cells += 1;
                self.depth_hits += (*c != crate::frame::DEPTH_NONE) as u64;
            }
        }
        self.truth += s.truth.is_some() as u64;
        if let Some((a, f)) = cv_errors(s) {
            self.cv_ade_sum += a as f64;
            self.cv_fde_sum += f as f64;
            self.cv_n += 1;
        }
    }

    pub(crate) fn cv(&self) -> Option<(f64, f64)> {
        (self.cv_n > 0).then(|| {
            (
                self.cv_ade_sum / self.cv_n as f64,
                self.cv_fde_sum / self.cv_n as f64,
            )
        })
    }

    pub(crate) fn report(&self) -> String {
        let pct = |a: u64, b: u64| {
            if b == 0 {
                0.0
            } else {
                100.0 * a as f64 / b as f64
            }
        };
        let cells: u64 = self.classes.iter().sum();
        let names = ["floor", "wall", "obstacle", "person", "other"];
        let classes: Vec<String> = names
            .iter()
            .zip(&self.classes)
            .map(|(n, c)| format!("{n} {:.1}%", pct(*c, cells)))
            .collect();
        let recs: Vec<String> = self
            .per_recording
            .iter()
            .map(|(r, n)| format!("{r} {n}"))
            .collect();
        format!(
            "{} samples ({}); people seen in {:.1}% of samples, {:.2} slots per sample, {:.1}% of slot ticks detected; semantics maps {:.0}%, depth maps {:.0}% ({:.1}% cells with a hit), truth {:.0}%; semantic cells: {}",
            self.samples,
            recs.join(", "),
            pct(self.with_people, self.samples),
            if self.samples == 0 {
                0.0
            } else {
                self.people_slots as f64 / self.samples as f64
            },
            pct(self.seen_ticks, self.slot_ticks),
            pct(self.semantics_maps, self.samples),
            pct(self.depth_maps, self.samples),
            pct(self.depth_hits, self.depth_cells),
            pct(self.truth, self.samples),
            classes.join(", ")
        )
    }
}

/// The reference constant-velocity figures of `docs/real-data.md` (ADE, FDE, windows)
/// on each scene's test recording, tracks resampled to 0.5 s ticks.
pub(crate) fn reference_cv(scene: &str) -> Option<(f64, f64, u64)> {
    match scene {
        "eth" => Some((0.364, 0.712, 3_953)),
        "hotel" => Some((0.262, 0.494, 2_144)),
        "zara1" => Some((0.306, 0.631, 2_760)),
        "zara2" => Some((0.256, 0.539, 5_902)),
        _ => None,
    }
}

/// The parts of a leave-one-scene-out folder: (folder, written as, split in files).
/// The dataset `Split` has no validation value, so `val/` is written as a
/// dataset of its own in `OUT/<scene>/val/` whose single split is `train`.
pub(crate) const PARTS: [(&str, Split); 3] = [
    ("train", Split::Train),
    ("val", Split::Train),
    ("test", Split::Test),
];

/// What converting one part (train, val or test) of a scene made.
#[derive(Clone, Debug, Default)]
pub struct PartReport {
    pub part: String,
    pub files: Vec<String>,
    pub coverage: Coverage,
    pub build: BuildStats,
    /// Tracks that gave at least one sample (each is an episode).
    pub wearers: u64,
    pub bytes: u64,
    /// Per recording, in file order.
    pub recordings: Vec<RecordingReport>,
}

/// What one recording of a part gave.
#[derive(Clone, Debug, Default)]
pub struct RecordingReport {
    pub name: String,
    pub coverage: Coverage,
    pub wearers: u64,
    pub tracks: WearerCount,
}

/// The trajectory files of `DATA/<scene>/<part>/`, sorted (so output is deterministic).
pub(crate) fn part_files(data: &Path, scene: &str, part: &str) -> Result<Vec<PathBuf>, EthError> {
    let dir = data.join(scene).join(part);
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let rd = std::fs::read_dir(&dir)
        .map_err(|e| err(&dir.display().to_string(), None, e.to_string()))?;
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "txt"))
        .collect();
    v.sort();
    Ok(v)
}

fn header(split: Split, cfg: &ConvertConfig, scenes: Vec<String>, part: &str) -> FileHeader {
    FileHeader {
        source: cfg.source.clone(),
        split,
        generator: GENERATOR.into(),
        seed: None,
        settings: format!("part={part} {}", settings(cfg)),
        t_obs: T_OBS as u8,
        t_pred: T_PRED as u8,
        tick_hz: TICK_HZ,
        code_dim: CODE_DIM as u16,
        semantics: if cfg.maps {
            SceneForm::Maps
        } else {
            SceneForm::Absent
        },
        depth: if cfg.maps {
            SceneForm::Maps
        } else {
            SceneForm::Absent
        },
        people: true,
        truth: true,
        scenes,
    }
}

/// Geometry for a recording, cached per map folder; a recording with no
/// known map folder (or a folder without obstacles) gets an empty scene.
fn geometry<'a>(
    data: &Path,
    file: &str,
    cache: &'a mut BTreeMap<String, SceneGeometry>,
) -> Result<&'a SceneGeometry, EthError> {
    let key = map_dir_for(file).unwrap_or("").to_string();
    if !cache.contains_key(&key) {
        let path = data.join("maps").join(&key).join("obstacles_world.txt");
        let g = if !key.is_empty() && path.is_file() {
            parse_obstacles(&path)?
        } else {
            SceneGeometry::default()
        };
        cache.insert(key.clone(), g);
    }
    Ok(&cache[&key])
}

/// Writes the samples of `recs` (each with its scene geometry and the file
/// it came from) as `DIR/<part>.egd`; returns the report and the manifest entry.
pub(crate) fn write_part(
    dir: &Path,
    part: &str,
    split: Split,
    recs: &[(Recording, SceneGeometry, String)],
    cfg: &ConvertConfig,
    progress: &mut dyn FnMut(&str),
) -> Result<(PartReport, SplitEntry), EthError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| err(&dir.display().to_string(), None, e.to_string()))?;
    let names: Vec<String> = recs.iter().map(|r| r.0.base_name().to_string()).collect();
    let file = format!("{part}.egd");
    let path = dir.join(&file);
    let mut w = DatasetWriter::create(&path, &header(split, cfg, names, part))?;
    let mut rep = PartReport {
        part: part.to_string(),
        files: recs.iter().map(|r| r.2.clone()).collect(),
        ..PartReport::default()
    };
    for (rec, geo, _) in recs {
        let mut samples = Vec::new();
        // Recording names are unique within a file, so (scene, track) is unique too.
        let st = recording_samples(rec, geo, cfg, split, 0, &mut samples);
        let mut r = RecordingReport {
            name: rec.name.clone(),
            tracks: wearer_count(rec, cfg),
            ..RecordingReport::default()
        };
        let mut wearers = std::collections::BTreeSet::new();
        for s in &samples {
            wearers.insert(s.meta.episode);
            rep.coverage.add(s);
            r.coverage.add(s);
            w.write(s)?;
        }
        r.wearers = wearers.len() as u64;
        rep.wearers += r.wearers;
        rep.build.frames += st.frames;
        rep.build.observations += st.observations;
        rep.build.samples += st.samples;
        rep.build.cut_short += st.cut_short;
        rep.build.mismatches += st.mismatches;
        progress(&format!("{part}/{}: {} samples", rec.name, samples.len()));
        rep.recordings.push(r);
    }
    let (_, footer) = w.finish()?;
    rep.bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let entry = SplitEntry::new(split, file, rep.wearers, footer.samples, &footer.per_scene);
    Ok((rep, entry))
}

/// Converts one leave-one-scene-out folder `DATA/<scene>` into `OUT/<scene>/`
/// (`train.egd`, `test.egd`, manifest) and `OUT/<scene>/val/` (`val.egd`, manifest).
pub(crate) fn convert_scene(
    data: &Path,
    scene: &str,
    out: &Path,
    cfg: &ConvertConfig,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<PartReport>, EthError> {
    let mut cache = BTreeMap::new();
    let mut reports = Vec::new();
    let mut main_entries = Vec::new();
    let mut main_scenes = Vec::new();
    for (part, split) in PARTS.iter() {
        let recs = load_part(data, scene, part, &mut cache)?;
        if recs.is_empty() {
            continue;
        }
        let dir = if *part == "val" {
            out.join(scene).join("val")
        } else {
            out.join(scene)
        };
        let names: Vec<String> = recs.iter().map(|r| r.0.base_name().to_string()).collect();
        let (rep, entry) = write_part(&dir, part, *split, &recs, cfg, &mut |m| {
            progress(&format!("{scene}/{m}"))
        })?;
        if *part == "val" {
            manifest(cfg, names, vec![entry], part).save(&dir)?;
        } else {
            main_scenes.extend(names);
            main_entries.push(entry);
        }
        reports.push(rep);
    }
    if !main_entries.is_empty() {
        main_scenes.sort();
        main_scenes.dedup();
        manifest(cfg, main_scenes, main_entries, "train+test").save(&out.join(scene))?;
    }
    Ok(reports)
}

/// The manifest of a dataset directory written by [`write_part`].
pub(crate) fn manifest(
    cfg: &ConvertConfig,
    scenes: Vec<String>,
    splits: Vec<SplitEntry>,
    part: &str,
) -> Manifest {
    let h = header(Split::Train, cfg, Vec::new(), part);
    Manifest {
        format_version: VERSION,
        source: h.source,
        generator: h.generator,
        seed: None,
        settings: h.settings,
        t_obs: h.t_obs,
        t_pred: h.t_pred,
        tick_hz: h.tick_hz,
        code_dim: h.code_dim,
        semantics: h.semantics,
        depth: h.depth,
        people: h.people,
        truth: h.truth,
        scenes,
        splits,
    }
}

/// The recordings of `DATA/<scene>/<part>/` with their geometry and path.
pub(crate) fn load_part(
    data: &Path,
    scene: &str,
    part: &str,
    cache: &mut BTreeMap<String, SceneGeometry>,
) -> Result<Vec<(Recording, SceneGeometry, String)>, EthError> {
    let mut v = Vec::new();
    for f in part_files(data, scene, part)? {
        let fname = f
            .file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned());
        let geo = geometry(data, &fname, cache)?.clone();
        v.push((parse_tracks(&f)?, geo, f.display().to_string()));
    }
    Ok(v)
}

#[cfg(test)]
mod tests;
