//! Floor plans like the paper's collection sites. Each site is the camera's
//! `Layout` (walls and round obstacles) plus where people come from and go to,
//! and the doors to route through when a wall stands between them.

use crate::sim::camera::Layout;

/// The kinds of site the generator knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SceneKind {
    /// An indoor shopping-mall corridor with shop fronts, kiosks and planters.
    MallCorridor,
    /// An open square with a grid of pillars and benches.
    Plaza,
    /// Two rooms joined by a wide door and a narrow one (a bottleneck).
    Doorway,
    /// A long pedestrian street where two flows walk against each other.
    CounterFlow,
}

impl SceneKind {
    pub const ALL: [SceneKind; 4] = [
        SceneKind::MallCorridor,
        SceneKind::Plaza,
        SceneKind::Doorway,
        SceneKind::CounterFlow,
    ];

    pub fn name(self) -> &'static str {
        match self {
            SceneKind::MallCorridor => "mall-corridor",
            SceneKind::Plaza => "plaza",
            SceneKind::Doorway => "doorway",
            SceneKind::CounterFlow => "counter-flow",
        }
    }

    pub fn from_name(s: &str) -> Option<SceneKind> {
        SceneKind::ALL.into_iter().find(|k| k.name() == s)
    }

    /// A stable number for seeding (not the enum order, which may change).
    pub fn tag(self) -> u64 {
        match self {
            SceneKind::MallCorridor => 0x6d61_6c6c,
            SceneKind::Plaza => 0x706c_617a,
            SceneKind::Doorway => 0x646f_6f72,
            SceneKind::CounterFlow => 0x636f_756e,
        }
    }
}

/// An axis-aligned floor rectangle `[x0, z0, x1, z1]` people walk to.
pub type Region = [f32; 4];

/// A site: geometry, goal regions, doors and how many pedestrians it holds.
#[derive(Clone, Debug)]
pub struct Site {
    pub kind: Option<SceneKind>,
    pub name: String,
    pub layout: Layout,
    pub goals: Vec<Region>,
    /// Door centres: when a wall blocks the straight line to the goal, walkers
    /// head for the best visible door first.
    pub doors: Vec<[f32; 2]>,
    /// Where people may be placed at the start.
    pub spawn: Vec<Region>,
    /// Pedestrian count range (inclusive) drawn per episode. Counts, group
    /// shares and stops are calibrated against ETH/UCY (`docs/calibration.md`).
    pub crowd: (usize, usize),
    /// Share of pedestrians (and of recorded wearers) walking in small groups.
    pub group_share: f32,
    /// Standing still: stops per minute of walking, anywhere (a look at a
    /// shop window, a phone, a chat), and the chance of one on reaching a goal.
    pub pauses_per_min: f32,
    pub pause_at_goal: f32,
    /// How long a stop lasts (s, uniform).
    pub pause_s: (f32, f32),
}

/// Four walls around a rectangle.
fn boxed(walls: &mut Vec<[f32; 4]>, x0: f32, z0: f32, x1: f32, z1: f32) {
    walls.push([x0, z0, x1, z0]);
    walls.push([x1, z0, x1, z1]);
    walls.push([x1, z1, x0, z1]);
    walls.push([x0, z1, x0, z0]);
}

/// A bench as a row of small round obstacles (the camera's layout knows
/// walls and round obstacles; a 2 m row of 0.25 m discs looks and blocks like one).
fn bench(pillars: &mut Vec<[f32; 3]>, x: f32, z: f32, along_x: bool) {
    for i in 0..4 {
        let o = -0.6 + 0.4 * i as f32;
        let (bx, bz) = if along_x { (x + o, z) } else { (x, z + o) };
        pillars.push([bx, bz, 0.25]);
    }
}

