//! A sample drawn as one SVG, so a person can see what the model sees: the
//! floor plan (wearer's past, future and a constant-velocity guess, people,
//! walls), the camera view of the newest observed tick (boxes, skeletons,
//! centres, earlier ticks fainter), and its semantic and depth maps.
//! Hand-written SVG: no drawing dependency for a debugging picture.

use std::fmt::Write as _;

use super::{Sample, SceneSeq};
use crate::frame::{Camera, DEPTH_NONE, KEYPOINTS, SceneMap};

/// Halpe-26 limbs, for drawing skeletons.
const LIMBS: [(usize, usize); 25] = [
    (17, 18),
    (18, 5),
    (18, 6),
    (5, 7),
    (7, 9),
    (6, 8),
    (8, 10),
    (18, 19),
    (19, 11),
    (19, 12),
    (11, 13),
    (13, 15),
    (12, 14),
    (14, 16),
    (15, 20),
    (15, 22),
    (15, 24),
    (16, 21),
    (16, 23),
    (16, 25),
    (0, 1),
    (0, 2),
    (1, 3),
    (2, 4),
    (0, 17),
];
const SLOT_COLOURS: [&str; 5] = ["#e6550d", "#3182bd", "#31a354", "#756bb1", "#d6616b"];
/// Floor, wall, obstacle, person, other.
const CLASS_COLOURS: [&str; 5] = ["#bdbdbd", "#8c6d31", "#e7ba52", "#d62728", "#deebf7"];

