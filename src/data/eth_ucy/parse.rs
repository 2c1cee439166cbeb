//! The ETH/UCY text files as they are: pedestrian tracks (`frame id x y`
//! rows) resampled to ticks with headings, and a scene's obstacle
//! segments; errors name the file and line. No egocentric view here.

use super::*;

/// A bad input file: which file, which line (1-based) if any, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct EthError {
    pub file: String,
    pub line: Option<usize>,
    pub msg: String,
}

impl std::fmt::Display for EthError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}: line {l}: {}", self.file, self.msg),
            None => write!(f, "{}: {}", self.file, self.msg),
        }
    }
}

impl std::error::Error for EthError {}

impl From<DataError> for EthError {
    fn from(e: DataError) -> Self {
        EthError {
            file: e.file.clone(),
            line: None,
            msg: e.kind.to_string(),
        }
    }
}

pub(super) fn err(file: &str, line: Option<usize>, msg: impl Into<String>) -> EthError {
    EthError {
        file: file.to_string(),
        line,
        msg: msg.into(),
    }
}

/// One annotation: frame id, pedestrian id, world position (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    pub frame: f64,
    pub ped: u32,
    pub x: f32,
    pub y: f32,
}

/// A parsed trajectory file.
#[derive(Clone, Debug)]
pub struct Recording {
    /// File stem, e.g. `crowds_zara01_train`.
    pub name: String,
    /// Seconds per annotation step (see [`step_seconds`]).
    pub step_s: f64,
    /// Frame ids per annotation step (10 in every standard file).
    pub frame_step: f64,
    pub rows: Vec<Row>,
}

impl Recording {
    /// The recording without its `_train`/`_val` suffix (what `Meta::scene` holds).
    pub(crate) fn base_name(&self) -> &str {
        let n = self.name.as_str();
        n.strip_suffix("_train")
            .or_else(|| n.strip_suffix("_val"))
            .unwrap_or(n)
    }
    pub(crate) fn seconds_per_frame_id(&self) -> f64 {
        self.step_s / self.frame_step
    }
}

/// True seconds per annotation step of a file, from its name (the ETH caveat).
pub(crate) fn step_seconds(file_name: &str) -> f64 {
    if file_name.starts_with("biwi_eth") {
        ETH_STEP_S
    } else {
        STEP_S
    }
}

/// The `maps/` folder holding a recording's obstacles.
pub(crate) fn map_dir_for(file_name: &str) -> Option<&'static str> {
    if file_name.starts_with("biwi_eth") {
        Some("eth")
    } else if file_name.starts_with("biwi_hotel") {
        Some("hotel")
    } else if file_name.starts_with("crowds_zara") {
        Some("zara")
    } else if file_name.starts_with("students") || file_name.starts_with("uni_examples") {
        Some("univ")
    } else {
        None
    }
}

fn finite(file: &str, line: usize, what: &str, s: &str) -> Result<f64, EthError> {
    let v: f64 = s
        .parse()
        .map_err(|_| err(file, Some(line), format!("{what} `{s}` is not a number")))?;
    if !v.is_finite() {
        return Err(err(
            file,
            Some(line),
            format!("{what} is {s}, not a finite number"),
        ));
    }
    Ok(v)
}