impl Site {
    pub fn new(kind: SceneKind) -> Site {
        let mut walls = Vec::new();
        let mut pillars = Vec::new();
        let (goals, doors, spawn, crowd, group_share, pauses_per_min, pause_at_goal);
        match kind {
            SceneKind::MallCorridor => {
                boxed(&mut walls, -3.5, 0.0, 3.5, 60.0);
                for i in 0..6 {
                    let z = 5.0 + 10.0 * i as f32;
                    pillars.push([-2.9, z, 0.35]);
                    pillars.push([2.9, z + 5.0, 0.35]);
                }
                pillars.push([0.0, 20.0, 0.8]);
                pillars.push([0.4, 41.0, 0.6]);
                let mut g = vec![[-2.5, 0.8, 2.5, 2.5], [-2.5, 57.5, 2.5, 59.2]];
                for i in 0..4 {
                    let z = 9.0 + 12.0 * i as f32;
                    g.push([-3.1, z, -2.6, z + 1.5]);
                    g.push([2.6, z + 6.0, 3.1, z + 7.5]);
                }
                goals = g;
                doors = vec![];
                spawn = vec![[-3.0, 0.5, 3.0, 59.5]];
                crowd = (8, 80);
                group_share = 0.65;
                pauses_per_min = 0.45;
                pause_at_goal = 0.6;
            }
            SceneKind::Plaza => {
                boxed(&mut walls, -15.0, -15.0, 15.0, 15.0);
                for i in 0..4 {
                    for j in 0..4 {
                        let (x, z) = (-10.5 + 7.0 * i as f32, -10.5 + 7.0 * j as f32);
                        pillars.push([x, z, 0.35]);
                    }
                }
                bench(&mut pillars, -7.0, 0.0, true);
                bench(&mut pillars, 7.0, 0.0, true);
                bench(&mut pillars, 0.0, -7.0, false);
                bench(&mut pillars, 0.0, 7.0, false);
                pillars.push([0.0, 0.0, 1.2]);
                goals = vec![
                    [-14.0, -3.0, -13.0, 3.0],
                    [13.0, -3.0, 14.0, 3.0],
                    [-3.0, -14.0, 3.0, -13.0],
                    [-3.0, 13.0, 3.0, 14.0],
                    [-14.0, -14.0, -12.0, -12.0],
                    [12.0, 12.0, 14.0, 14.0],
                    [12.0, -14.0, 14.0, -12.0],
                    [-14.0, 12.0, -12.0, 14.0],
                ];
                doors = vec![];
                spawn = vec![[-14.5, -14.5, 14.5, 14.5]];
                crowd = (10, 120);
                group_share = 0.7;
                pauses_per_min = 0.45;
                pause_at_goal = 0.5;
            }
            SceneKind::Doorway => {
                boxed(&mut walls, -8.0, 0.0, 8.0, 28.0);
                walls.push([-8.0, 14.0, -0.7, 14.0]);
                walls.push([0.7, 14.0, 5.0, 14.0]);
                walls.push([6.0, 14.0, 8.0, 14.0]);
                pillars.push([-4.0, 7.0, 0.4]);
                pillars.push([3.5, 21.0, 0.4]);
                goals = vec![
                    [-7.0, 0.8, -3.0, 2.0],
                    [3.0, 0.8, 7.0, 2.0],
                    [-7.5, 8.0, -6.8, 11.0],
                    [-7.0, 26.0, -3.0, 27.2],
                    [3.0, 26.0, 7.0, 27.2],
                    [6.8, 17.0, 7.5, 20.0],
                ];
                doors = vec![[0.0, 14.0], [5.5, 14.0]];
                spawn = vec![[-7.5, 0.5, 7.5, 13.5], [-7.5, 14.5, 7.5, 27.5]];
                crowd = (4, 32);
                group_share = 0.6;
                pauses_per_min = 0.3;
                pause_at_goal = 0.4;
            }
            SceneKind::CounterFlow => {
                boxed(&mut walls, -4.0, 0.0, 4.0, 80.0);
                for i in 0..8 {
                    let z = 6.0 + 10.0 * i as f32;
                    pillars.push([-3.5, z, 0.15]);
                    pillars.push([3.5, z + 5.0, 0.15]);
                }
                goals = vec![[-3.0, 0.8, 3.0, 2.5], [-3.0, 77.5, 3.0, 79.2]];
                doors = vec![];
                spawn = vec![[-3.5, 0.5, 3.5, 79.5]];
                crowd = (8, 90);
                group_share = 0.6;
                pauses_per_min = 0.15;
                pause_at_goal = 0.3;
            }
        }
        Site {
            kind: Some(kind),
            name: kind.name().to_string(),
            layout: Layout { walls, pillars },
            goals,
            doors,
            spawn,
            crowd,
            group_share,
            pauses_per_min,
            pause_at_goal,
            pause_s: (10.0, 40.0),
        }
    }
}
