//! `egonav-train gen`: synthetic datasets from the crowd world. Episodes are
//! (scene, seed) pairs; train and test never share one, and with a held-out
//! scene they do not share a site either. Deterministic: the same config
//! writes the same bytes, whatever the number of worker threads.

use std::path::Path;

use super::build::{BuildConfig, BuildStats, Origin, SampleBuilder};
use super::format::{DataError, DatasetWriter, FileHeader, Manifest, SplitEntry, VERSION};
use super::{CODE_DIM, Sample, SceneForm, Split, T_OBS, T_PRED, TICK_HZ};
use crate::sim::world::{
    Episode, EpisodeConfig, MapPolicy, NoiseConfig, Rng, SceneKind, WorldStats,
};

pub(crate) const GENERATOR: &str = "egonav-sim-world 2";

#[derive(Clone, Debug)]
pub struct GenConfig {
    pub seed: u64,
    pub train: u64,
    pub test: u64,
    pub scenes: Vec<SceneKind>,
    /// This scene only in the test split (None: every scene in both, on different seeds).
    pub holdout: Option<SceneKind>,
    pub episode_s: f32,
    pub stride: usize,
    pub fps: u32,
    pub occlusion: bool,
    /// Semantic and depth maps at the ticks (false: no scene streams, several
    /// times faster; for statistics of the motion alone).
    pub maps: bool,
    pub noise: NoiseConfig,
    /// Worker threads for episodes (output does not depend on it).
    pub jobs: usize,
}

impl Default for GenConfig {
    /// TISS-sized: 9,992 train and 2,500 test samples.
    fn default() -> Self {
        GenConfig {
            seed: 1,
            train: 9_992,
            test: 2_500,
            scenes: SceneKind::ALL.to_vec(),
            holdout: None,
            episode_s: 40.0,
            stride: 2,
            fps: 15,
            occlusion: true,
            maps: true,
            noise: NoiseConfig::default(),
            jobs: 1,
        }
    }
}

/// What one split's generation made.
#[derive(Clone, Debug, Default)]
pub struct SplitReport {
    pub samples: u64,
    pub(crate) episodes: u64,
    pub bytes: u64,
    pub per_scene: Vec<(String, u64)>,
    pub build: BuildStats,
    pub world: WorldTotals,
}

/// The physics' own checks over every simulated step of every episode.
#[derive(Clone, Debug)]
pub struct WorldTotals {
    pub steps: u64,
    pub min_gap: f32,
    pub min_wall_gap: f32,
    pub wall_crossings: u64,
}

impl Default for WorldTotals {
    fn default() -> Self {
        WorldTotals {
            steps: 0,
            min_gap: f32::INFINITY,
            min_wall_gap: f32::INFINITY,
            wall_crossings: 0,
        }
    }
}

impl WorldTotals {
    pub fn add(&mut self, s: &WorldStats) {
        self.steps += s.steps;
        self.min_gap = self.min_gap.min(s.min_gap);
        self.min_wall_gap = self.min_wall_gap.min(s.min_wall_gap);
        self.wall_crossings += s.wall_crossings;
    }
}

fn split_tag(s: Split) -> u64 {
    match s {
        Split::Train => 0x0074_7261_696e,
        Split::Test => 0x7465_7374,
    }
}

/// The scenes a split draws from.
pub(crate) fn split_scenes(cfg: &GenConfig, split: Split) -> Vec<SceneKind> {
    match (cfg.holdout, split) {
        (Some(h), Split::Test) => vec![h],
        (Some(h), Split::Train) => cfg.scenes.iter().copied().filter(|s| *s != h).collect(),
        (None, _) => cfg.scenes.clone(),
    }
}

/// Episode e of a split: its scene and seed.
pub(crate) fn episode_of(cfg: &GenConfig, split: Split, e: u64) -> (SceneKind, u64) {
    let scenes = split_scenes(cfg, split);
    let scene = scenes[(e % scenes.len() as u64) as usize];
    let mut r = Rng::new(cfg.seed ^ split_tag(split));
    let seed = r.fork(e).next_u64();
    (scene, seed)
}

pub(crate) fn episode_config(cfg: &GenConfig, scene: SceneKind, seed: u64) -> EpisodeConfig {
    EpisodeConfig {
        scene,
        seed,
        fps: cfg.fps,
        seconds: cfg.episode_s,
        maps: if cfg.maps {
            MapPolicy::AtTicks
        } else {
            MapPolicy::Never
        },
        occlusion: cfg.occlusion,
        noise: cfg.noise.clone(),
        ..EpisodeConfig::default()
    }
}

/// Runs one episode through the sample builder.
pub fn episode_samples(
    cfg: &GenConfig,
    split: Split,
    e: u64,
) -> (Vec<Sample>, BuildStats, WorldStats) {
    let (scene, seed) = episode_of(cfg, split, e);
    let mut ep = Episode::new(&episode_config(cfg, scene, seed));
    let layout = &ep.world.site.layout;
    let statics = (layout.walls.clone(), layout.pillars.clone());
    let origin = Origin {
        source: "synthetic".into(),
        scene: scene.name().into(),
        episode: seed,
        split,
    };
    let bcfg = BuildConfig {
        stride: cfg.stride,
        ..BuildConfig::default()
    };
    let mut b = SampleBuilder::new(bcfg, origin, statics);
    let mut out = Vec::new();
    while let Some((frame, truth)) = ep.next_frame() {
        b.push(&frame, Some(&truth), &mut out);
    }
    b.close(&mut out);
    (out, b.stats.clone(), ep.world.stats.clone())
}

