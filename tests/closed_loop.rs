//! The closed loop of issues 18 and 23: a simulated blind wearer walks on
//! the runtime's cues. Deterministic for a seed; a wearer on the cues steps
//! around a scripted head-on collision that a blind one walks into, on the
//! exact bearing and on the pair board's rendered pulses; STOP alone keeps
//! a compliant wearer out of a scripted crossing that one who ignores STOP
//! walks into; no STOP is late in eight short crowd walks.

use std::path::Path;

use egonav::config::Config;
use egonav::sim::camera::Layout;
use egonav::sim::closed_loop::{self, Guidance, LoopConfig, WalkResult, WearerConfig};
use egonav::sim::world::{SceneKind, Site, World};

fn cfg() -> LoopConfig {
    let rt = Config::load(Path::new("firmware-config/default.toml")).expect("default profile");
    // Constant velocity: the model's engine is slow in a debug build, and
    // the loop's determinism and STOP do not depend on the predictor.
    let mut c = LoopConfig::new(rt, None);
    // The scripted scenes test the guide: the wearer reads its exact bearing.
    c.wearer = WearerConfig::exact();
    c.walk_m = [8.0, 10.0];
    c.warmup_s = 3.0;
    c
}

/// An open hall 20 m × 60 m.
fn hall() -> Site {
    let mut s = Site::new(SceneKind::Plaza);
    s.kind = None;
    s.name = "hall".into();
    s.layout = Layout {
        walls: vec![
            [-10.0, -5.0, 10.0, -5.0],
            [10.0, -5.0, 10.0, 55.0],
            [10.0, 55.0, -10.0, 55.0],
            [-10.0, 55.0, -10.0, -5.0],
        ],
        pillars: vec![],
    };
    s.goals = vec![[-1.0, 50.0, 1.0, 52.0]];
    s.doors = vec![];
    s
}

/// A hall with the wearer (walker 0) walking up it to (0, 20) and one person
/// who is not looking (no avoidance of their own): the world's social force
/// switched off for them.
fn scripted(
    g: Guidance,
    ignore_stop: bool,
    steer: bool,
    other: egonav::sim::world::Walker,
) -> WalkResult {
    scripted_with(cfg(), g, ignore_stop, steer, other)
}

fn scripted_with(
    mut c: LoopConfig,
    g: Guidance,
    ignore_stop: bool,
    steer: bool,
    other: egonav::sim::world::Walker,
) -> WalkResult {
    c.warmup_s = 2.5;
    c.wearer.ignore_stop = ignore_stop;
    c.wearer.aim_noise_deg = 0.0;
    if !steer {
        c.runtime.cues.goal_bend_deg = 0.0;
    }
    let walkers = vec![World::walker(0, [0.0, 0.0], [0.0, 20.0], 1.3), other];
    let mut w = World::with_walkers(hall(), 5, walkers);
    w.params.ped_v0 = 0.0;
    w.params.veer_horizon_s = 0.0;
    w.params.follow_range = 0.0;
    w.params.fluctuation = 0.0;
    w.params.obstacle_lookahead = 0.0;
    closed_loop::run(w, [0.0, 20.0], g, &c, "hall", 3)
}

/// Head on: the person comes down the same line at 1 m/s.
fn head_on(g: Guidance, ignore_stop: bool, steer: bool) -> WalkResult {
    scripted(
        g,
        ignore_stop,
        steer,
        World::walker(1, [0.0, 14.0], [0.0, -4.0], 1.0),
    )
}

/// Crossing: the person walks slowly (0.5 m/s) across the wearer's line
/// 6 m ahead, reaching it about when a wearer who does not stop does.
fn crossing(g: Guidance, ignore_stop: bool) -> WalkResult {
    scripted(
        g,
        ignore_stop,
        false,
        World::walker(1, [-CROSS_X0, 6.0], [9.0, 6.0], 0.5),
    )
}

/// Where the crossing person starts, left of the wearer's line, metres.
const CROSS_X0: f32 = 4.2;

#[test]
fn a_wearer_on_the_cues_avoids_a_head_on_collision_a_blind_one_walks_into() {
    let blind = head_on(Guidance::Blind, false, true);
    assert!(!blind.collisions.is_empty(), "{blind:?}");
    let guided = head_on(Guidance::RuntimeCv, false, true);
    assert!(guided.arrived, "{guided:?}");
    assert!(guided.collisions.is_empty(), "{:?}", guided.collisions);
    let aside = guided
        .trace
        .iter()
        .map(|t| t[1].abs())
        .fold(0.0f32, f32::max);
    assert!(aside > 0.3, "stepped aside: {aside} m off the line");
}

