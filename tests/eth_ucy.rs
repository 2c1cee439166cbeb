//! `egonav-train eth-ucy` and `egonav-train show` on small hand-made
//! ETH-format files: the per-scene report, the picture of a converted sample,
//! and a malformed file named in the error. The converter's internals are
//! unit-tested in src/data/eth_ucy/tests.rs.

#![cfg(feature = "train")]

use std::fmt::Write as _;

/// `frame ped x y` lines, tab-separated like the standard files.
fn lines(rows: &[(u32, u32, f32, f32)]) -> String {
    let mut s = String::new();
    for (f, p, x, y) in rows {
        writeln!(s, "{f}.0\t{p}.0\t{x:.4}\t{y:.4}").unwrap();
    }
    s
}

/// Walker `ped` from `(x0, y0)` with velocity `(vx, vy)` m/s over `steps`
/// annotation steps of 0.4 s (10 frame ids each).
fn walker(ped: u32, x0: f32, y0: f32, vx: f32, vy: f32, steps: u32) -> Vec<(u32, u32, f32, f32)> {
    (0..=steps)
        .map(|i| {
            let t = 0.4 * i as f32;
            (10 * i, ped, x0 + vx * t, y0 + vy * t)
        })
        .collect()
}

fn sorted(mut rows: Vec<(u32, u32, f32, f32)>) -> Vec<(u32, u32, f32, f32)> {
    rows.sort_by_key(|r| (r.0, r.1));
    rows
}

#[test]
fn eth_ucy_subcommand_reports_per_scene() {
    let data = tempfile::tempdir().unwrap();
    let out = tempfile::tempdir().unwrap();
    let rows = sorted(
        [
            walker(1, 2.0, 1.0, 0.0, 1.2, 14),
            walker(2, 2.0, 4.0, 0.3, 1.0, 14),
        ]
        .concat(),
    );
    let dir = data.path().join("hotel/test");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("biwi_hotel.txt"), lines(&rows)).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_egonav-train"))
        .args(["eth-ucy", "--data"])
        .arg(data.path())
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("hotel"), "{stdout}");
    assert!(stdout.contains("samples (biwi_hotel 4)"), "{stdout}");
    assert!(stdout.contains("reference 0.262 / 0.494"), "{stdout}");
    // The picture of a converted sample.
    let svg = out.path().join("s.svg");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_egonav-train"))
        .arg("show")
        .arg(out.path().join("hotel"))
        .args(["--index", "0", "--out"])
        .arg(&svg)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.trim_end().ends_with("</svg>"));
    assert!(
        text.contains("biwi_hotel/") && text.contains("<polyline"),
        "{text}"
    );
    // Keypoints of the person ahead are drawn (white dots) and the maps are there.
    assert!(text.matches(r##"fill="#fff""##).count() >= 20);
    assert!(text.contains("semantics map 48×27") && text.contains("depth map"));
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_egonav-train"))
        .arg("show")
        .arg(out.path().join("hotel"))
        .args(["--index", "4", "--out"])
        .arg(&svg)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no index 4"));
    // A malformed file is an error naming it.
    std::fs::write(dir.join("biwi_hotel.txt"), "0\t1\t2\n").unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_egonav-train"))
        .args(["eth-ucy", "--data"])
        .arg(data.path())
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("biwi_hotel.txt: line 1"), "{err}");
}