/// The settings that shape a generated dataset, as recorded in its manifest.
pub(crate) fn settings(cfg: &GenConfig) -> String {
    format!(
        "episode_s={} stride={} fps={} occlusion={} noise={} holdout={}{}",
        cfg.episode_s,
        cfg.stride,
        cfg.fps,
        cfg.occlusion,
        if cfg.noise.is_off() {
            "off".to_string()
        } else {
            format!("{:?}", cfg.noise)
        },
        cfg.holdout.map_or("none", |h| h.name()),
        if cfg.maps { "" } else { " maps=off" },
    )
}

/// The form of the scene streams a config writes.
fn scene_modality(cfg: &GenConfig) -> SceneForm {
    if cfg.maps {
        SceneForm::Maps
    } else {
        SceneForm::Absent
    }
}

pub fn file_header(cfg: &GenConfig, split: Split) -> FileHeader {
    FileHeader {
        source: "synthetic".into(),
        split,
        generator: GENERATOR.into(),
        seed: Some(cfg.seed),
        settings: settings(cfg),
        t_obs: T_OBS as u8,
        t_pred: T_PRED as u8,
        tick_hz: TICK_HZ,
        code_dim: CODE_DIM as u16,
        semantics: scene_modality(cfg),
        depth: scene_modality(cfg),
        people: true,
        truth: true,
        scenes: split_scenes(cfg, split)
            .iter()
            .map(|s| s.name().to_string())
            .collect(),
    }
}

/// Writes `count` samples of a split to `path`, episode after episode;
/// `progress(done, count)` after each episode.
pub(crate) fn generate_split(
    cfg: &GenConfig,
    split: Split,
    count: u64,
    path: &Path,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<SplitReport, DataError> {
    let mut w = DatasetWriter::create(path, &file_header(cfg, split))?;
    let mut rep = SplitReport::default();
    let jobs = cfg.jobs.max(1) as u64;
    let mut e = 0u64;
    let mut barren = 0u32;
    'outer: while w.count() < count {
        // A batch of episodes in parallel, written in episode order.
        let batch: Vec<_> = std::thread::scope(|s| {
            let hs: Vec<_> = (e..e + jobs)
                .map(|k| s.spawn(move || episode_samples(cfg, split, k)))
                .collect();
            hs.into_iter()
                .map(|h| h.join().expect("episode worker panicked"))
                .collect()
        });
        for (samples, bstats, wstats) in batch {
            e += 1;
            barren = if samples.is_empty() { barren + 1 } else { 0 };
            rep.episodes += 1;
            rep.world.add(&wstats);
            rep.build.frames += bstats.frames;
            rep.build.observations += bstats.observations;
            rep.build.cut_short += bstats.cut_short;
            rep.build.mismatches += bstats.mismatches;
            for s in samples {
                if w.count() >= count {
                    progress(w.count(), count);
                    break 'outer;
                }
                w.write(&s)?;
                rep.build.samples += 1;
            }
            progress(w.count(), count);
            if barren >= 20 {
                // Episodes too short for one sample: a config that cannot work.
                return Err(DataError {
                    file: path.display().to_string(),
                    record: Some(w.count()),
                    offset: 0,
                    kind: super::format::DataErrorKind::Invalid(format!(
                        "20 episodes of {} s in a row gave no sample (need at least {} s)",
                        cfg.episode_s,
                        (T_OBS + T_PRED) as f32 / TICK_HZ
                    )),
                });
            }
        }
    }
    let (_, footer) = w.finish()?;
    rep.samples = footer.samples;
    rep.per_scene = footer.per_scene;
    rep.bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    Ok(rep)
}

/// Generates `train.egd`, `test.egd` and `manifest.toml` in `dir`.
pub fn generate(
    cfg: &GenConfig,
    dir: &Path,
    progress: &mut dyn FnMut(Split, u64, u64),
) -> Result<Vec<(Split, SplitReport)>, DataError> {
    std::fs::create_dir_all(dir).map_err(|e| DataError {
        file: dir.display().to_string(),
        record: None,
        offset: 0,
        kind: super::format::DataErrorKind::Io(e),
    })?;
    let mut reports = Vec::new();
    let mut entries = Vec::new();
    for (split, count) in [(Split::Train, cfg.train), (Split::Test, cfg.test)] {
        let file = format!("{}.egd", split.name());
        let rep = generate_split(cfg, split, count, &dir.join(&file), &mut |d, n| {
            progress(split, d, n)
        })?;
        entries.push(SplitEntry::new(
            split,
            file,
            rep.episodes,
            rep.samples,
            &rep.per_scene,
        ));
        reports.push((split, rep));
    }
    let manifest = Manifest {
        format_version: VERSION,
        source: "synthetic".into(),
        generator: GENERATOR.into(),
        seed: Some(cfg.seed),
        settings: settings(cfg),
        t_obs: T_OBS as u8,
        t_pred: T_PRED as u8,
        tick_hz: TICK_HZ,
        code_dim: CODE_DIM as u16,
        semantics: scene_modality(cfg),
        depth: scene_modality(cfg),
        people: true,
        truth: true,
        scenes: cfg.scenes.iter().map(|s| s.name().to_string()).collect(),
        splits: entries,
    };
    manifest.save(dir)?;
    Ok(reports)
}
