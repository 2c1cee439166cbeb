//! `egonav-train closed-loop`: many walks under every guidance, each walk
//! cached as it finishes (so a stopped run resumes), two at a time (walks
//! are independent), then the outcome tables with paired bootstrap
//! intervals (Markdown and CSV), a picture per early walk, the intervals
//! figure and the distribution of the time to contact at STOP (the
//! trainer's `charts`, hence feature `train`).

use std::fmt::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::charts::{Interval, Series, intervals, lines};
use crate::file::write_atomic;
use crate::guide::CueState;
use crate::sim::world::{Rng, SceneKind};

use super::metrics::Sighting;
use super::{Guidance, LoopConfig, WalkResult, picture, plan, run};

pub use super::metrics::SEEN_S;

/// Walk `i` of a run with seed `seed`: its site (the four in turn) and the
/// first seed from `i` that gives a clear walk.
pub fn walk_of(i: u64, seed: u64, cfg: &LoopConfig) -> Option<(SceneKind, u64)> {
    let scene = SceneKind::ALL[(i % SceneKind::ALL.len() as u64) as usize];
    let mut r = Rng::new(seed).fork(i);
    (0..20)
        .map(|_| r.next_u64())
        .find(|&s| plan(scene, s, cfg).is_some())
        .map(|s| (scene, s))
}

/// Walks with a picture each (the first of every seed): enough to look at,
/// without thousands of files.
const PICTURES: u64 = 20;

