//! One walk from above as SVG: the site's walls and pillars, the others'
//! paths, the wearer's path in the colour of the cue it was under (the
//! replay picture's colours, `output::plot::colour`), start and goal, collisions
//! (red crosses) and near misses (orange rings).

use std::fmt::Write as _;

use crate::guide::CueState;
use crate::output::plot::colour;
use crate::sim::world::Site;

use super::WalkResult;

const PX_PER_M: f32 = 24.0;
const MARGIN_M: f32 = 2.0;

pub fn svg(r: &WalkResult, site: &Site) -> String {
    // Bounds: the wearer's path, start and goal, plus a margin.
    let mut b = [r.start[0], r.start[1], r.start[0], r.start[1]];
    let mut grow = |p: [f32; 2]| {
        if p[0].is_finite() && p[1].is_finite() {
            b = [
                b[0].min(p[0]),
                b[1].min(p[1]),
                b[2].max(p[0]),
                b[3].max(p[1]),
            ];
        }
    };
    grow(r.goal);
    for t in &r.trace {
        grow([t[1], t[2]]);
    }
    let (x0, z0) = (b[0] - MARGIN_M - 2.0, b[1] - MARGIN_M - 2.0);
    let (x1, z1) = (b[2] + MARGIN_M + 2.0, b[3] + MARGIN_M + 2.0);
    let w = (x1 - x0) * PX_PER_M;
    let h = (z1 - z0) * PX_PER_M + 50.0;
    // z grows up the page, x to the right.
    let px = |x: f32| (x - x0) * PX_PER_M;
    let py = |z: f32| 30.0 + (z1 - z) * PX_PER_M;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" font-family="sans-serif" font-size="11"><rect width="100%" height="100%" fill="white"/>"#
    );
    let _ = write!(
        s,
        r#"<text x="6" y="14">{} seed {} {}: {} in {:.1} s, {:.1} m, {} collisions, {} near misses, {} STOPs</text>"#,
        r.scene,
        r.seed,
        r.guidance,
        if r.arrived { "arrived" } else { "timed out" },
        r.time_s,
        r.path_m,
        r.collisions.len(),
        r.near_misses.len(),
        r.stops.len()
    );
    let l = &site.layout;
    for s2 in &l.walls {
        let _ = write!(
            s,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#444" stroke-width="3"/>"##,
            px(s2[0]),
            py(s2[1]),
            px(s2[2]),
            py(s2[3])
        );
    }
    for o in &l.pillars {
        let _ = write!(
            s,
            r##"<circle cx="{:.1}" cy="{:.1}" r="{:.1}" fill="#bbb"/>"##,
            px(o[0]),
            py(o[1]),
            o[2] * PX_PER_M
        );
    }
    let inside = |p: &[f32; 2]| p[0] >= x0 && p[0] <= x1 && p[1] >= z0 && p[1] <= z1;
    for (_, path) in &r.others {
        let pts: Vec<String> = path
            .iter()
            .filter(|p| inside(p))
            .map(|p| format!("{:.1},{:.1}", px(p[0]), py(p[1])))
            .collect();
        if pts.len() > 1 {
            let _ = write!(
                s,
                r##"<polyline fill="none" stroke="#9ab" stroke-width="1" points="{}"/>"##,
                pts.join(" ")
            );
        }
    }
    for pair in r.trace.windows(2) {
        let c = CueState::ALL
            .get(pair[0][3] as usize)
            .filter(|_| pair[0][3] >= 0.0)
            .map_or("#000000", |&st| colour(st));
        let _ = write!(
            s,
            r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{c}" stroke-width="3" stroke-linecap="round"/>"#,
            px(pair[0][1]),
            py(pair[0][2]),
            px(pair[1][1]),
            py(pair[1][2])
        );
    }
    let _ = write!(
        s,
        r##"<circle cx="{:.1}" cy="{:.1}" r="5" fill="none" stroke="#000" stroke-width="2"/><text x="{:.1}" y="{:.1}">start</text>"##,
        px(r.start[0]),
        py(r.start[1]),
        px(r.start[0]) + 7.0,
        py(r.start[1]) + 4.0
    );
    let _ = write!(
        s,
        r##"<rect x="{:.1}" y="{:.1}" width="10" height="10" fill="#000"/><text x="{:.1}" y="{:.1}">goal</text>"##,
        px(r.goal[0]) - 5.0,
        py(r.goal[1]) - 5.0,
        px(r.goal[0]) + 8.0,
        py(r.goal[1]) + 4.0
    );
    for c in &r.near_misses {
        let _ = write!(
            s,
            r##"<circle cx="{:.1}" cy="{:.1}" r="7" fill="none" stroke="#ff7f0e" stroke-width="2"/>"##,
            px(c.pos[0]),
            py(c.pos[1])
        );
    }
    for c in &r.collisions {
        let (x, y) = (px(c.pos[0]), py(c.pos[1]));
        let _ = write!(
            s,
            r##"<path d="M{:.1} {:.1}L{:.1} {:.1}M{:.1} {:.1}L{:.1} {:.1}" stroke="#d62728" stroke-width="3"/>"##,
            x - 7.0,
            y - 7.0,
            x + 7.0,
            y + 7.0,
            x - 7.0,
            y + 7.0,
            x + 7.0,
            y - 7.0
        );
    }
    // Legend: the cue colours.
    for (i, st) in CueState::ALL.iter().enumerate() {
        let x = 6.0 + 70.0 * i as f32;
        let _ = write!(
            s,
            r#"<rect x="{x:.0}" y="{:.0}" width="10" height="10" fill="{}"/><text x="{:.0}" y="{:.0}">{}</text>"#,
            h - 14.0,
            colour(*st),
            x + 13.0,
            h - 5.0,
            st.name()
        );
    }
    s += "</svg>\n";
    s
}