/// Parses `frame ped x y` lines (tabs or spaces); `name` is what errors call the file.
pub(crate) fn parse_tracks_str(name: &str, text: &str, step_s: f64) -> Result<Recording, EthError> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let ln = i + 1;
        let cols: Vec<&str> = line.split_whitespace().collect();
        if cols.is_empty() {
            continue;
        }
        if cols.len() != 4 {
            return Err(err(
                name,
                Some(ln),
                format!("expected 4 columns (frame ped x y), found {}", cols.len()),
            ));
        }
        let frame = finite(name, ln, "frame id", cols[0])?;
        let ped = finite(name, ln, "pedestrian id", cols[1])?;
        // 1e9 frame ids is over a year of video: beyond it is damage, not data.
        if !(0.0..=1e9).contains(&frame) || ped < 0.0 || ped.fract() != 0.0 || ped > u32::MAX as f64
        {
            return Err(err(
                name,
                Some(ln),
                "frame id must be within 0..=1e9, pedestrian id a non-negative whole number",
            ));
        }
        let x = finite(name, ln, "x", cols[2])?;
        let y = finite(name, ln, "y", cols[3])?;
        if x.abs() > 1e5 || y.abs() > 1e5 {
            return Err(err(name, Some(ln), "position beyond 100 km: not metres"));
        }
        rows.push(Row {
            frame,
            ped: ped as u32,
            x: x as f32,
            y: y as f32,
        });
    }
    if rows.is_empty() {
        return Err(err(name, None, "no annotations"));
    }
    // The annotation step is the commonest frame-id difference between a
    // pedestrian's consecutive annotations (10 in the standard files, 2 in
    // PETS09-S2L1, whose tracks alternate odd and even ids, so the file's
    // frame ids step by 1); a stray odd frame id must not halve the time scale.
    let mut by_ped: Vec<(u32, f64)> = rows.iter().map(|r| (r.ped, r.frame)).collect();
    by_ped.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    by_ped.dedup();
    let mut diffs: BTreeMap<u64, usize> = BTreeMap::new();
    for w in by_ped.windows(2).filter(|w| w[0].0 == w[1].0) {
        *diffs
            .entry(((w[1].1 - w[0].1) * 1000.0).round() as u64)
            .or_default() += 1;
    }
    let frame_step = diffs
        .iter()
        .max_by_key(|(d, n)| (**n, std::cmp::Reverse(**d)))
        .map_or(10.0, |(d, _)| *d as f64 / 1000.0);
    let frame_step = if frame_step > 0.0 { frame_step } else { 10.0 };
    let stem = Path::new(name)
        .file_stem()
        .map_or(name.to_string(), |s| s.to_string_lossy().into_owned());
    Ok(Recording {
        name: stem,
        step_s,
        frame_step,
        rows,
    })
}

/// Reads a trajectory file; the step length comes from its name.
pub(crate) fn parse_tracks(path: &Path) -> Result<Recording, EthError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| err(&name, None, e.to_string()))?;
    let file = path
        .file_name()
        .map_or(String::new(), |f| f.to_string_lossy().into_owned());
    parse_tracks_str(&name, &text, step_seconds(&file))
}

/// A track on the 2 Hz grid: positions at ticks `k0, k0 + 1, ...` (tick k at `k / TICK_HZ` s).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct TickTrack {
    /// Unique within a recording (a pedestrian whose track has a gap gets several).
    pub id: u32,
    pub ped: u32,
    pub k0: i64,
    pub pos: Vec<[f32; 2]>,
}

impl TickTrack {
    pub(crate) fn at(&self, k: i64) -> Option<[f32; 2]> {
        let i = k - self.k0;
        (i >= 0)
            .then(|| self.pos.get(i as usize).copied())
            .flatten()
    }
    #[cfg(test)]
    pub(crate) fn end(&self) -> i64 {
        self.k0 + self.pos.len() as i64
    }
}

/// Resamples every pedestrian to the tick grid by linear interpolation. A gap
/// of more than 1.5 annotation steps breaks a track: nothing is invented across it.
pub(crate) fn resample(rec: &Recording, tick_s: f64) -> Vec<TickTrack> {
    let spf = rec.seconds_per_frame_id();
    let mut by_ped: BTreeMap<u32, Vec<(f64, [f32; 2])>> = BTreeMap::new();
    for r in &rec.rows {
        by_ped
            .entry(r.ped)
            .or_default()
            .push((r.frame * spf, [r.x, r.y]));
    }
    let mut out = Vec::new();
    for (ped, mut pts) in by_ped {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        pts.dedup_by(|b, a| b.0 == a.0);
        let mut start = 0;
        for i in 1..=pts.len() {
            let broken = i == pts.len() || pts[i].0 - pts[i - 1].0 > 1.5 * rec.step_s;
            if !broken {
                continue;
            }
            let run = &pts[start..i];
            start = i;
            let (t0, t1) = (run[0].0, run[run.len() - 1].0);
            // A small tolerance, so a tick on an annotation is not lost to rounding.
            let k0 = ((t0 - 1e-6) / tick_s).ceil() as i64;
            let k1 = ((t1 + 1e-6) / tick_s).floor() as i64;
            if k1 < k0 {
                continue;
            }
            let mut pos = Vec::with_capacity((k1 - k0 + 1) as usize);
            let mut j = 0;
            for k in k0..=k1 {
                let t = k as f64 * tick_s;
                while j + 1 < run.len() - 1 && run[j + 1].0 < t {
                    j += 1;
                }
                let (ta, pa) = run[j];
                let (tb, pb) = run[(j + 1).min(run.len() - 1)];
                let a = if tb > ta {
                    ((t - ta) / (tb - ta)).clamp(0.0, 1.0)
                } else {
                    0.0
                } as f32;
                pos.push([pa[0] + (pb[0] - pa[0]) * a, pa[1] + (pb[1] - pa[1]) * a]);
            }
            out.push(TickTrack {
                id: out.len() as u32,
                ped,
                k0,
                pos,
            });
        }
    }
    out
}

