//! The trainer's data and simulation commands (`gen`, `stats`, `tiss`,
//! `eth-ucy`, `trajnet`, `show`, `closed-loop`), next to `cli` (`train`,
//! `eval`): the library holds every command, `bin/egonav-train.rs` parses
//! the arguments and dispatches. Nothing here is used by the runtime.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::data::Split;
use crate::data::format::{DataError, DatasetReader, Manifest, check_count};
use crate::data::stats::Plausibility;
use crate::data::synth::{GenConfig, generate};
use crate::frame::codec::{Header, RecordingWriter, VERSION};
use crate::frame::{Camera, KEYPOINTS, MAX_CODE, MAX_PEOPLE};
use crate::sim::closed_loop::CrowdKind;
use crate::sim::world::{Episode, MapPolicy, Perception, SceneKind};

/// How `eth-ucy` and `trajnet` render their samples.
#[derive(clap::Args)]
pub struct ConvertArgs {
    /// Ticks between consecutive samples of a wearer's track.
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// No semantic/depth maps (much faster).
    #[arg(long)]
    no_maps: bool,
    /// No occlusion between people or by walls.
    #[arg(long)]
    no_occlusion: bool,
}

impl ConvertArgs {
    pub fn config(&self) -> crate::data::eth_ucy::ConvertConfig {
        crate::data::eth_ucy::ConvertConfig {
            stride: self.stride.max(1),
            maps: !self.no_maps,
            occlusion: !self.no_occlusion,
            ..Default::default()
        }
    }
}

pub fn scene(name: &str) -> Result<SceneKind, String> {
    SceneKind::from_name(name).ok_or_else(|| {
        let known: Vec<_> = SceneKind::ALL.iter().map(|s| s.name()).collect();
        format!("unknown scene `{name}` (known: {})", known.join(", "))
    })
}

pub fn run_gen(cfg: &GenConfig, out: &Path, recordings: usize, rec_s: f32) -> Result<(), String> {
    let t0 = Instant::now();
    let mut last = Instant::now();
    let reports = generate(cfg, out, &mut |split, done, total| {
        if last.elapsed().as_secs_f32() > 2.0 || done >= total {
            eprintln!("  {}: {done}/{total} samples", split.name());
            last = Instant::now();
        }
    })
    .map_err(|e| e.to_string())?;
    let secs = t0.elapsed().as_secs_f32();
    println!("generated in {secs:.1} s into {}:", out.display());
    for (split, r) in &reports {
        let scenes: Vec<String> = r
            .per_scene
            .iter()
            .map(|(s, n)| format!("{s} {n}"))
            .collect();
        println!(
            "  {}: {} samples from {} episodes, {:.1} MB ({})",
            split.name(),
            r.samples,
            r.episodes,
            r.bytes as f64 / 1e6,
            scenes.join(", ")
        );
        println!(
            "    world: {} physics steps, min body gap {:.3} m, min wall/obstacle gap {:.3} m, wall crossings {}; builder: {} frames, {} cut short, {} mismatches",
            r.world.steps,
            r.world.min_gap,
            r.world.min_wall_gap,
            r.world.wall_crossings,
            r.build.frames,
            r.build.cut_short,
            r.build.mismatches
        );
    }
    if recordings > 0 {
        let t = Instant::now();
        let dir = out.join("recordings");
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        for i in 0..recordings {
            let kind = cfg.scenes[i % cfg.scenes.len()];
            let seed = cfg.seed.wrapping_mul(1000).wrapping_add(i as u64);
            let path = dir.join(format!("{}-{i}.egr", kind.name()));
            write_recording(cfg, kind, seed, rec_s, &path)
                .map_err(|e| format!("{}: {e}", path.display()))?;
            println!("  recording {}", path.display());
        }
        println!("recordings in {:.1} s", t.elapsed().as_secs_f32());
    }
    Ok(())
}