const PLAN: f32 = 360.0;
const GAP: f32 = 20.0;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The floor panel: metres to pixels with the wearer's first pose at the
/// bottom centre, forward up.
fn plan(out: &mut String, s: &Sample) {
    let past: Vec<[f32; 2]> = s.observed().iter().map(|p| [p[0], p[2]]).collect();
    let fut: Vec<[f32; 2]> = s.future().iter().map(|p| [p[0], p[2]]).collect();
    let mut pts: Vec<[f32; 2]> = past.iter().chain(&fut).copied().collect();
    if let Some(t) = &s.truth {
        pts.extend(t.people.iter().flat_map(|p| p.xz.iter().flatten().copied()));
    }
    let reach = pts
        .iter()
        .map(|p| p[0].abs().max(p[1].abs()))
        .fold(4.0f32, f32::max)
        .min(15.0);
    let scale = PLAN / (2.0 * reach + 2.0);
    let (ox, oy) = (PLAN / 2.0, PLAN / 2.0);
    let px = |p: [f32; 2]| (ox + scale * p[0], oy - scale * p[1]);
    let _ = writeln!(
        out,
        r##"<defs><clipPath id="plan"><rect x="0" y="0" width="{PLAN}" height="{PLAN}"/></clipPath></defs><g><rect x="0" y="0" width="{PLAN}" height="{PLAN}" fill="#fafafa" stroke="#999"/><g clip-path="url(#plan)">"##
    );
    // A 1 m grid.
    let n = (reach + 1.0) as i32;
    for i in -n..=n {
        let (a, _) = px([i as f32, 0.0]);
        let (_, b) = px([0.0, i as f32]);
        let _ = writeln!(
            out,
            r##"<line x1="{a:.1}" y1="0" x2="{a:.1}" y2="{PLAN}" stroke="#eee"/><line x1="0" y1="{b:.1}" x2="{PLAN}" y2="{b:.1}" stroke="#eee"/>"##
        );
    }
    if let Some(t) = &s.truth {
        for w in &t.walls {
            let ((x0, y0), (x1, y1)) = (px([w[0], w[1]]), px([w[2], w[3]]));
            let _ = writeln!(
                out,
                r##"<line x1="{x0:.1}" y1="{y0:.1}" x2="{x1:.1}" y2="{y1:.1}" stroke="#8c6d31" stroke-width="3"/>"##
            );
        }
        for o in &t.obstacles {
            let (x, y) = px([o[0], o[1]]);
            let _ = writeln!(
                out,
                r##"<circle cx="{x:.1}" cy="{y:.1}" r="{:.1}" fill="#e7ba52"/>"##,
                o[2] * scale
            );
        }
        let n_obs = s.t_obs();
        for p in &t.people {
            let obs: Vec<String> = p.xz[..n_obs.min(p.xz.len())]
                .iter()
                .flatten()
                .map(|q| {
                    let (x, y) = px(*q);
                    format!("{x:.1},{y:.1}")
                })
                .collect();
            let future: Vec<String> = p.xz[(n_obs.saturating_sub(1)).min(p.xz.len())..]
                .iter()
                .flatten()
                .map(|q| {
                    let (x, y) = px(*q);
                    format!("{x:.1},{y:.1}")
                })
                .collect();
            let _ = writeln!(
                out,
                r##"<polyline points="{}" fill="none" stroke="#fdae6b" stroke-dasharray="3 3"/>"##,
                future.join(" ")
            );
            let _ = writeln!(
                out,
                r##"<polyline points="{}" fill="none" stroke="#e6550d" stroke-width="2"/>"##,
                obs.join(" ")
            );
            if let Some(q) = n_obs
                .checked_sub(1)
                .and_then(|i| p.xz.get(i))
                .copied()
                .flatten()
            {
                let (x, y) = px(q);
                let _ = writeln!(
                    out,
                    r##"<circle cx="{x:.1}" cy="{y:.1}" r="{:.1}" fill="none" stroke="#e6550d"/>"##,
                    p.radius * scale
                );
            }
        }
    }
    let line = |out: &mut String, v: &[[f32; 2]], colour: &str, extra: &str| {
        let p: Vec<String> = v
            .iter()
            .map(|q| {
                let (x, y) = px(*q);
                format!("{x:.1},{y:.1}")
            })
            .collect();
        let _ = writeln!(
            out,
            r##"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="2.5" {extra}/>"##,
            p.join(" ")
        );
        for q in v {
            let (x, y) = px(*q);
            let _ = writeln!(
                out,
                r##"<circle cx="{x:.1}" cy="{y:.1}" r="2.5" fill="{colour}"/>"##
            );
        }
    };
    if let (Some(a), Some(b)) = (past.len().checked_sub(2).map(|i| past[i]), past.last()) {
        let v = [b[0] - a[0], b[1] - a[1]];
        let cv: Vec<[f32; 2]> = (0..=fut.len())
            .map(|k| [b[0] + k as f32 * v[0], b[1] + k as f32 * v[1]])
            .collect();
        line(out, &cv, "#969696", r#"stroke-dasharray="4 4""#);
    }
    let mut joined = past.last().map(|p| vec![*p]).unwrap_or_default();
    joined.extend(&fut);
    line(out, &joined, "#31a354", r#"stroke-dasharray="6 3""#);
    line(out, &past, "#08519c", "");
    let _ = writeln!(
        out,
        r##"</g><text x="6" y="{:.0}" font-size="12">floor, 1 m grid: past blue, future green, CV grey, people orange</text></g>"##,
        PLAN + 14.0
    );
}

fn camera_view(out: &mut String, s: &Sample, cam: &Camera, x0: f32) {
    let (w, h) = (cam.width as f32, cam.height as f32);
    let _ = writeln!(
        out,
        r##"<g transform="translate({x0},0)"><rect x="0" y="0" width="{w}" height="{h}" fill="#222"/>"##
    );
    let n = s.t_obs();
    for i in 0..n {
        let alpha = if i + 1 == n { 1.0 } else { 0.25 };
        for (slot, t) in s.people.iter().enumerate() {
            let Some(Some(o)) = t.obs.get(i) else {
                continue;
            };
            let c = SLOT_COLOURS[slot % SLOT_COLOURS.len()];
            let b = o.bbox;
            let _ = writeln!(
                out,
                r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="{c}" opacity="{alpha}"/>"##,
                b[0],
                b[1],
                (b[2] - b[0]).max(0.0),
                (b[3] - b[1]).max(0.0)
            );
            let k = &o.keypoints;
            let found = |j: usize| j < KEYPOINTS && (k[j][0] != 0.0 || k[j][1] != 0.0);
            for (a, bj) in LIMBS {
                if found(a) && found(bj) {
                    let _ = writeln!(
                        out,
                        r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{c}" opacity="{alpha}"/>"##,
                        k[a][0], k[a][1], k[bj][0], k[bj][1]
                    );
                }
            }
            if i + 1 == n {
                for j in (0..KEYPOINTS).filter(|j| found(*j)) {
                    let _ = writeln!(
                        out,
                        r##"<circle cx="{:.1}" cy="{:.1}" r="1.5" fill="#fff"/>"##,
                        k[j][0], k[j][1]
                    );
                }
                let _ = writeln!(
                    out,
                    r##"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{c}" stroke="#fff"/><text x="{:.1}" y="{:.1}" font-size="10" fill="#fff">{slot}</text>"##,
                    o.center[0],
                    o.center[1],
                    b[0] + 2.0,
                    b[1] - 2.0
                );
            }
        }
    }
    let _ = writeln!(
        out,
        r##"<text x="6" y="{:.0}" font-size="12" fill="#fff">camera {}×{}: newest tick bright, earlier ticks faint</text></g>"##,
        h - 6.0,
        cam.width,
        cam.height
    );
}

fn map_panel(out: &mut String, m: &SceneMap, x0: f32, y0: f32, cell: f32, depth: bool) {
    let (w, h) = (m.width as usize, m.height as usize);
    let _ = writeln!(out, r#"<g transform="translate({x0},{y0})">"#);
    for r in 0..h {
        for c in 0..w {
            let Some(v) = m.cells.get(r * w + c) else {
                continue;
            };
            let fill = if depth {
                if *v == DEPTH_NONE {
                    "#000".to_string()
                } else {
                    // Near is bright: 0-25 m.
                    let g = 255 - (*v as u32).min(254);
                    format!("rgb({g},{g},{g})")
                }
            } else {
                CLASS_COLOURS
                    .get(*v as usize)
                    .copied()
                    .unwrap_or("#ff00ff")
                    .to_string()
            };
            let _ = writeln!(
                out,
                r#"<rect x="{:.1}" y="{:.1}" width="{cell:.2}" height="{cell:.2}" fill="{fill}"/>"#,
                c as f32 * cell,
                r as f32 * cell
            );
        }
    }
    let _ = writeln!(out, "</g>");
}

fn scene_panel(out: &mut String, seq: &SceneSeq, name: &str, x0: f32, y0: f32, depth: bool) -> f32 {
    let cell = 5.0;
    match seq {
        SceneSeq::Maps(m) if !m.is_empty() => {
            let last = &m[m.len() - 1];
            map_panel(out, last, x0, y0 + 14.0, cell, depth);
            let _ = writeln!(
                out,
                r#"<text x="{x0}" y="{:.0}" font-size="12">{name} map {}×{} (newest tick)</text>"#,
                y0 + 11.0,
                last.width,
                last.height
            );
            14.0 + last.height as f32 * cell
        }
        SceneSeq::Codes(c) if !c.is_empty() => {
            let code = &c[c.len() - 1];
            let max = code.iter().fold(1e-6f32, |a, v| a.max(v.abs()));
            let bw = 240.0 / code.len().max(1) as f32;
            for (i, v) in code.iter().enumerate() {
                let hgt = 40.0 * v.abs() / max;
                let colour = if *v >= 0.0 { "#3182bd" } else { "#de2d26" };
                let _ = writeln!(
                    out,
                    r#"<rect x="{:.2}" y="{:.1}" width="{:.2}" height="{hgt:.1}" fill="{colour}"/>"#,
                    x0 + i as f32 * bw,
                    y0 + 14.0 + 40.0 - hgt,
                    bw.max(0.5)
                );
            }
            let _ = writeln!(
                out,
                r#"<text x="{x0}" y="{:.0}" font-size="12">{name} code, {} values (newest tick)</text>"#,
                y0 + 11.0,
                code.len()
            );
            58.0
        }
        _ => {
            let _ = writeln!(
                out,
                r#"<text x="{x0}" y="{:.0}" font-size="12">no {name}</text>"#,
                y0 + 11.0
            );
            16.0
        }
    }
}

/// The whole picture of one sample.
pub fn sample_svg(s: &Sample, cam: &Camera) -> String {
    let mut body = String::new();
    plan(&mut body, s);
    let cx = PLAN + GAP;
    camera_view(&mut body, s, cam, cx);
    let mut y = cam.height as f32 + 10.0;
    y += scene_panel(&mut body, &s.semantics, "semantics", cx, y, false) + 6.0;
    y += scene_panel(&mut body, &s.depth, "depth", cx, y, true) + 6.0;
    let width = cx + (cam.width as f32).max(48.0 * 5.0) + 10.0;
    let height = y.max(PLAN) + 24.0;
    let title = format!(
        "{} · {} · {} · {} people · dt {:.3} s",
        s.meta.id,
        s.meta.source,
        s.meta.split.name(),
        s.people.len(),
        s.dt
    );
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" font-family=\"sans-serif\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"#fff\"/>\n{body}\
         <text x=\"6\" y=\"{:.0}\" font-size=\"12\">{}</text>\n</svg>\n",
        height - 8.0,
        esc(&title)
    )
}
