//! Trains the two scene autoencoders on a dataset's training maps, scores
//! them on its test maps against the per-cell baseline, and times the
//! runtime encoder.
//!
//! `cargo run --release --features train --example scene_ae -- DATA [TRAIN_SAMPLES] [EPOCHS] [MAX_MAPS] [TEST_SAMPLES]`

use std::path::PathBuf;
use std::time::Instant;

use egonav::data::Split;
use egonav::model::scene::{EncoderScratch, MapKind};
use egonav::train::cli::load_split;
use egonav::train::scene_ae::{AeConfig, distinct_maps, fit_autoencoder, per_cell_baseline};

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let data = PathBuf::from(
        args.first()
            .ok_or("usage: scene_ae DATA [TRAIN_SAMPLES] [EPOCHS] [MAX_MAPS] [TEST_SAMPLES]")?,
    );
    let num = |i: usize, d: usize| {
        args.get(i).map_or(Ok(d), |s| {
            s.parse::<usize>().map_err(|e| format!("{s}: {e}"))
        })
    };
    let (n_train, epochs, max_maps, n_test) = (num(1, 0)?, num(2, 5)?, num(3, 0)?, num(4, 0)?);
    let train = load_split(&data, Split::Train, n_train)?;
    let test = load_split(&data, Split::Test, n_test)?;
    for kind in [MapKind::Semantics, MapKind::Depth] {
        let mut fit = distinct_maps(&train, kind);
        let held = distinct_maps(&test, kind);
        if fit.is_empty() || held.is_empty() {
            println!("{}: no maps", kind.name());
            continue;
        }
        if max_maps > 0 {
            // Every n-th map, to spread over the whole set.
            let step = fit.len().div_ceil(max_maps);
            fit = fit.into_iter().step_by(step).collect();
        }
        let cfg = AeConfig::new(kind, fit[0].width, fit[0].height);
        let start = Instant::now();
        let (ae, got) = fit_autoencoder(cfg, &fit, &held, epochs, |e| println!("{}", e.line()))?;
        let base = per_cell_baseline(kind, &fit, &held);
        println!(
            "{}: {} train maps, {} test maps, {:.0} s; test {}; per-cell baseline {}",
            kind.name(),
            fit.len(),
            held.len(),
            start.elapsed().as_secs_f64(),
            got.summary(kind),
            base.summary(kind)
        );
        let enc = ae.export(String::new());
        enc.validate()?;
        let mut scratch = EncoderScratch::new(&enc);
        let mut code = vec![0f32; enc.code_dim as usize];
        let reps = held.len().min(500);
        let t = Instant::now();
        for m in &held[..reps] {
            enc.encode(m, &mut scratch, &mut code)
                .map_err(|e| e.to_string())?;
        }
        println!(
            "{} encoder: {} params, {} MACs dense, encode {:.1} µs per map (one core)",
            kind.name(),
            enc.params(),
            enc.macs(),
            t.elapsed().as_secs_f64() * 1e6 / reps as f64
        );
    }
    Ok(())
}