fn write_recording(
    cfg: &GenConfig,
    kind: SceneKind,
    seed: u64,
    seconds: f32,
    path: &Path,
) -> Result<(), String> {
    let mut ecfg = crate::data::synth::episode_config(cfg, kind, seed);
    ecfg.seconds = seconds;
    ecfg.maps = MapPolicy::EveryFrame;
    let camera = Camera::default();
    ecfg.camera = camera;
    let header = Header {
        version: VERSION,
        camera,
        keypoints: KEYPOINTS as u16,
        max_people: MAX_PEOPLE as u16,
        code_dim: MAX_CODE as u16,
        source: format!(
            "synthetic: {} crowd world, seed {seed}, {seconds} s at {} fps ({})",
            kind.name(),
            cfg.fps,
            crate::data::synth::GENERATOR
        ),
    };
    let file = std::fs::File::create(path).map_err(|e| e.to_string())?;
    let mut w =
        RecordingWriter::new(std::io::BufWriter::new(file), &header).map_err(|e| e.to_string())?;
    for f in Episode::new(&ecfg) {
        w.write_frame(&f).map_err(|e| e.to_string())?;
    }
    w.finish().map_err(|e| e.to_string())?;
    Ok(())
}

pub fn run_stats(path: &Path, against: &[PathBuf]) -> Result<(), DataError> {
    let mut st = Plausibility::default();
    add_dataset(path, &mut st)?;
    if against.is_empty() {
        print!("{}", st.report());
        return Ok(());
    }
    let mut other = Plausibility::default();
    for p in against {
        add_dataset(p, &mut other)?;
    }
    let name = |p: &Path| p.display().to_string();
    let names: Vec<String> = against.iter().map(|p| name(p)).collect();
    println!();
    println!("A = {}; B = {} (pooled)", name(path), names.join(" + "));
    print!("{}", st.compare(&other, ["A", "B"]));
    Ok(())
}

/// Adds every sample of a dataset directory (all splits) or .egd file to `st`.
fn add_dataset(path: &Path, st: &mut Plausibility) -> Result<(), DataError> {
    if path.is_dir() {
        let m = Manifest::load(path)?;
        println!(
            "{}: source {}, generator {}, seed {:?}, scenes [{}]",
            path.display(),
            m.source,
            m.generator,
            m.seed,
            m.scenes.join(", ")
        );
        for split in Split::ALL {
            if m.split(split).is_none() {
                continue;
            }
            let (mut r, expected) = m.open_split(path, split)?;
            let mut n = 0u64;
            while let Some(s) = r.next_sample()? {
                st.add(&s);
                n += 1;
            }
            check_count(&r, expected)?;
            println!("  {}: {n} samples", split.name());
        }
    } else {
        let mut r = DatasetReader::open(path)?;
        let h = r.header().clone();
        println!(
            "{}: source {}, split {}, generator {}, scenes [{}]",
            path.display(),
            h.source,
            h.split.name(),
            h.generator,
            h.scenes.join(", ")
        );
        while let Some(s) = r.next_sample()? {
            st.add(&s);
        }
    }
    Ok(())
}

pub fn run_tiss(data: &Path, out: &Path) -> Result<(), String> {
    let inputs = crate::data::tiss::split_files(data)?;
    for (file, split) in &inputs {
        eprintln!("  {} -> {}", file.display(), split.name());
    }
    let counts = crate::data::tiss::convert(&inputs, out)?;
    for (split, n) in counts {
        println!("  {}: {n} samples", split.name());
    }
    println!("wrote {}", out.display());
    Ok(())
}

