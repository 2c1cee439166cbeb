//! `egonav-train`: the trainer's side of the project (behind the `train`
//! feature, so the runtime binary never builds it): datasets (`gen`,
//! `eth-ucy`, `stats`, `show`) and experiments (`train`, `eval`, `ablate`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand};

// The ndarray backend allocates per op; with the system allocator it spent more
// time in the kernel than in user code (notes/engine-and-trainer.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use egonav::data::Split;
use egonav::data::format::{DataError, DatasetReader, Manifest, check_count};
use egonav::data::stats::Plausibility;
use egonav::data::synth::{GenConfig, generate};
use egonav::frame::codec::{Header, RecordingWriter, VERSION};
use egonav::frame::{Camera, KEYPOINTS, MAX_CODE, MAX_PEOPLE};
use egonav::sim::world::{Episode, MapPolicy, NoiseConfig, SceneKind};

#[derive(Parser)]
#[command(
    name = "egonav-train",
    version,
    about = "Datasets and training for egonav"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Generate a synthetic dataset (train.egd, test.egd, manifest.toml) in --out.
    Gen {
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long, default_value_t = 9_992)]
        train: u64,
        #[arg(long, default_value_t = 2_500)]
        test: u64,
        /// Comma-separated: mall-corridor, plaza, doorway, counter-flow.
        #[arg(long, value_delimiter = ',')]
        scenes: Option<Vec<String>>,
        /// Put this scene only in the test split.
        #[arg(long)]
        holdout: Option<String>,
        /// Seconds of walking per episode.
        #[arg(long, default_value_t = 40.0)]
        episode_seconds: f32,
        /// Ticks between consecutive samples of an episode.
        #[arg(long, default_value_t = 2)]
        stride: usize,
        #[arg(long, default_value_t = 15)]
        fps: u32,
        /// Turn on the SLAM / detector noise models (realistic levels).
        #[arg(long)]
        noise: bool,
        /// No occlusion between people.
        #[arg(long)]
        no_occlusion: bool,
        /// Also write this many recordings (frames, recording format) to OUT/recordings.
        #[arg(long, default_value_t = 0)]
        recordings: usize,
        #[arg(long, default_value_t = 30.0)]
        recording_seconds: f32,
        /// Worker threads (the output does not depend on it).
        #[arg(long, default_value_t = 1)]
        jobs: usize,
    },
    /// Plausibility statistics of a dataset directory (all splits) or one .egd file.
    Stats { dataset: PathBuf },
    /// Train the CXA-Transformer (resumable run directory) and export model.egm.
    Train(egonav::train::cli::TrainArgs),
    /// Evaluate model files and constant velocity on a dataset's test split.
    Eval(egonav::train::cli::EvalArgs),
    /// The paper's Tables I-III (Markdown, CSV) and Figs. 6b/7 (SVG), resumable.
    Ablate(egonav::train::ablate::AblateArgs),
    /// Egocentric ETH/UCY benchmark: every pedestrian as the camera wearer in
    /// turn; writes OUT/<scene>/{train,test}.egd and OUT/<scene>/val/val.egd,
    /// reports coverage and a constant-velocity check on each test split.
    EthUcy {
        /// The ETH/UCY folder (scene folders with train/val/test, and maps/).
        #[arg(long)]
        data: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Comma-separated leave-one-out scenes (default: every scene folder found).
        #[arg(long, value_delimiter = ',')]
        scenes: Option<Vec<String>>,
        /// Ticks between consecutive samples of a wearer's track.
        #[arg(long, default_value_t = 1)]
        stride: usize,
        /// No semantic/depth maps (much faster).
        #[arg(long)]
        no_maps: bool,
        /// No occlusion between people or by walls.
        #[arg(long)]
        no_occlusion: bool,
    },
    /// Draw one sample of a dataset (directory or .egd file) as SVG: floor
    /// plan, camera view with boxes and keypoints, semantic and depth maps.
    Show {
        dataset: PathBuf,
        /// Sample number in the file (0-based).
        #[arg(long, default_value_t = 0)]
        index: u64,
        /// For a dataset directory: train or test (default: the first in the manifest).
        #[arg(long)]
        split: Option<String>,
        #[arg(long)]
        out: PathBuf,
    },
}