/// The same head-on scene on what the default board renders: a wearer
/// who feels the pair's left/right pulses (a side and a zone, not a
/// bearing), reacting after a second, still gets out of the way, and the
/// app-only walker (no hazard cues) walks into them.
#[test]
fn a_wearer_on_the_rendered_pair_pulses_avoids_the_head_on_collision() {
    let mut c = cfg();
    c.wearer = WearerConfig {
        reaction_s: [1.0, 1.0],
        aim_noise_deg: 0.0,
        bias_deg: 0.0,
        turn_gain: [1.0, 0.0],
        veer_deg: 0.0,
        miss_chance: 0.0,
        ..WearerConfig::default()
    };
    let person = || World::walker(1, [0.0, 14.0], [0.0, -4.0], 1.0);
    let app = scripted_with(c.clone(), Guidance::AppOnly, false, true, person());
    assert!(!app.collisions.is_empty(), "{app:?}");
    assert!(
        app.stops.is_empty(),
        "the app alone never stops: {:?}",
        app.stops
    );
    let guided = scripted_with(c, Guidance::RuntimeCv, false, true, person());
    assert!(guided.arrived, "{guided:?}");
    assert!(guided.collisions.is_empty(), "{:?}", guided.collisions);
}

/// Issue 18: a walker who ignores STOP collides in a scripted scene and a
/// compliant one does not. The scene is a crossing, with the goal's steering
/// off, so that STOP alone decides: stopping lets the person pass. (Head on,
/// STOP alone cannot do it: a person who is not looking walks into a wearer
/// who stands; there it is the steering that avoids them, above.)
#[test]
fn stop_alone_keeps_a_compliant_wearer_out_of_a_crossing_collision() {
    let ignores = crossing(Guidance::RuntimeCv, true);
    assert!(!ignores.collisions.is_empty(), "{ignores:?}");
    assert!(!ignores.stops.is_empty(), "a STOP that was ignored");
    let obeys = crossing(Guidance::RuntimeCv, false);
    assert!(obeys.collisions.is_empty(), "{:?}", obeys.collisions);
    assert!(obeys.arrived, "{obeys:?}");
    assert!(
        obeys.stops.iter().any(|s| s.reason == "person approaching"),
        "{:?}",
        obeys.stops
    );
}

#[test]
fn the_closed_loop_is_deterministic_for_a_seed() {
    let mut c = cfg();
    c.wearer = WearerConfig::default();
    c.model = egonav::model::ModelFile::load(Path::new("models/cxa-int8.egm"))
        .ok()
        .map(egonav::sim::closed_loop::Folds::one);
    assert!(c.model.is_some(), "the shipped model loads");
    let mut seeds = (1..40u64).filter(|&s| closed_loop::plan(SceneKind::Plaza, s, &c).is_some());
    let (s1, s2) = (seeds.next().unwrap(), seeds.next().unwrap());
    for g in [Guidance::RuntimeModel, Guidance::Sighted] {
        let a = closed_loop::walk(SceneKind::Plaza, s1, g, &c).expect("a clear walk");
        let b = closed_loop::walk(SceneKind::Plaza, s1, g, &c).expect("a clear walk");
        assert_eq!(a, b, "{}", g.name());
        assert!(!a.trace.is_empty());
    }
    let other = closed_loop::walk(SceneKind::Plaza, s2, Guidance::RuntimeModel, &c).unwrap();
    let a = closed_loop::walk(SceneKind::Plaza, s1, Guidance::RuntimeModel, &c).unwrap();
    assert_ne!(a.trace, other.trace, "another seed is another walk");
}

/// The STOP-lateness check on closed-loop walks: eight short walks, two per
/// site, none of whose STOPs is late by the runtime's own judgement. It
/// failed before the looming was corrected for the wearer's turning (the
/// first late STOP was in the mall corridor). It is a check on these walks,
/// not the measure: judged by the world's truth (the true time to contact
/// under 2 s more than 0.5 s after the person came into view), one of these
/// STOPs is late (plaza, 1.80 s), and docs/closed-loop.md has the 400-walk
/// tables.
#[test]
fn no_stop_is_late_in_short_crowd_walks() {
    let c = cfg();
    let mut stops = 0;
    for (k, scene) in SceneKind::ALL.into_iter().enumerate() {
        for seed in [1u64, 2] {
            let Some(r) = closed_loop::walk(scene, seed + 10 * k as u64, Guidance::RuntimeCv, &c)
            else {
                continue;
            };
            for s in &r.stops {
                stops += 1;
                assert_ne!(
                    s.timing.as_deref(),
                    Some("LATE"),
                    "{} seed {}: {s:?}",
                    r.scene,
                    r.seed
                );
            }
        }
    }
    eprintln!("{stops} STOPs, none late");
}