pub fn run_eth_ucy(
    data: &Path,
    out: &Path,
    scenes: Option<Vec<String>>,
    cfg: &crate::data::eth_ucy::ConvertConfig,
    (walks, walk_s): (usize, f64),
    walks_only: bool,
) -> Result<(), String> {
    use crate::data::eth_ucy::{convert_scene, reference_cv};
    let scenes = match scenes {
        Some(s) => s,
        None => {
            let rd = std::fs::read_dir(data).map_err(|e| format!("{}: {e}", data.display()))?;
            let mut v: Vec<String> = rd
                .filter_map(|e| e.ok())
                .filter(|e| e.path().is_dir() && e.file_name() != "maps")
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect();
            v.sort();
            v
        }
    };
    let t0 = Instant::now();
    if walks > 0 {
        write_walks(data, out, &scenes, cfg, walks, walk_s)?;
    }
    if walks_only {
        return Ok(());
    }
    let mut cv_rows = Vec::new();
    for scene in &scenes {
        let t = Instant::now();
        let reps = convert_scene(data, scene, out, cfg, &mut |m| eprintln!("  {m}"))
            .map_err(|e| e.to_string())?;
        if reps.is_empty() {
            return Err(format!(
                "{}: no trajectory files",
                data.join(scene).display()
            ));
        }
        println!("{scene} ({:.1} s):", t.elapsed().as_secs_f32());
        for r in &reps {
            println!(
                "  {}: {} wearers, {:.1} MB, builder {} frames / {} cut short / {} mismatches",
                r.part,
                r.wearers,
                r.bytes as f64 / 1e6,
                r.build.frames,
                r.build.cut_short,
                r.build.mismatches
            );
            println!("    {}", r.coverage.report());
            if r.part == "test"
                && let Some((ade, fde)) = r.coverage.cv()
            {
                cv_rows.push((scene.clone(), ade, fde, r.coverage.cv_n));
            }
        }
    }
    if !cv_rows.is_empty() {
        println!("constant velocity on the test splits (egocentric, ADE / FDE m, windows):");
        for (scene, ade, fde, n) in cv_rows {
            match reference_cv(&scene) {
                Some((ra, rf, rn)) => println!(
                    "  {scene}: {ade:.3} / {fde:.3} ({n})  reference {ra:.3} / {rf:.3} ({rn})  ADE {:+.0}%",
                    100.0 * (ade - ra) / ra
                ),
                None => println!("  {scene}: {ade:.3} / {fde:.3} ({n})  no reference"),
            }
        }
    }
    println!(
        "done in {:.1} s into {}",
        t0.elapsed().as_secs_f32(),
        out.display()
    );
    Ok(())
}

/// Camera rate of the real-motion walks: the synthetic recordings' 15 fps,
/// well inside the runtime's 0.5 s frame gap.
const WALK_FPS: f64 = 15.0;
/// A walk shorter than this says little about guidance.
const MIN_WALK_S: f64 = 15.0;

/// The `n` longest walks of each scene's test recording, as `.egr` files in
/// OUT/recordings named `<scene>-<pedestrian id>.egr`.
fn write_walks(
    data: &Path,
    out: &Path,
    scenes: &[String],
    cfg: &crate::data::eth_ucy::ConvertConfig,
    n: usize,
    max_s: f64,
) -> Result<(), String> {
    use crate::data::eth_ucy::{GENERATOR, choose_walkers, load_part, walk_frames};
    let t = Instant::now();
    let dir = out.join("recordings");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for scene in scenes {
        let recs =
            load_part(data, scene, "test", &mut Default::default()).map_err(|e| e.to_string())?;
        for (rec, geo, path) in &recs {
            // The file as the dataset names it (`zara1/test/crowds_zara01.txt`).
            let file = Path::new(path)
                .strip_prefix(data)
                .unwrap_or(Path::new(path));
            let file = file.display();
            for c in choose_walkers(rec, WALK_FPS, n, MIN_WALK_S) {
                let frames = walk_frames(rec, geo, cfg, WALK_FPS, c.track, max_s);
                let secs = (frames.len().saturating_sub(1)) as f64 / WALK_FPS;
                let path = dir.join(format!("{scene}-{}.egr", c.ped));
                let header = Header::new(
                    cfg.camera,
                    MAX_CODE as u16,
                    format!(
                        "eth-ucy: {file}, pedestrian {} as the wearer, {secs:.1} s at {WALK_FPS} fps, tracks linear between annotations, causal headings ({GENERATOR})",
                        c.ped
                    ),
                );
                let f =
                    std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
                let mut w = RecordingWriter::new(std::io::BufWriter::new(f), &header)
                    .map_err(|e| format!("{}: {e}", path.display()))?;
                for f in &frames {
                    w.write_frame(f)
                        .map_err(|e| format!("{}: {e}", path.display()))?;
                }
                w.finish().map_err(|e| format!("{}: {e}", path.display()))?;
                println!(
                    "  walk {} ({secs:.1} s, {} frames)",
                    path.display(),
                    frames.len()
                );
            }
        }
    }
    println!("walks in {:.1} s", t.elapsed().as_secs_f32());
    Ok(())
}

