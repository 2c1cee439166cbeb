//! Samples of the runtime's own tracks: what `egonav-train closed-loop
//! --people-harvest DIR` keeps of the people the loop's camera and tracker
//! saw (the features of each track as the runtime drew them, and the head
//! that would have given the world's true future), read back for training.
//!
//! Why: the tracker's errors are not the noise of a drawn-up model. In the
//! loop the runtime's tracks are 0.4 m off the truth at 2–4 m and several
//! metres at 12 m (docs/people-forecaster.md), with range biases a model
//! can learn from the track's own position and uncertainty. A file per
//! walk, named `<fold>-<walk seed>.bin`; a fold's model never trains on
//! the walks of the recording it is tested on.

use std::path::{Path, PathBuf};

use crate::model::people::{HIST_STEPS, INPUTS, OUTPUTS};
use crate::sim::closed_loop::HARVEST_MAGIC;

/// Fixed samples: `[n][INPUTS]` features and `[n][OUTPUTS]` heads.
#[derive(Clone, Debug, Default)]
pub struct Fixed {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
}

impl Fixed {
    pub fn len(&self) -> usize {
        self.x.len() / INPUTS
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// The harvested samples of a fold: training and validation walks.
#[derive(Clone, Debug, Default)]
pub struct Harvested {
    pub train: Fixed,
    pub val: Fixed,
    pub describe: String,
}

/// Every fifth walk (by its seed) is validation.
const VAL_EVERY: u64 = 5;

fn read_file(path: &Path, out: &mut Fixed) -> Result<(), String> {
    let b = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let bad = |m: &str| format!("{}: {m}", path.display());
    if b.len() < 16 || b[..8] != HARVEST_MAGIC {
        return Err(bad("not a people harvest (bad magic)"));
    }
    let dims = [
        u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize,
        u32::from_le_bytes([b[12], b[13], b[14], b[15]]) as usize,
    ];
    if dims != [INPUTS, OUTPUTS] {
        return Err(bad(&format!(
            "made for {} features and {} outputs, this build has {INPUTS} and {OUTPUTS}",
            dims[0], dims[1]
        )));
    }
    let body = &b[16..];
    let row = 4 * (INPUTS + OUTPUTS);
    if !body.len().is_multiple_of(row) {
        return Err(bad("truncated (not a whole number of samples)"));
    }
    for s in body.chunks_exact(row) {
        let v: Vec<f32> = s
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if v.iter().any(|x| !x.is_finite()) {
            return Err(bad("a sample is not finite"));
        }
        out.x.extend_from_slice(&v[..INPUTS]);
        out.y.extend_from_slice(&v[INPUTS..]);
    }
    Ok(())
}

/// The harvests of `dirs` but the walks of fold `holdout` (`none`: all).
pub fn load(dirs: &[PathBuf], holdout: &str) -> Result<Harvested, String> {
    let mut h = Harvested::default();
    let mut counts: Vec<(String, usize)> = Vec::new();
    for dir in dirs {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| format!("{}: {e}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "bin"))
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(format!("{}: no harvest files (*.bin)", dir.display()));
        }
        for f in files {
            let stem = f
                .file_stem()
                .map_or(String::new(), |s| s.to_string_lossy().into_owned());
            let Some((fold, seed)) = stem.split_once('-') else {
                return Err(format!("{}: not named <fold>-<seed>.bin", f.display()));
            };
            let seed: u64 = seed
                .parse()
                .map_err(|_| format!("{}: not named <fold>-<seed>.bin", f.display()))?;
            if fold == holdout {
                continue;
            }
            let part = if seed.is_multiple_of(VAL_EVERY) {
                &mut h.val
            } else {
                &mut h.train
            };
            let before = part.len();
            read_file(&f, part)?;
            let n = part.len() - before;
            match counts.iter_mut().find(|(k, _)| k == fold) {
                Some(c) => c.1 += n,
                None => counts.push((fold.to_string(), n)),
            }
        }
    }
    h.describe = format!(
        "the runtime's own tracks from closed-loop walks ({}; fold {holdout} left out; every {VAL_EVERY}th walk validation): {} train + {} val samples ({})",
        dirs.iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        h.train.len(),
        h.val.len(),
        counts
            .iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(h)
}

/// Mirrors one sample across the person's walking axis (x → −x in the
/// features' frame): the x of every vector feature and of every step.
pub fn mirror(x: &mut [f32], y: &mut [f32]) {
    let mut xs = vec![0usize];
    xs.extend((0..HIST_STEPS).map(|k| 2 + 2 * k));
    let w = 3 + 2 * HIST_STEPS;
    xs.extend([w, w + 2, w + 4]);
    for i in xs {
        x[i] = -x[i];
    }
    for v in y.iter_mut().step_by(2) {
        *v = -*v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forecast::{GroundSample, TrackEstimate, Wearer};
    use crate::model::people::{Turn, features};

    #[test]
    fn mirroring_the_features_is_mirroring_the_world() {
        let now = TrackEstimate {
            id: 1,
            pos: [1.0, 4.0],
            vel: [0.3, -1.0],
            pos_sd: 0.2,
            vel_sd: 0.1,
            unseen_s: 0.0,
        };
        let w = Wearer {
            t_us: 3_000_000,
            vel: [0.2, 1.1],
            plan: [0.5, 0.9],
            odo: [0.0; 2],
        };
        let h: Vec<GroundSample> = (0..=20)
            .map(|i| GroundSample {
                t_us: 1_000_000 + i * 100_000,
                rel: [1.6 - 0.03 * i as f32, 6.0 - 0.1 * i as f32],
            })
            .collect();
        let flip = |v: [f32; 2]| [-v[0], v[1]];
        let m_now = TrackEstimate {
            pos: flip(now.pos),
            vel: flip(now.vel),
            ..now
        };
        let m_w = Wearer {
            vel: flip(w.vel),
            plan: flip(w.plan),
            ..w
        };
        let m_h: Vec<GroundSample> = h
            .iter()
            .map(|s| GroundSample {
                rel: flip(s.rel),
                ..*s
            })
            .collect();
        let (mut x, _) = features(&w, &now, &h);
        let (mx, mt) = features(&m_w, &m_now, &m_h);
        assert_ne!(mt, Turn::of(now.vel));
        mirror(&mut x, &mut [0.0; OUTPUTS]);
        for (a, b) in x.iter().zip(&mx) {
            assert!((a - b).abs() < 1e-4, "{x:?}\n{mx:?}");
        }
    }

    #[test]
    fn harvests_are_read_back_and_the_held_out_fold_is_left_out() {
        let dir = std::env::temp_dir().join(format!("egonav-harvest-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut h = crate::sim::closed_loop::Harvest::default();
        h.samples = (0..2 * (INPUTS + OUTPUTS)).map(|i| i as f32).collect();
        for name in ["eth-1.bin", "eth-5.bin", "zara1-2.bin"] {
            std::fs::write(dir.join(name), h.to_bytes()).unwrap();
        }
        let all = load(std::slice::from_ref(&dir), "none").unwrap();
        assert_eq!((all.train.len(), all.val.len()), (4, 2));
        assert_eq!(all.train.x[INPUTS], (INPUTS + OUTPUTS) as f32);
        assert_eq!(all.train.y[0], INPUTS as f32);
        let fold = load(std::slice::from_ref(&dir), "eth").unwrap();
        assert_eq!((fold.train.len(), fold.val.len()), (2, 0));
        std::fs::write(dir.join("zara2-3.bin"), &h.to_bytes()[..40]).unwrap();
        let e = load(std::slice::from_ref(&dir), "none").unwrap_err();
        assert!(e.contains("zara2-3.bin") && e.contains("truncated"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
