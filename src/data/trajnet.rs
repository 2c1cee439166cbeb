//! More real walkers: TrajNet's training files (Stanford Drone Dataset, UCY
//! arxiepiskopi, PETS 2009 S2.L1) through the ETH/UCY sample builder
//! ([`eth_ucy::write_part`]), so they are the same egocentric benchmark
//! with more people and places.
//!
//! The files have no obstacles: every scene is an empty [`SceneGeometry`],
//! open floor, and its semantic and depth maps are rendered of that floor
//! (floor and people, nothing else), so the S stream means what it means
//! elsewhere. The step length comes from each file: its frame-id step
//! (commonest difference along a track) over its folder's frame rate.
//! Tracks whose median speed is below [`MIN_WEARER_SPEED`] (mostly standing
//! agents) or above [`MAX_WEARER_SPEED`] (runners, cyclists) are only ever
//! seen, never the wearer. `val/` is the last
//! [`VAL_FRACTION`] in time of every recording, for epoch selection.

use std::path::{Path, PathBuf};

use super::Split;
use super::eth_ucy::{
    ConvertConfig, EthError, PartReport, Recording, SceneGeometry, manifest, parse_tracks_str,
    write_part,
};

pub(crate) const SOURCE: &str = "trajnet";
/// The terms a model trained on these files inherits (no spaces: one settings token).
pub(crate) const LICENCES: &str = "licences=SDD:CC-BY-NC-SA-3.0(attribution,non-commercial,share-alike);UCY:research-use;PETS2009:research-use";
/// A walker slower than this (median m/s) stands more than it walks: on the
/// full data it keeps 3,016 of 9,152 tracks from being the wearer, most of
/// them in bookstore_0/1, coupa_3, gates_8 and hyang_4.
pub(crate) const MIN_WEARER_SPEED: f32 = super::eth_ucy::WALKING_SPEED;
/// Faster than this (median m/s) is running or cycling, not a walk to guide.
pub(crate) const MAX_WEARER_SPEED: f32 = 2.5;
/// The last fifth in time of every recording is the validation part.
pub(crate) const VAL_FRACTION: f64 = 0.2;
/// The folders and their video frame rates.
pub(crate) const FOLDERS: [(&str, f64); 3] = [("stanford", 30.0), ("crowds", 25.0), ("mot", 7.0)];

/// The converter's settings for TrajNet: source, licences and the wearer
/// speed rule on top of the caller's rendering choices.
pub fn config(base: &ConvertConfig) -> ConvertConfig {
    ConvertConfig {
        source: SOURCE.into(),
        min_wearer_speed: MIN_WEARER_SPEED,
        max_wearer_speed: MAX_WEARER_SPEED,
        note: format!("{LICENCES} val_fraction={VAL_FRACTION}"),
        ..base.clone()
    }
}

/// Parses a TrajNet file recorded at `fps`: the step is the file's frame-id
/// step over that rate (0.4 s at 12 ids and 30 fps, 2/7 s at 2 ids and 7 fps).
pub fn parse_str(name: &str, text: &str, fps: f64) -> Result<Recording, EthError> {
    let mut rec = parse_tracks_str(name, text, 1.0)?;
    rec.step_s = rec.frame_step / fps;
    Ok(rec)
}

/// Every `DATA/<folder>/*.txt` with its folder's frame rate, sorted.
pub fn files(data: &Path) -> Result<Vec<(PathBuf, f64)>, EthError> {
    let mut v = Vec::new();
    for (folder, fps) in FOLDERS {
        let dir = data.join(folder);
        if !dir.is_dir() {
            continue;
        }
        let rd = std::fs::read_dir(&dir).map_err(|e| EthError {
            file: dir.display().to_string(),
            line: None,
            msg: e.to_string(),
        })?;
        let mut f: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "txt"))
            .collect();
        f.sort();
        v.extend(f.into_iter().map(|p| (p, fps)));
    }
    if v.is_empty() {
        return Err(EthError {
            file: data.display().to_string(),
            line: None,
            msg: "no stanford/, crowds/ or mot/ trajectory files".into(),
        });
    }
    Ok(v)
}

/// A recording cut in time: annotations before the cut (the first
/// `1 - fraction` of its frame-id range) and from it on. A track across the
/// cut becomes two, so no moment is in both parts.
pub fn split_in_time(rec: &Recording, fraction: f64) -> (Recording, Recording) {
    let (lo, hi) = rec.rows.iter().fold((f64::MAX, f64::MIN), |(lo, hi), r| {
        (lo.min(r.frame), hi.max(r.frame))
    });
    let cut = lo + (1.0 - fraction) * (hi - lo);
    let part = |early: bool| Recording {
        rows: rec
            .rows
            .iter()
            .filter(|r| (r.frame < cut) == early)
            .copied()
            .collect(),
        ..rec.clone()
    };
    (part(true), part(false))
}

/// Converts `DATA` into `OUT/` (`train.egd`, manifest) and `OUT/val/`
/// (`val.egd`, manifest); `cfg` should come from [`config`].
pub fn convert(
    data: &Path,
    out: &Path,
    cfg: &ConvertConfig,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<PartReport>, EthError> {
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for (path, fps) in files(data)? {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(&path).map_err(|e| EthError {
            file: name.clone(),
            line: None,
            msg: e.to_string(),
        })?;
        let (a, b) = split_in_time(&parse_str(&name, &text, fps)?, VAL_FRACTION);
        train.push((a, SceneGeometry::default(), name.clone()));
        val.push((b, SceneGeometry::default(), name));
    }
    let names: Vec<String> = train.iter().map(|r| r.0.name.clone()).collect();
    let mut reports = Vec::new();
    for (part, recs, dir) in [
        ("train", &train, out.to_path_buf()),
        ("val", &val, out.join("val")),
    ] {
        let (rep, entry) = write_part(&dir, part, Split::Train, recs, cfg, progress)?;
        manifest(cfg, names.clone(), vec![entry], part).save(&dir)?;
        reports.push(rep);
    }
    Ok(reports)
}