pub fn run_trajnet(
    data: &Path,
    out: &Path,
    cfg: &crate::data::eth_ucy::ConvertConfig,
) -> Result<(), String> {
    let t0 = Instant::now();
    let reps = crate::data::trajnet::convert(data, out, cfg, &mut |m| eprintln!("  {m}"))
        .map_err(|e| e.to_string())?;
    let cv = |c: &crate::data::eth_ucy::Coverage| {
        c.cv()
            .map_or("-".to_string(), |(a, f)| format!("{a:.3} / {f:.3}"))
    };
    for r in &reps {
        println!(
            "{}: {} samples, {} wearers, {:.1} MB, CV ADE / FDE {} m; builder {} frames / {} cut short / {} mismatches",
            r.part,
            r.coverage.samples,
            r.wearers,
            r.bytes as f64 / 1e6,
            cv(&r.coverage),
            r.build.frames,
            r.build.cut_short,
            r.build.mismatches
        );
        let (mut long, mut no_start, mut slow, mut fast) = (0, 0, 0, 0);
        for x in &r.recordings {
            long += x.tracks.long;
            no_start += x.tracks.no_start;
            slow += x.tracks.slow;
            fast += x.tracks.fast;
            println!(
                "  {:16} {:6} samples {:5} wearers  CV {}  (tracks of ≥ 10 ticks {}, never walking {}, too slow {}, too fast {})",
                x.name,
                x.coverage.samples,
                x.wearers,
                cv(&x.coverage),
                x.tracks.long,
                x.tracks.no_start,
                x.tracks.slow,
                x.tracks.fast
            );
        }
        println!(
            "  tracks of ≥ 10 ticks {long}: never walking or too short from the first heading {no_start}, median speed below {} m/s {slow}, above {} m/s {fast}",
            cfg.min_wearer_speed, cfg.max_wearer_speed
        );
        println!("  {}", r.coverage.report());
    }
    println!(
        "done in {:.1} s into {}",
        t0.elapsed().as_secs_f32(),
        out.display()
    );
    Ok(())
}

pub fn run_show(path: &Path, index: u64, split: Option<&str>, out: &Path) -> Result<(), String> {
    let mut r = if path.is_dir() {
        let m = Manifest::load(path).map_err(|e| e.to_string())?;
        let split = match split {
            Some(name) => Split::ALL
                .into_iter()
                .find(|s| s.name() == name)
                .ok_or_else(|| format!("unknown split `{name}` (train or test)"))?,
            None => m
                .splits
                .first()
                .map(|e| e.split)
                .ok_or_else(|| format!("{}: manifest lists no split", path.display()))?,
        };
        m.open_split(path, split).map_err(|e| e.to_string())?.0
    } else {
        DatasetReader::open(path).map_err(|e| e.to_string())?
    };
    let mut n = 0u64;
    let sample = loop {
        match r.next_sample().map_err(|e| e.to_string())? {
            Some(s) if n == index => break s,
            Some(_) => n += 1,
            None => return Err(format!("{}: {n} samples, no index {index}", r.name())),
        }
    };
    let svg = crate::data::picture::sample_svg(&sample, &Camera::default());
    std::fs::write(out, svg).map_err(|e| format!("{}: {e}", out.display()))?;
    println!(
        "{}: sample {index} ({}) drawn to {}",
        r.name(),
        sample.meta.id,
        out.display()
    );
    Ok(())
}

