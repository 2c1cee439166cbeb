//! `egonav-train`: the trainer's side of the project (behind the `train`
//! feature, so the runtime binary never builds it): datasets (`gen`,
//! `eth-ucy`, `tiss`, `stats`, `show`) and experiments (`train`, `eval`,
//! `ablate`, `closed-loop`). It parses the arguments and dispatches; the
//! commands themselves live in the library (`egonav::train::cli` and
//! `egonav::train::tools`).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

// The ndarray backend allocates per op; with the system allocator it spent more
// time in the kernel than in user code (docs/trainer-speed.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use egonav::data::synth::GenConfig;
use egonav::sim::world::{NoiseConfig, SceneKind};
use egonav::train::tools::{
    ClosedLoopArgs, ConvertArgs, run_closed_loop, run_eth_ucy, run_gen, run_show, run_stats,
    run_tiss, run_trajnet, scene,
};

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
        /// No semantic/depth maps (several times faster; for `stats`).
        #[arg(long)]
        no_maps: bool,
        /// Also write this many recordings (frames, recording format) to OUT/recordings.
        #[arg(long, default_value_t = 0)]
        recordings: usize,
        #[arg(long, default_value_t = 30.0)]
        recording_seconds: f32,
        /// Worker threads (the output does not depend on it).
        #[arg(long, default_value_t = 1)]
        jobs: usize,
    },
    /// Plausibility statistics of a dataset directory (all splits) or one .egd
    /// file; with --against, the calibration table of it against the other
    /// datasets pooled (e.g. the real ETH/UCY test splits).
    Stats {
        dataset: PathBuf,
        /// Datasets (directories or .egd files, comma-separated or repeated) pooled as the reference.
        #[arg(long, value_delimiter = ',', num_args = 1..)]
        against: Vec<PathBuf>,
    },
    /// Train the CXA-Transformer (resumable run directory) and export model.egm;
    /// several --data train on their union, --init fine-tunes a model.
    Train(egonav::train::cli::TrainCmd),
    /// Evaluate model files and constant velocity on a dataset's test split.
    Eval(egonav::train::cli::EvalArgs),
    /// The paper's Tables I-III (Markdown, CSV) and Figs. 6b/7 (SVG), resumable.
    Ablate(egonav::train::ablate::AblateArgs),
    /// The paper's TISS pickles into a dataset directory: every `*.pkl` /
    /// `*.pickle` file of --data whose name contains `train` goes to the
    /// train split, `test` to the test split.
    Tiss {
        /// Folder of the TISS pickle files.
        #[arg(long)]
        data: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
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
        #[command(flatten)]
        conv: ConvertArgs,
        /// Also write, per scene, this many real-motion walks (`.egr`, 15 fps)
        /// to OUT/recordings: the longest tracks of its test recording as the wearer.
        #[arg(long, default_value_t = 0)]
        recordings: usize,
        /// Cut each walk to this many seconds (0: the whole track).
        #[arg(long, default_value_t = 0.0)]
        recording_seconds: f64,
        /// Write only the walks, no dataset.
        #[arg(long)]
        recordings_only: bool,
    },
    /// TrajNet's training files (Stanford Drone, PETS 2009, UCY arxiepiskopi)
    /// through the ETH/UCY converter, open floor: OUT/train.egd and
    /// OUT/val/val.egd (the last 20 % in time of every recording).
    Trajnet {
        /// The TrajNet folder (stanford/, crowds/, mot/).
        #[arg(long)]
        data: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        conv: ConvertArgs,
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
    /// Closed-loop walks (issue 18): a simulated blind wearer follows the
    /// runtime's cues through the crowd world, against no guidance and the
    /// sighted walker; outcome table, a picture per walk, resumable.
    ClosedLoop(ClosedLoopArgs),
    /// Train the people forecaster (the others' motion) on ETH/UCY and
    /// TrajNet tracks, one scene held out: model.egm and model-int8.egm.
    PeopleTrain(egonav::train::people::PeopleTrainCmd),
    /// People forecasters against constant velocity at 1, 2, 3 s per scene.
    PeopleEval(egonav::train::people::PeopleEvalCmd),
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
            no_maps,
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
                maps: !no_maps,
                noise: if noise {
                    NoiseConfig::realistic()
                } else {
                    NoiseConfig::default()
                },
                jobs,
            };
            run_gen(&cfg, &out, recordings, recording_seconds)
        })(),
        Cmd::Stats { dataset, against } => run_stats(&dataset, &against).map_err(|e| e.to_string()),
        Cmd::Train(a) => egonav::train::cli::train(&a),
        Cmd::Eval(a) => egonav::train::cli::eval(&a),
        Cmd::Ablate(a) => egonav::train::ablate::ablate(&a),
        Cmd::Tiss { data, out } => run_tiss(&data, &out),
        Cmd::EthUcy {
            data,
            out,
            scenes,
            conv,
            recordings,
            recording_seconds,
            recordings_only,
        } => {
            let walks = (recordings, recording_seconds);
            run_eth_ucy(&data, &out, scenes, &conv.config(), walks, recordings_only)
        }
        Cmd::Trajnet { data, out, conv } => {
            run_trajnet(&data, &out, &egonav::data::trajnet::config(&conv.config()))
        }
        Cmd::Show {
            dataset,
            index,
            split,
            out,
        } => run_show(&dataset, index, split.as_deref(), &out),
        Cmd::ClosedLoop(a) => run_closed_loop(&a),
        Cmd::PeopleTrain(a) => egonav::train::people::people_train(&a),
        Cmd::PeopleEval(a) => egonav::train::people::people_eval(&a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("egonav-train: {e}");
            ExitCode::FAILURE
        }
    }
}