/// Seconds of history a heading is taken over (two ticks at 2 Hz).
pub(crate) const HEADING_SPAN_S: f32 = 1.0;

/// Heading at every sample (radians, positive from +z towards +x) from the
/// velocity over the last [`HEADING_SPAN_S`] up to it (less at the start of
/// a track, none at its first sample); slower than [`MIN_HEADING_SPEED`]
/// keeps the previous heading, and before the first walking step there is
/// none (`None`).
///
/// Causal on purpose: no heading sees a later position. A span centred on
/// the sample, or a standing start given its first walking heading, would
/// put the future into the observed poses' orientation, which a real
/// camera's orientation does not carry.
pub(crate) fn headings(pos: &[[f32; 2]], dt: f32) -> Vec<Option<f32>> {
    let span = ((HEADING_SPAN_S / dt).round() as usize).max(1);
    let mut cur = None;
    (0..pos.len())
        .map(|k| {
            let lo = k.saturating_sub(span);
            if k > lo {
                let t = (k - lo) as f32 * dt;
                let (vx, vz) = ((pos[k][0] - pos[lo][0]) / t, (pos[k][1] - pos[lo][1]) / t);
                if vx.hypot(vz) >= MIN_HEADING_SPEED {
                    cur = Some(vx.atan2(vz));
                }
            }
            cur
        })
        .collect()
}

/// Obstacles of a scene on the floor plane.
#[derive(Clone, Debug, Default)]
pub(crate) struct SceneGeometry {
    /// Segments as walls, circles as round obstacles: what the camera sees.
    pub layout: Layout,
    /// The annotated area's limits. Not rendered: they bound the annotation,
    /// not walls anyone could see (Zara's and Univ's are the video frame).
    pub boundary: Vec<[f32; 4]>,
}

/// Parses `obstacles_world.txt`: `l x1 y1 x2 y2 thickness`, `c x y r`, a `-`
/// line between obstacles and boundary. Segment thickness is a drawing width
/// and is ignored.
pub(crate) fn parse_obstacles_str(name: &str, text: &str) -> Result<SceneGeometry, EthError> {
    let mut g = SceneGeometry::default();
    let mut boundary = false;
    for (i, line) in text.lines().enumerate() {
        let ln = i + 1;
        let cols: Vec<&str> = line.split_whitespace().collect();
        match cols.first().copied() {
            None => {}
            Some("-") if cols.len() == 1 => boundary = true,
            Some("l") => {
                if cols.len() != 6 && cols.len() != 5 {
                    return Err(err(
                        name,
                        Some(ln),
                        format!(
                            "segment needs `l x1 y1 x2 y2 thickness`, found {} columns",
                            cols.len()
                        ),
                    ));
                }
                let mut v = [0.0f32; 4];
                for (j, c) in cols[1..5].iter().enumerate() {
                    v[j] = finite(name, ln, "coordinate", c)? as f32;
                }
                if boundary {
                    g.boundary.push(v);
                } else {
                    g.layout.walls.push(v);
                }
            }
            Some("c") => {
                if cols.len() != 4 {
                    return Err(err(
                        name,
                        Some(ln),
                        format!("circle needs `c x y r`, found {} columns", cols.len()),
                    ));
                }
                let x = finite(name, ln, "x", cols[1])? as f32;
                let y = finite(name, ln, "y", cols[2])? as f32;
                let r = finite(name, ln, "radius", cols[3])? as f32;
                if r <= 0.0 {
                    return Err(err(name, Some(ln), "radius must be positive"));
                }
                if !boundary {
                    g.layout.pillars.push([x, y, r]);
                }
            }
            Some(other) => {
                return Err(err(
                    name,
                    Some(ln),
                    format!("unknown shape `{other}` (expected l, c or -)"),
                ));
            }
        }
    }
    Ok(g)
}

pub(crate) fn parse_obstacles(path: &Path) -> Result<SceneGeometry, EthError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| err(&name, None, e.to_string()))?;
    parse_obstacles_str(&name, &text)
}