fn cached(path: &Path) -> Option<WalkResult> {
    toml::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// One walk of a run, under one guidance.
struct Job {
    seed: u64,
    i: u64,
    scene: SceneKind,
    walk_seed: u64,
    mode: Guidance,
}

fn do_job(j: &Job, cfg: &LoopConfig, dir: &Path) -> Result<WalkResult, String> {
    let stem = format!("{}-{:04}-{}", j.seed, j.i, j.mode.name());
    let path = dir.join(format!("{stem}.toml"));
    if let Some(r) = cached(&path) {
        return Ok(r);
    }
    let (world, goal) = plan(j.scene, j.walk_seed, cfg).ok_or("planning is not repeatable")?;
    // The world's own site: a replayed crowd walks on its recording's.
    let site = world.site.clone();
    let mut r = run(world, goal, j.mode, cfg, &site.name, j.walk_seed);
    if j.i < PICTURES {
        let svg = picture::svg(&r, &site);
        let pic = dir.join(format!("{stem}.svg"));
        write_atomic(&pic, svg.as_bytes()).map_err(|e| e.to_string())?;
    }
    r.trace.clear();
    let text = toml::to_string(&r).map_err(|e| e.to_string())?;
    write_atomic(&path, text.as_bytes()).map_err(|e| e.to_string())?;
    Ok(r)
}

/// Runs (or reads back) `walks` walks of each seed under every mode, `jobs`
/// at a time, and writes the report into `out`. `progress(done, total,
/// line)` is called after each walk.
#[allow(clippy::too_many_arguments)]
pub fn run_all(
    cfg: &LoopConfig,
    walks: u64,
    seeds: &[u64],
    modes: &[Guidance],
    settings: &str,
    out: &Path,
    jobs: usize,
    progress: &mut dyn FnMut(usize, usize, &str),
) -> Result<Vec<WalkResult>, String> {
    let dir = out.join("walks");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let stamp = out.join("settings.txt");
    match std::fs::read_to_string(&stamp) {
        Ok(s) if s != settings => {
            return Err(format!(
                "{}: made with other settings ({}); use another --out",
                stamp.display(),
                s.trim()
            ));
        }
        Ok(_) => {}
        Err(_) => write_atomic(&stamp, settings.as_bytes()).map_err(|e| e.to_string())?,
    }
    let mut todo = Vec::new();
    let mut skipped = 0;
    for &seed in seeds {
        for i in 0..walks {
            match walk_of(i, seed, cfg) {
                Some((scene, walk_seed)) => todo.extend(modes.iter().map(|&mode| Job {
                    seed,
                    i,
                    scene,
                    walk_seed,
                    mode,
                })),
                None => {
                    skipped += 1;
                    progress(
                        0,
                        0,
                        &format!("seed {seed} walk {i}: no clear walk found, skipped"),
                    );
                }
            }
        }
    }
    let total = todo.len();
    let next = AtomicUsize::new(0);
    let (tx, rx) = std::sync::mpsc::channel();
    let mut results: Vec<Option<WalkResult>> = vec![None; total];
    let mut first_err = None;
    std::thread::scope(|sc| {
        for _ in 0..jobs.max(1) {
            let tx = tx.clone();
            let (todo, next, dir) = (&todo, &next, &dir);
            sc.spawn(move || {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(j) = todo.get(k) else { break };
                    let t = std::time::Instant::now();
                    let r = do_job(j, cfg, dir);
                    if tx.send((k, r, t.elapsed())).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for (done, (k, r, took)) in rx.iter().enumerate() {
            let j = &todo[k];
            match r {
                Ok(r) => {
                    progress(
                        done + 1,
                        total,
                        &format!(
                            "seed {} walk {} {} {}: {} {:.1} s, {} contacts, {} STOPs ({:.1} s to run)",
                            j.seed,
                            j.i,
                            j.scene.name(),
                            j.mode.name(),
                            if r.arrived { "arrived" } else { "timed out" },
                            r.time_s,
                            r.collisions.len(),
                            r.stops.iter().filter(|s| s.state == "STOP").count(),
                            took.as_secs_f32()
                        ),
                    );
                    results[k] = Some(r);
                }
                Err(e) => {
                    // Stop handing out walks; the ones done stay cached.
                    next.store(total, Ordering::Relaxed);
                    first_err.get_or_insert(e);
                }
            }
        }
    });
    if let Some(e) = first_err {
        return Err(e);
    }
    let results: Vec<WalkResult> = results.into_iter().flatten().collect();
    if skipped > 0 {
        progress(total, total, &format!("{skipped} walks had no clear plan"));
    }
    write_report(&results, modes, settings, out)?;
    Ok(results)
}

/// The sites of the table: the four generated ones whenever a walk was on
/// one, then any other (a replayed crowd's recordings) in order of walks.
fn site_names(results: &[WalkResult]) -> Vec<String> {
    let generated = |n: &str| SceneKind::from_name(n).is_some();
    let mut names: Vec<String> = Vec::new();
    if results.iter().any(|r| generated(&r.scene)) {
        names.extend(SceneKind::ALL.iter().map(|k| k.name().to_string()));
    }
    for r in results {
        if !names.contains(&r.scene) {
            names.push(r.scene.clone());
        }
    }
    names
}

/// Aggregate outcome of one guidance over its walks.
#[derive(Clone, Debug, Default)]
pub struct Aggregate {
    pub walks: usize,
    pub arrived: usize,
    pub km: f64,
    /// Walk time, timeouts counted at their limit, seconds.
    pub time_s: f64,
    pub collisions: usize,
    /// Contacts by how the person stood with the camera (`Sighting` order).
    pub sighted: [usize; 4],
    pub near_misses: usize,
    pub stopped_s: f64,
    pub stops: usize,
    pub waits: usize,
    /// STOPs and WAITs late by the truth (`Truth::late`).
    pub late: usize,
    /// Person STOPs the runtime itself judged sudden.
    pub sudden: usize,
    pub cue_changes: usize,
    /// Mean over walks with a sighted twin of time / sighted time
    /// (timeouts counted at their limit), and of path / sighted path over
    /// walks both arrived on.
    pub time_ratio: Option<f64>,
    pub path_ratio: Option<f64>,
    /// True time to contact at each STOP and WAIT with someone on a contact course.
    pub ttc_at_stop: Vec<f32>,
}

impl Aggregate {
    pub fn per_km(&self, n: usize) -> f64 {
        if self.km > 0.0 {
            n as f64 / self.km
        } else {
            f64::NAN
        }
    }
    pub fn per_trip(&self, n: usize) -> f64 {
        if self.walks > 0 {
            n as f64 / self.walks as f64
        } else {
            f64::NAN
        }
    }
    pub fn per_min(&self, n: usize) -> f64 {
        if self.time_s > 0.0 {
            n as f64 / (self.time_s / 60.0)
        } else {
            f64::NAN
        }
    }
    pub fn stopped_share(&self) -> f64 {
        if self.time_s > 0.0 {
            self.stopped_s / self.time_s
        } else {
            f64::NAN
        }
    }
    pub fn late_share(&self) -> f64 {
        let n = self.stops + self.waits;
        if n > 0 {
            self.late as f64 / n as f64
        } else {
            f64::NAN
        }
    }
}

fn key(r: &WalkResult) -> (String, u64) {
    (r.scene.clone(), r.seed)
}

fn sighting_index(s: Sighting) -> usize {
    match s {
        Sighting::Long => 0,
        Sighting::Short => 1,
        Sighting::Left => 2,
        Sighting::Never => 3,
    }
}

/// The aggregate of `mode` over `results` (optionally one scene only).
pub fn aggregate(results: &[WalkResult], mode: Guidance, scene: Option<&str>) -> Aggregate {
    let mut a = Aggregate::default();
    let sighted: std::collections::HashMap<(String, u64), &WalkResult> = results
        .iter()
        .filter(|r| r.guidance == Guidance::Sighted.name())
        .map(|r| (key(r), r))
        .collect();
    let (mut tr, mut nt, mut pr, mut np) = (0.0, 0usize, 0.0, 0usize);
    for r in results
        .iter()
        .filter(|r| r.guidance == mode.name() && scene.is_none_or(|s| s == r.scene))
    {
        a.walks += 1;
        a.arrived += r.arrived as usize;
        a.km += r.path_m as f64 / 1000.0;
        a.time_s += r.time_s as f64;
        a.collisions += r.collisions.len();
        for c in &r.collisions {
            a.sighted[sighting_index(c.sighting())] += 1;
        }
        a.near_misses += r.near_misses.len();
        a.stopped_s += r.stopped_s as f64;
        a.cue_changes += r.cue_changes as usize;
        for s in &r.stops {
            match s.state.as_str() {
                "WAIT" => a.waits += 1,
                _ => a.stops += 1,
            }
            a.late += s.truth.late() as usize;
            a.sudden += (s.timing.as_deref() == Some("sudden")) as usize;
            if let Some(t) = s.truth.ttc_s {
                a.ttc_at_stop.push(t);
            }
        }
        if let Some(s) = sighted.get(&key(r)) {
            if s.time_s > 0.0 {
                tr += (r.time_s / s.time_s) as f64;
                nt += 1;
            }
            if r.arrived && s.arrived && s.path_m > 0.0 {
                pr += (r.path_m / s.path_m) as f64;
                np += 1;
            }
        }
    }
    a.time_ratio = (nt > 0).then(|| tr / nt as f64);
    a.path_ratio = (np > 0).then(|| pr / np as f64);
    a
}

/// A ratio of two guidances on the same walks, with its paired bootstrap
/// 95 % interval (the walks resampled with replacement, both guidances
/// together, so the walk-to-walk spread they share cancels).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ratio {
    pub value: f64,
    pub lo: f64,
    pub hi: f64,
    pub pairs: usize,
}

impl Ratio {
    /// The interval excludes 1: a difference, not noise.
    pub fn clear(&self) -> bool {
        self.hi < 1.0 || self.lo > 1.0
    }
}

impl std::fmt::Display for Ratio {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.value.is_finite() {
            write!(f, "{:.2} ({:.2}–{:.2})", self.value, self.lo, self.hi)
        } else {
            f.write_str("–")
        }
    }
}

/// Resamples of the bootstrap.
const BOOTSTRAP: usize = 2000;

/// (Σ num_a / Σ den_a) / (Σ num_b / Σ den_b) over the walks both `a` and
/// `b` made, per walk `f(r) = (num, den)`, with its paired bootstrap interval.
pub fn paired_ratio(
    results: &[WalkResult],
    a: Guidance,
    b: Guidance,
    f: impl Fn(&WalkResult) -> (f64, f64),
) -> Ratio {
    let of = |g: Guidance| -> std::collections::HashMap<(String, u64), (f64, f64)> {
        results
            .iter()
            .filter(|r| r.guidance == g.name())
            .map(|r| (key(r), f(r)))
            .collect()
    };
    let (ma, mb) = (of(a), of(b));
    let mut pairs: Vec<((String, u64), [f64; 4])> = ma
        .iter()
        .filter_map(|(k, x)| mb.get(k).map(|y| (k.clone(), [x.0, x.1, y.0, y.1])))
        .collect();
    pairs.sort_by(|x, y| x.0.cmp(&y.0));
    let pairs: Vec<[f64; 4]> = pairs.into_iter().map(|p| p.1).collect();
    let ratio = |s: &[f64; 4]| (s[0] / s[1]) / (s[2] / s[3]);
    let sum = |it: &mut dyn Iterator<Item = &[f64; 4]>| {
        it.fold([0.0; 4], |mut acc, p| {
            for (a, v) in acc.iter_mut().zip(p) {
                *a += v;
            }
            acc
        })
    };
    let n = pairs.len();
    let value = ratio(&sum(&mut pairs.iter()));
    if n == 0 || !value.is_finite() {
        return Ratio {
            value: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
            pairs: n,
        };
    }
    let mut rng = Rng::new(0xb0_0757);
    let mut boot: Vec<f64> = (0..BOOTSTRAP)
        .map(|_| {
            let mut acc = [0.0; 4];
            for _ in 0..n {
                let p = &pairs[rng.below(n)];
                for (a, v) in acc.iter_mut().zip(p) {
                    *a += v;
                }
            }
            ratio(&acc)
        })
        .filter(|v| v.is_finite())
        .collect();
    boot.sort_by(f64::total_cmp);
    let q = |p: f64| {
        boot.get(((boot.len().max(1) - 1) as f64 * p).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    Ratio {
        value,
        lo: q(0.025),
        hi: q(0.975),
        pairs: n,
    }
}

/// Contacts per trip of `a` against `b`, on the same walks.
pub fn contacts_per_trip(results: &[WalkResult], a: Guidance, b: Guidance) -> Ratio {
    paired_ratio(results, a, b, |r| (r.collisions.len() as f64, 1.0))
}

/// Contacts per km of `a` against `b`, on the same walks.
pub fn contacts_per_km(results: &[WalkResult], a: Guidance, b: Guidance) -> Ratio {
    paired_ratio(results, a, b, |r| {
        (r.collisions.len() as f64, f64::from(r.path_m).max(1e-3))
    })
}

fn opt(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.2}"))
}

fn quantile(v: &[f32], q: f64) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f32::total_cmp);
    Some(s[((s.len() - 1) as f64 * q).round() as usize])
}

/// The baselines ratios are taken against: the navigation app alone,
/// today's guide, the wearer with no device (the warning mode's), the
/// planner on constant velocity (its forecasts of the people against it)
/// and the warning mode on constant velocity (its model against it).
const AGAINST: [Guidance; 5] = [
    Guidance::AppOnly,
    Guidance::RuntimeCv,
    Guidance::Unaided,
    Guidance::Planner,
    Guidance::Warn,
];

/// `summary.md`, `walks.csv`, `summary.csv`, `intervals.svg` and
/// `ttc-at-stop.svg` in `out`.
pub fn write_report(
    results: &[WalkResult],
    modes: &[Guidance],
    settings: &str,
    out: &Path,
) -> Result<(), String> {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Closed-loop walks\n\nSettings: `{}`\n",
        settings.trim()
    );
    let _ = writeln!(
        md,
        "| guidance | walks | arrived | km | contacts/trip | contacts/km | in view ≥ {SEEN_S} s / less / left view / never | near misses/km | time / sighted | path / sighted | stopped | STOPs/min | WAITs/min | late (truth) | sudden (runtime) | cue changes/min | true TTC at STOP/WAIT p10 / median (s) |"
    );
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let mut csv = String::from(
        "guidance,walks,arrived,km,time_s,contacts,contacts_per_trip,contacts_per_km,contacts_long,contacts_short,contacts_left,contacts_never,near_misses_per_km,time_ratio,path_ratio,stopped_share,stops,waits,stops_per_min,late,late_share,sudden,cue_changes_per_min,ttc_p10,ttc_median\n",
    );
    let mut series = Vec::new();
    for &m in modes {
        let a = aggregate(results, m, None);
        let (p10, p50) = (quantile(&a.ttc_at_stop, 0.1), quantile(&a.ttc_at_stop, 0.5));
        let f = |v: Option<f32>| v.map_or("–".into(), |v| format!("{v:.2}"));
        let [l, sh, left, never] = a.sighted;
        let _ = writeln!(
            md,
            "| {} | {} | {} ({:.1} %) | {:.2} | {:.3} ({}) | {:.1} | {l} / {sh} / {left} / {never} | {:.1} | {} | {} | {:.1} % | {:.2} | {:.2} | {} of {} ({:.1} %) | {} | {:.1} | {} / {} |",
            m.name(),
            a.walks,
            a.arrived,
            100.0 * a.arrived as f64 / a.walks.max(1) as f64,
            a.km,
            a.per_trip(a.collisions),
            a.collisions,
            a.per_km(a.collisions),
            a.per_km(a.near_misses),
            opt(a.time_ratio),
            opt(a.path_ratio),
            100.0 * a.stopped_share(),
            a.per_min(a.stops),
            a.per_min(a.waits),
            a.late,
            a.stops + a.waits,
            100.0 * a.late_share(),
            a.sudden,
            a.per_min(a.cue_changes),
            f(p10),
            f(p50),
        );
        let _ = writeln!(
            csv,
            "{},{},{},{:.4},{:.1},{},{:.4},{:.3},{l},{sh},{left},{never},{:.3},{},{},{:.4},{},{},{:.3},{},{:.4},{},{:.3},{},{}",
            m.name(),
            a.walks,
            a.arrived,
            a.km,
            a.time_s,
            a.collisions,
            a.per_trip(a.collisions),
            a.per_km(a.collisions),
            a.per_km(a.near_misses),
            a.time_ratio.map_or(String::new(), |v| format!("{v:.4}")),
            a.path_ratio.map_or(String::new(), |v| format!("{v:.4}")),
            a.stopped_share(),
            a.stops,
            a.waits,
            a.per_min(a.stops),
            a.late,
            a.late_share(),
            a.sudden,
            a.per_min(a.cue_changes),
            p10.map_or(String::new(), |v| format!("{v:.3}")),
            p50.map_or(String::new(), |v| format!("{v:.3}")),
        );
        if !a.ttc_at_stop.is_empty() {
            let mut t = a.ttc_at_stop.clone();
            t.sort_by(f32::total_cmp);
            let n = t.len() as f64;
            series.push(Series {
                name: format!("{} ({})", m.name(), t.len()),
                points: t
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| (f64::from(v.min(8.0)), (i + 1) as f64 / n))
                    .collect(),
                dots: false,
                dashed: false,
            });
        }
    }
    // The learned people forecasts against the world's future, if scored.
    let mut pe = super::PeopleErrors::default();
    for r in results.iter().filter_map(|r| r.people_errors.as_ref()) {
        pe.add(r);
    }
    if pe.n[0] > 0 {
        let _ = writeln!(
            md,
            "\nPeople forecasts of the runtime's own tracks against the world's future (the planner's forecaster; mean displacement error now and at 1 / 2 / 3 s, {} forecasts):\n\n| forecast | now | 1 s | 2 s | 3 s |\n|---|---|---|---|---|",
            pe.n[0]
        );
        for (name, e) in [
            ("learned (arbitrated)", &pe.model),
            ("constant velocity", &pe.cv),
        ] {
            let _ = writeln!(
                md,
                "| {name} | {:.3} | {:.3} | {:.3} | {:.3} |",
                e[0] / pe.n[0] as f64,
                e[1] / pe.n[1].max(1) as f64,
                e[2] / pe.n[2].max(1) as f64,
                e[3] / pe.n[3].max(1) as f64
            );
        }
    }
    // Ratios on the same walks, with their intervals.
    let against: Vec<Guidance> = AGAINST.into_iter().filter(|g| modes.contains(g)).collect();
    let mut rows = Vec::new();
    if !against.is_empty() {
        let _ = writeln!(
            md,
            "\nContacts against {} on the same walks: ratio (paired bootstrap 95 % interval, {BOOTSTRAP} resamples of the walks):\n",
            against
                .iter()
                .map(|g| g.name())
                .collect::<Vec<_>>()
                .join(" and ")
        );
        let _ = write!(md, "| guidance |");
        for g in &against {
            let _ = write!(md, " per trip vs {0} | per km vs {0} |", g.name());
        }
        let _ = writeln!(md, "\n|---|{}", "---|---|".repeat(against.len()));
        for &m in modes {
            let _ = write!(md, "| {} |", m.name());
            for &g in &against {
                let (t, k) = (
                    contacts_per_trip(results, m, g),
                    contacts_per_km(results, m, g),
                );
                let _ = write!(md, " {t} | {k} |");
                if g == against[0] && m != g {
                    rows.push(Interval {
                        name: m.name().to_string(),
                        value: t.value,
                        lo: t.lo,
                        hi: t.hi,
                    });
                }
            }
            let _ = writeln!(md);
        }
    }
    let _ = writeln!(
        md,
        "\nPer site, contacts per trip (count) and stopped time:\n"
    );
    let _ = write!(md, "| site |");
    for m in modes {
        let _ = write!(md, " {} |", m.name());
    }
    let _ = writeln!(md, "\n|---|{}", "---|".repeat(modes.len()));
    for scene in site_names(results) {
        let _ = write!(md, "| {scene} |");
        for &m in modes {
            let a = aggregate(results, m, Some(&scene));
            let _ = write!(
                md,
                " {:.3} ({}), {:.0} % |",
                a.per_trip(a.collisions),
                a.collisions,
                100.0 * a.stopped_share()
            );
        }
        let _ = writeln!(md);
    }
    let _ = writeln!(md, "\nShare of walk time per cue state:\n");
    let _ = write!(md, "| guidance |");
    for c in CueState::ALL {
        let _ = write!(md, " {} |", c.name());
    }
    let _ = writeln!(md, "\n|---|{}", "---|".repeat(CueState::ALL.len()));
    for &m in modes {
        let (mut per, mut total) = ([0.0f64; 8], 0.0f64);
        for r in results.iter().filter(|r| r.guidance == m.name()) {
            total += f64::from(r.time_s);
            for (p, v) in per.iter_mut().zip(r.state_s) {
                *p += f64::from(v);
            }
        }
        let _ = write!(md, "| {} |", m.name());
        for p in per {
            let share = if total > 0.0 { 100.0 * p / total } else { 0.0 };
            let _ = write!(md, " {share:.1} % |");
        }
        let _ = writeln!(md);
    }
    let mut walks = String::from(
        "scene,seed,guidance,arrived,time_s,straight_m,path_m,stopped_s,collisions,collisions_long,collisions_never,near_misses,stops,waits,late,sudden,cue_changes,reaction_s,last_stop_reason\n",
    );
    for r in results {
        let count = |f: &dyn Fn(&super::StopInfo) -> bool| r.stops.iter().filter(|s| f(s)).count();
        let contacts = |s: Sighting| r.collisions.iter().filter(|c| c.sighting() == s).count();
        let _ = writeln!(
            walks,
            "{},{},{},{},{:.3},{:.3},{:.3},{:.3},{},{},{},{},{},{},{},{},{},{:.3},{}",
            r.scene,
            r.seed,
            r.guidance,
            r.arrived,
            r.time_s,
            r.straight_m,
            r.path_m,
            r.stopped_s,
            r.collisions.len(),
            contacts(Sighting::Long),
            contacts(Sighting::Never),
            r.near_misses.len(),
            count(&|s| s.state != "WAIT"),
            count(&|s| s.state == "WAIT"),
            count(&|s| s.truth.late()),
            count(&|s| s.timing.as_deref() == Some("sudden")),
            r.cue_changes,
            r.reaction_s,
            r.stops.last().map_or("", |s| s.reason.as_str())
        );
    }
    series.push(Series {
        name: "2 s".into(),
        points: vec![(2.0, 0.0), (2.0, 1.0)],
        dots: false,
        dashed: true,
    });
    let fig = lines(
        "True time to contact at STOP and WAIT (cumulative; 8 s and more drawn at 8)",
        "true time to contact (s)",
        "share of STOPs and WAITs on a contact course",
        &series,
        false,
    );
    let base = against.first().map_or("–", |g| g.name());
    let ivs = intervals(
        &format!("Contacts per trip against {base}, 95 % paired bootstrap"),
        &format!("contacts per trip / {base}'s"),
        &rows,
        Some(1.0),
    );
    for (name, text) in [
        ("summary.md", md),
        ("summary.csv", csv),
        ("walks.csv", walks),
        ("ttc-at-stop.svg", fig),
        ("intervals.svg", ivs),
    ] {
        let p = out.join(name);
        write_atomic(&p, text.as_bytes()).map_err(|e| format!("{}: {e}", p.display()))?;
    }
    Ok(())
}