#[derive(clap::Args)]
pub struct ClosedLoopArgs {
    /// Walks per seed (each under every guidance); the four sites in turn.
    #[arg(long, default_value_t = 100)]
    walks: u64,
    /// Seeds, comma-separated (validation 2-9; test seeds as each issue names them; 1 is retired).
    #[arg(long, value_delimiter = ',', default_values_t = [2])]
    seed: Vec<u64>,
    #[arg(long)]
    out: PathBuf,
    /// The board profile the runtime runs with.
    #[arg(long, default_value = "firmware-config/default.toml")]
    config: PathBuf,
    /// The wearer's model for `runtime-model`, `runtime-warn-model` and
    /// `runtime-planner-goal` (default: the profile's `[model] path`): a
    /// file, or a folder of the trainer's leave-one-scene-out runs
    /// (`fold-<scene>/model.egm`, run in int8, each on the recordings of
    /// the scene it never saw; `ship/` on simulated crowds).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Comma-separated: no-guidance, unaided, app-only, runtime-cv, runtime-model, runtime-planner,
    /// runtime-planner-oracle, runtime-planner-learned, runtime-warn, runtime-warn-model, oracle-cue, sighted (default: all but
    /// runtime-planner and the two runtime-warn modes).
    #[arg(long, value_delimiter = ',')]
    modes: Option<Vec<String>>,
    /// Longest straight-line walk, metres (walks are 10 m to this).
    #[arg(long, default_value_t = 22.0)]
    walk_m: f32,
    /// What the wearer perceives: `rendered` (the board's patterns) or
    /// `exact` (the guide's live bearing: the kinder wearer of earlier
    /// tables, with its own defaults of reaction, aim, veer and misses).
    #[arg(long, default_value = "rendered")]
    wearer: String,
    /// Wearer's reaction delay range, seconds (drawn per walk).
    #[arg(long, value_delimiter = ',')]
    reaction_s: Option<Vec<f32>>,
    /// Wearer's aim error per direction change, degrees (standard deviation).
    #[arg(long)]
    aim_noise_deg: Option<f32>,
    /// Wearer's veer, degrees per square root of a second.
    #[arg(long)]
    veer_deg: Option<f32>,
    /// Chance the wearer misses a cue change.
    #[arg(long)]
    miss_chance: Option<f32>,
    /// Wearer's constant turning offset, degrees (standard deviation across wearers).
    #[arg(long)]
    bias_deg: Option<f32>,
    /// Wearer's gain on every turn: mean and standard deviation across wearers.
    #[arg(long, value_delimiter = ',')]
    turn_gain: Option<Vec<f32>>,
    /// The guide gets no goal (aims along the forecast, as before issue 18).
    #[arg(long)]
    no_goal: bool,
    /// The camera stack: clean, realistic (visual-inertial SLAM, detector
    /// and tracker imperfections, pitch, latency, app error) or monocular
    /// (docs/perception.md).
    #[arg(long, default_value = "realistic")]
    perception: Perception,
    /// The monocular preset (`--perception monocular`; kept so figures measured with it stay reproducible).
    #[arg(long)]
    noise: bool,
    /// Walks run at once (they are independent).
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// The crowd: social (the project's social force), orca (ORCA,
    /// `dodgy_2d`), replay (real tracks from --crowd-data; no sighted walker).
    #[arg(long, default_value = "social")]
    crowd: String,
    /// The ETH/UCY or TrajNet data folder of `--crowd replay`.
    #[arg(long)]
    crowd_data: Option<PathBuf>,
    /// The people forecaster of `runtime-planner-learned`: a model file, or
    /// a folder of leave-one-scene-out folds (`fold-<scene>/model-int8.egm`,
    /// each used on the recordings of the scene it never saw; `ship/` on
    /// simulated crowds).
    #[arg(long)]
    people_model: Option<PathBuf>,
    /// What `runtime-planner-learned` keeps clear of: `union` (the learned
    /// forecasts and constant velocity's, the runtime's rule) or `model`
    /// (the learned forecasts alone).
    #[arg(long, default_value = "union")]
    people_stop: String,
    /// Score `runtime-planner-learned`'s people forecasts against the
    /// world's future (runs the world ahead as the oracle does: slow).
    #[arg(long)]
    people_score: bool,
    /// With --people-score: keep the runtime's tracks and their true futures
    /// as people-forecaster training samples in this folder (a file per walk).
    #[arg(long)]
    people_harvest: Option<PathBuf>,
}

/// The people models of `--people-model`, checked against the crowd: every
/// recording (or the simulated crowd) must have its fold.
fn closed_loop_people(
    a: &ClosedLoopArgs,
    crowd: &CrowdKind,
    modes: &[crate::sim::closed_loop::Guidance],
) -> Result<Option<crate::sim::closed_loop::PeopleModels>, String> {
    use crate::model::people::PeopleFile;
    use crate::sim::closed_loop::{Guidance, PeopleModels};
    let wanted = modes.contains(&Guidance::PlannerLearned);
    let Some(path) = &a.people_model else {
        return if wanted {
            Err("--modes runtime-planner-learned needs --people-model FILE|DIR".into())
        } else {
            Ok(None)
        };
    };
    let m = PeopleModels::load(path, "model-int8.egm", |p| {
        PeopleFile::load(p).map_err(|e| e.to_string())
    })?;
    if let Some(e) = m.missing(&closed_loop_folds(crowd), "model-int8.egm") {
        return Err(format!("--people-model {}: {e}", path.display()));
    }
    Ok(Some(m))
}