fn scene(name: &str) -> Result<SceneKind, String> {
    SceneKind::from_name(name).ok_or_else(|| {
        let known: Vec<_> = SceneKind::ALL.iter().map(|s| s.name()).collect();
        format!("unknown scene `{name}` (known: {})", known.join(", "))
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Gen {
            out,
            seed,
            train,
            test,
            scenes,
            holdout,
            episode_seconds,
            stride,
            fps,
            noise,
            no_occlusion,
            recordings,
            recording_seconds,
            jobs,
        } => (|| {
            let scenes = match scenes {
                Some(v) => v.iter().map(|s| scene(s)).collect::<Result<Vec<_>, _>>()?,
                None => SceneKind::ALL.to_vec(),
            };
            let holdout = holdout.map(|h| scene(&h)).transpose()?;
            if holdout.is_some_and(|h| !scenes.contains(&h))
                || (holdout.is_some() && scenes.len() < 2)
            {
                return Err("--holdout must be one of at least two --scenes".to_string());
            }
            let cfg = GenConfig {
                seed,
                train,
                test,
                scenes,
                holdout,
                episode_s: episode_seconds,
                stride,
                fps,
                occlusion: !no_occlusion,
                noise: if noise {
                    NoiseConfig::realistic()
                } else {
                    NoiseConfig::default()
                },
                jobs,
            };
            run_gen(&cfg, &out, recordings, recording_seconds)
        })(),
        Cmd::Stats { dataset } => run_stats(&dataset).map_err(|e| e.to_string()),
        Cmd::Train(a) => egonav::train::cli::train(&a),
        Cmd::Eval(a) => egonav::train::cli::eval(&a),
        Cmd::Ablate(a) => egonav::train::ablate::ablate(&a),
        Cmd::EthUcy {
            data,
            out,
            scenes,
            stride,
            no_maps,
            no_occlusion,
        } => {
            let cfg = egonav::data::eth_ucy::ConvertConfig {
                stride: stride.max(1),
                maps: !no_maps,
                occlusion: !no_occlusion,
                ..Default::default()
            };
            run_eth_ucy(&data, &out, scenes, &cfg)
        }
        Cmd::Show {
            dataset,
            index,
            split,
            out,
        } => run_show(&dataset, index, split.as_deref(), &out),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("egonav-train: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run_gen(cfg: &GenConfig, out: &Path, recordings: usize, rec_s: f32) -> Result<(), String> {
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
    let mut ecfg = egonav::data::synth::episode_config(cfg, kind, seed);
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
            egonav::data::synth::GENERATOR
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

fn run_stats(path: &Path) -> Result<(), DataError> {
    let mut st = Plausibility::default();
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
    print!("{}", st.report());
    Ok(())
}

fn run_eth_ucy(
    data: &Path,
    out: &Path,
    scenes: Option<Vec<String>>,
    cfg: &egonav::data::eth_ucy::ConvertConfig,
) -> Result<(), String> {
    use egonav::data::eth_ucy::{convert_scene, reference_cv};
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
    let mut cv_rows = Vec::new();
    for scene in &scenes {
        let t = Instant::now();
        let reps = convert_scene(data, scene, out, cfg, &mut |m| eprintln!("  {m}"))
            .map_err(|e| e.to_string())?;
        if reps.is_empty() {
            return Err(format!("{}: no trajectory files", data.join(scene).display()));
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
    println!("done in {:.1} s into {}", t0.elapsed().as_secs_f32(), out.display());
    Ok(())
}

fn run_show(path: &Path, index: u64, split: Option<&str>, out: &Path) -> Result<(), String> {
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
    let svg = egonav::data::picture::sample_svg(&sample, &Camera::default());
    std::fs::write(out, svg).map_err(|e| format!("{}: {e}", out.display()))?;
    println!(
        "{}: sample {index} ({}) drawn to {}",
        r.name(),
        sample.meta.id,
        out.display()
    );
    Ok(())
}
