//! From maps to codes and back to the samples: the per-cell baseline a
//! reconstruction must beat, the distinct maps of a sample set, and the
//! encoding of samples' map streams into the codes a trajectory model reads.

use super::*;

/// The baseline a reconstruction must beat: per cell, the training maps'
/// majority class (semantics), or majority return/no-return and mean metres
/// over returns (depth), scored on `test`.
pub fn per_cell_baseline(kind: MapKind, train: &[&SceneMap], test: &[&SceneMap]) -> Recon {
    let Some(first) = train.first() else {
        return Recon::default();
    };
    let hw = first.cells.len();
    let mut counts = vec![[0u32; 256]; hw];
    let mut sum_m = vec![0f64; hw];
    for m in train.iter().filter(|m| m.cells.len() == hw) {
        for (i, &c) in m.cells.iter().enumerate() {
            counts[i][c as usize] += 1;
            if c != DEPTH_NONE {
                sum_m[i] += (c as f32 * DEPTH_UNIT_M) as f64;
            }
        }
    }
    let mut t = Tally::default();
    for m in test.iter().filter(|m| m.cells.len() == hw) {
        for (i, &truth) in m.cells.iter().enumerate() {
            let c = &counts[i];
            let class = (0..256).max_by_key(|&k| c[k]).unwrap_or(0) as u8;
            let hits: u32 = c[..DEPTH_NONE as usize].iter().sum();
            let pred_none = c[DEPTH_NONE as usize] > hits;
            let pred_m = (sum_m[i] / hits.max(1) as f64) as f32;
            t.add(kind, truth, class, pred_none, pred_m);
        }
    }
    t.recon(kind, test.len())
}

/// The distinct maps of one kind in some samples, in sample order.
pub fn distinct_maps(samples: &[Sample], kind: MapKind) -> Vec<&SceneMap> {
    let mut seen = HashSet::new();
    let mut out = Vec::new();
    for s in samples {
        let seq = match kind {
            MapKind::Semantics => &s.semantics,
            MapKind::Depth => &s.depth,
        };
        if let SceneSeq::Maps(maps) = seq {
            for m in maps {
                let mut h = std::collections::hash_map::DefaultHasher::new();
                (m.width, m.height, &m.cells[..]).hash(&mut h);
                if seen.insert(h.finish()) {
                    out.push(m);
                }
            }
        }
    }
    out
}

/// Replaces every `SceneSeq::Maps` of a kind that has an encoder by the
/// runtime encoder's codes (so features are what the board computes). Uses
/// up to two threads.
pub fn encode_samples(
    samples: &mut [Sample],
    sem: Option<&SceneEncoder>,
    depth: Option<&SceneEncoder>,
) -> Result<(), String> {
    for e in [sem, depth].into_iter().flatten() {
        e.validate()?;
    }
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(2);
    let per = samples.len().div_ceil(threads).max(1);
    std::thread::scope(|s| {
        let jobs: Vec<_> = samples
            .chunks_mut(per)
            .map(|chunk| {
                s.spawn(move || -> Result<(), String> {
                    let mut sc = [sem.map(EncoderScratch::new), depth.map(EncoderScratch::new)];
                    for smp in chunk.iter_mut() {
                        for (slot, (enc, seq)) in
                            [(sem, &mut smp.semantics), (depth, &mut smp.depth)]
                                .into_iter()
                                .enumerate()
                        {
                            let (Some(enc), SceneSeq::Maps(maps)) = (enc, &*seq) else {
                                continue;
                            };
                            let scratch = sc[slot].as_mut().expect("scratch per encoder");
                            let mut codes = Vec::with_capacity(maps.len());
                            for m in maps {
                                let mut c = vec![0f32; enc.code_dim as usize];
                                enc.encode(m, scratch, &mut c).map_err(|e| {
                                    format!(
                                        "sample {}: {} map: {e}",
                                        smp.meta.id,
                                        enc.kind().name()
                                    )
                                })?;
                                codes.push(c);
                            }
                            *seq = SceneSeq::Codes(codes);
                        }
                    }
                    Ok(())
                })
            })
            .collect();
        jobs.into_iter().try_for_each(|j| {
            j.join()
                .map_err(|_| "scene encoding thread panicked".to_string())?
        })
    })
}

/// [`encode_samples`] with whichever of `encoders` there are (a model file's).
pub fn encode_with(samples: &mut [Sample], encoders: &[SceneEncoder]) -> Result<(), String> {
    let find = |k| encoders.iter().find(|e: &&SceneEncoder| e.kind() == k);
    encode_samples(samples, find(MapKind::Semantics), find(MapKind::Depth))
}

/// Scene codes for a trajectory model: encoders for the map streams among
/// `modalities`, trained on
/// `train`'s maps with [`train_scene_encoders`] (or read back from `cache`,
/// written on the first call, so a resumed run or the next ablation row reuses
/// them), then every map of `train` and `test` replaced by its code. Returns
/// the encoders, for the model file. Samples without maps are left as they are.
pub(crate) fn codes_from_maps(
    cache: &std::path::Path,
    train: &mut [Sample],
    test: &mut [Sample],
    modalities: &[crate::model::Modality],
    epochs: usize,
) -> Result<Vec<SceneEncoder>, String> {
    let has_maps = |k: MapKind| !distinct_maps(&train[..train.len().min(64)], k).is_empty();
    let kinds: Vec<MapKind> = [MapKind::Semantics, MapKind::Depth]
        .into_iter()
        .filter(|&k| modalities.iter().any(|m| m.map() == Some(k)) && has_maps(k))
        .collect();
    if kinds.is_empty() {
        return Ok(Vec::new());
    }
    type Pair = (Option<SceneEncoder>, Option<SceneEncoder>);
    let covers = |p: &Pair| {
        kinds.iter().all(|k| match k {
            MapKind::Semantics => p.0.is_some(),
            MapKind::Depth => p.1.is_some(),
        })
    };
    let cached: Option<Pair> = std::fs::read(cache)
        .ok()
        .and_then(|b| postcard::from_bytes(&b).ok())
        .filter(covers);
    let (sem, depth) = match cached {
        Some(p) => p,
        None => {
            let names: Vec<_> = kinds.iter().map(|k| k.name()).collect();
            eprintln!(
                "{}: training the {} autoencoder(s), {epochs} epochs",
                cache.display(),
                names.join(" and ")
            );
            let p = train_scene_encoders(train, &kinds, crate::data::CODE_DIM, epochs, 0, |ep| {
                eprintln!("  {}", ep.line())
            })?;
            let bytes = postcard::to_stdvec(&p).map_err(|e| e.to_string())?;
            std::fs::write(cache, bytes).map_err(|e| format!("{}: {e}", cache.display()))?;
            p
        }
    };
    let encoders: Vec<SceneEncoder> = sem
        .into_iter()
        .chain(depth)
        .filter(|e| kinds.contains(&e.kind()))
        .collect();
    for set in [train, test] {
        encode_with(set, &encoders)?;
    }
    Ok(encoders)
}