/// The folds a crowd's walks need: each recording's scene, else `ship`.
fn closed_loop_folds(crowd: &CrowdKind) -> Vec<&'static str> {
    match crowd {
        CrowdKind::Replay(recs) => recs
            .iter()
            .map(|r| crate::sim::closed_loop::fold_of(&r.name))
            .collect(),
        _ => vec!["ship"],
    }
}

/// The crowd of `--crowd` (its recordings read once), and the modes it
/// can run: a replayed crowd has no sighted walker, so `sighted` is dropped
/// from the default modes and refused when asked for.
fn closed_loop_crowd(
    a: &ClosedLoopArgs,
    modes: Vec<crate::sim::closed_loop::Guidance>,
) -> Result<(CrowdKind, Vec<crate::sim::closed_loop::Guidance>), String> {
    use crate::sim::closed_loop::Guidance;
    let crowd = match a.crowd.as_str() {
        "social" => CrowdKind::SocialForce,
        "orca" => CrowdKind::Orca,
        "replay" => {
            let dir = a
                .crowd_data
                .as_ref()
                .ok_or("--crowd replay needs --crowd-data DIR (an ETH/UCY or TrajNet folder)")?;
            let recs = crate::data::crowd::load(dir).map_err(|e| e.to_string())?;
            CrowdKind::Replay(std::sync::Arc::new(
                recs.into_iter().map(std::sync::Arc::new).collect(),
            ))
        }
        other => return Err(format!("unknown --crowd `{other}` (social, orca, replay)")),
    };
    if a.crowd != "replay" && a.crowd_data.is_some() {
        return Err("--crowd-data is for --crowd replay".into());
    }
    if !matches!(crowd, CrowdKind::Replay(_)) || !modes.contains(&Guidance::Sighted) {
        return Ok((crowd, modes));
    }
    if a.modes.is_some() {
        return Err(
            "--crowd replay has no sighted walker (the recorded people do not react to one): drop `sighted` from --modes"
                .into(),
        );
    }
    eprintln!("--crowd replay: no sighted walker on a recorded crowd; running the other modes");
    let modes = modes
        .into_iter()
        .filter(|&g| g != Guidance::Sighted)
        .collect();
    Ok((crowd, modes))
}