/// The unaided walker (the warning mode's baseline) steers itself: in an
/// empty hall it reaches its goal 20 m ahead on every seed, its veer and
/// aim error make the walk longer than the straight line on some, and a
/// wearer with neither walks the straight line.
#[test]
fn the_unaided_walker_veers_but_reorients_to_its_own_goal() {
    let walk = |c: &LoopConfig, seed: u64| {
        let w = World::with_walkers(
            hall(),
            5,
            vec![World::walker(0, [0.0, 0.0], [0.0, 20.0], 1.3)],
        );
        closed_loop::run(w, [0.0, 20.0], Guidance::Unaided, c, "hall", seed)
    };
    let mut c = cfg();
    c.wearer = WearerConfig::default();
    let mut longest: f32 = 0.0;
    for seed in 2..8 {
        let r = walk(&c, seed);
        assert!(r.arrived, "seed {seed}: did not arrive ({} m)", r.path_m);
        assert!(r.collisions.is_empty());
        longest = longest.max(r.path_m / r.straight_m);
    }
    assert!(longest > 1.01, "no walk veered: {longest}");
    c.wearer.veer_deg = 0.0;
    c.wearer.aim_noise_deg = 0.0;
    c.wearer.bias_deg = 0.0;
    let r = walk(&c, 2);
    assert!(r.arrived);
    assert!(
        r.path_m / r.straight_m < 1.005,
        "{}",
        r.path_m / r.straight_m
    );
}

/// The oracle of issue 25 forecasts a tracked person with the world's own
/// future: a replayed person who turns after 2 s is forecast round the
/// turn, where constant velocity carries them straight on.
#[test]
fn the_oracle_forecasts_a_replayed_turn_that_constant_velocity_misses() {
    use egonav::forecast::{ConstantVelocity, Forecast, PersonForecast, TrackEstimate, Wearer};
    use egonav::sim::closed_loop::{Capture, TrueFutures};
    use egonav::sim::world::noise::{NoiseConfig, NoiseState};
    use egonav::sim::world::{PHYSICS_HZ, ReplayRecording, ReplayTrack, Rng};
    use std::sync::Arc;

    // Walker 5: +z at 1 m/s from (2, 0) for 2 s, then +x at 1 m/s.
    let n = (4.0 * PHYSICS_HZ) as usize;
    let pos = (0..=n)
        .map(|i| {
            let t = i as f32 / PHYSICS_HZ;
            if t <= 2.0 {
                [2.0, t]
            } else {
                [2.0 + (t - 2.0), 2.0]
            }
        })
        .collect();
    let rec = ReplayRecording::new(
        "turn".into(),
        Layout::default(),
        vec![],
        vec![ReplayTrack {
            id: 5,
            ped: 5,
            k0: 0,
            pos,
        }],
    );
    let mut world = World::replay(
        Arc::new(rec),
        0,
        World::walker(0, [0.0, 0.0], [0.0, 9.0], 1.2),
    );
    for _ in 0..PHYSICS_HZ as usize {
        world.step(1.0 / PHYSICS_HZ);
    }
    let noise = NoiseState::new(&NoiseConfig::default(), Rng::new(1));
    let mut oracle = TrueFutures::default();
    oracle.fork(&world, [0.0, 0.0], 1.0);
    oracle.judge(Capture::of(&world, &noise, 1.0));
    let est = TrackEstimate {
        id: 5,
        pos: [2.0, 1.0],
        vel: [0.0, 1.0],
        pos_sd: 0.1,
        vel_sd: 0.1,
        unseen_s: 0.0,
    };
    let (mut o, mut cv) = (PersonForecast::default(), PersonForecast::default());
    oracle.forecast(&Wearer::default(), &est, &[], &mut o);
    ConstantVelocity.forecast(&Wearer::default(), &est, &[], &mut cv);
    // 2 s ahead (t = 3 s): at (3, 2).
    let (p, _) = o.at_time(2.0);
    assert!(
        (p[0] - 3.0).abs() < 0.05 && (p[1] - 2.0).abs() < 0.05,
        "oracle {p:?}"
    );
    let (q, _) = cv.at_time(2.0);
    assert!(
        (q[0] - 3.0).hypot(q[1] - 2.0) > 1.0,
        "constant velocity {q:?}"
    );
    // A track the oracle cannot place (an unknown id, nobody near) is
    // forecast by constant velocity.
    let lost = TrackEstimate {
        id: 99,
        pos: [-4.0, 6.0],
        ..est
    };
    oracle.forecast(&Wearer::default(), &lost, &[], &mut o);
    ConstantVelocity.forecast(&Wearer::default(), &lost, &[], &mut cv);
    assert_eq!(o, cv);
}