pub fn run_closed_loop(a: &ClosedLoopArgs) -> Result<(), String> {
    use crate::sim::closed_loop::{Guidance, LoopConfig, WearerConfig, report};
    let cfg = crate::config::Config::load(&a.config).map_err(|e| e.to_string())?;
    let model_path = a.model.clone().or_else(|| cfg.model_path(&a.config));
    // A folder of folds holds each run's f32 model; the board runs int8.
    let model = match &model_path {
        Some(p) => Some(crate::sim::closed_loop::Folds::load(p, "model.egm", |f| {
            let m =
                crate::model::ModelFile::load(f).map_err(|e| format!("{}: {e}", f.display()))?;
            Ok(if p.is_dir() { m.quantized() } else { m })
        })?),
        None => None,
    };
    let modes = match &a.modes {
        None => Guidance::DEFAULT.to_vec(),
        Some(v) => v
            .iter()
            .map(|m| Guidance::from_name(m).ok_or_else(|| format!("--modes: unknown mode `{m}`")))
            .collect::<Result<_, _>>()?,
    };
    if a.seed.contains(&1) {
        return Err("--seed: seed 1 is retired (scored after every step of issue 18)".into());
    }
    let mut lc = LoopConfig::new(cfg, None);
    let (crowd, modes) = closed_loop_crowd(a, modes)?;
    if let (Some(m), Some(p)) = (&model, &model_path)
        && let Some(e) = m.missing(&closed_loop_folds(&crowd), "model.egm")
    {
        return Err(format!("--model {}: {e}", p.display()));
    }
    lc.model = model;
    lc.people = closed_loop_people(a, &crowd, &modes)?;
    lc.people_union = match a.people_stop.as_str() {
        "union" => true,
        "model" => false,
        o => return Err(format!("--people-stop: `{o}` is not union or model")),
    };
    lc.people_score = a.people_score || a.people_harvest.is_some();
    if let Some(d) = &a.people_harvest {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
        lc.people_harvest = Some(d.clone());
    }
    lc.crowd = crowd;
    lc.walk_m[1] = a.walk_m.max(lc.walk_m[0]);
    lc.wearer = match a.wearer.as_str() {
        "rendered" => WearerConfig::default(),
        "exact" => WearerConfig::exact(),
        w => return Err(format!("--wearer: `{w}` is not rendered or exact")),
    };
    match a.reaction_s.as_deref() {
        None => {}
        Some(&[lo, hi]) if lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi => {
            lc.wearer.reaction_s = [lo, hi]
        }
        Some(_) => return Err("--reaction-s takes two numbers, 0 <= LO <= HI".into()),
    }
    let check = |name: &str, v: Option<f32>, hi: f32| -> Result<Option<f32>, String> {
        match v {
            Some(x) if !(x.is_finite() && (0.0..=hi).contains(&x)) => {
                Err(format!("--{name}: {x} is not in 0..={hi}"))
            }
            v => Ok(v),
        }
    };
    if let Some(v) = check("aim-noise-deg", a.aim_noise_deg, 90.0)? {
        lc.wearer.aim_noise_deg = v;
    }
    if let Some(v) = check("veer-deg", a.veer_deg, 30.0)? {
        lc.wearer.veer_deg = v;
    }
    if let Some(v) = check("miss-chance", a.miss_chance, 1.0)? {
        lc.wearer.miss_chance = v;
    }
    if let Some(v) = check("bias-deg", a.bias_deg, 45.0)? {
        lc.wearer.bias_deg = v;
    }
    match a.turn_gain.as_deref() {
        None => {}
        Some(&[m, sd]) if (0.5..=1.5).contains(&m) && (0.0..=0.5).contains(&sd) => {
            lc.wearer.turn_gain = [m, sd]
        }
        Some(_) => {
            return Err("--turn-gain takes MEAN,SD with 0.5 <= MEAN <= 1.5, 0 <= SD <= 0.5".into());
        }
    }
    lc.use_goal = !a.no_goal;
    let perception = if a.noise {
        Perception::Monocular
    } else {
        a.perception
    };
    lc.noise = perception.config();
    let settings = format!(
        "seeds={:?} config={} model={} walk_m={} wearer={} {:?} goal={} perception={}\n",
        a.seed,
        a.config.display(),
        model_path
            .as_ref()
            .map_or("none".into(), |p| p.display().to_string()),
        lc.walk_m[1],
        lc.wearer.sense.name(),
        lc.wearer,
        lc.use_goal,
        perception,
    );
    let settings = match &a.people_model {
        Some(p) => format!(
            "{} people_model={} people_stop={}{}\n",
            settings.trim_end(),
            p.display(),
            a.people_stop,
            if a.people_score || a.people_harvest.is_some() {
                " people_score"
            } else {
                ""
            }
        ),
        None => settings,
    };
    let settings = match &lc.crowd {
        CrowdKind::SocialForce => settings,
        CrowdKind::Orca => format!("{} crowd=orca\n", settings.trim_end()),
        CrowdKind::Replay(_) => format!(
            "{} crowd=replay crowd_data={}\n",
            settings.trim_end(),
            a.crowd_data
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string())
        ),
    };
    let t0 = Instant::now();
    let mut progress = |done: usize, total: usize, line: &str| {
        let el = t0.elapsed().as_secs_f64();
        let eta = if done > 0 {
            el / done as f64 * (total - done) as f64
        } else {
            0.0
        };
        eprintln!("[{done}/{total}] {el:.0} s, ETA {eta:.0} s: {line}");
    };
    let results = report::run_all(
        &lc,
        a.walks,
        &a.seed,
        &modes,
        &settings,
        &a.out,
        a.jobs,
        &mut progress,
    )?;
    let md = std::fs::read_to_string(a.out.join("summary.md")).map_err(|e| e.to_string())?;
    println!("{md}");
    println!("{} walk runs; report in {}", results.len(), a.out.display());
    Ok(())
}
