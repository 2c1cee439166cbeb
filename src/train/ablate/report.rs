//! The ablation's written results: the markdown tables, the SVG charts
//! and, over several folds, the averaged table.

use super::*;

const CSV_HEADER: &str = "table,method,n,p_mse,o_mse,e_mse,e_mse_std,f_mse,mse_1.0s,mse_1.5s,mse_2.0s,mse_2.5s,mse_3.0s,ade_m,fde_m,heading_deg,seconds";

pub(super) fn write_tables(
    out: &Path,
    name: &str,
    recipe: &str,
    results: &[Outcome],
) -> Result<(), String> {
    let titles = [
        (1, "Table I: methods"),
        (2, "Table II: fusion"),
        (3, "Table III: modalities"),
    ];
    let mut csv = String::from(CSV_HEADER) + "\n";
    for (t, title) in titles {
        let rows: Vec<_> = results.iter().filter(|r| r.0.table == t).collect();
        if rows.is_empty() {
            continue;
        }
        let trained = if recipe.is_empty() {
            String::new()
        } else {
            format!("Training: {recipe}.\n\n")
        };
        let mut md = format!(
            "# {title} ({name})\n\n{trained}{}\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
            Summary::HEADER
        );
        for (row, res, why) in rows {
            match res {
                Some(r) => {
                    let label = match r.e_mse_std {
                        Some(sd) => format!("{} (E-MSE ± {sd:.1e})", r.label),
                        None => r.label.clone(),
                    };
                    md += &r.summary.row(&label);
                    md.push('\n');
                    let s = &r.summary;
                    let _ = write!(
                        csv,
                        "{t},{},{},{:e},{:e},{:e},{},{:e}",
                        r.label,
                        s.n,
                        s.p_mse,
                        s.o_mse,
                        s.e_mse,
                        r.e_mse_std.map_or(String::new(), |v| format!("{v:e}")),
                        s.f_mse
                    );
                    for v in &s.mse_at {
                        let _ = write!(csv, ",{v:e}");
                    }
                    let _ = writeln!(
                        csv,
                        ",{:.4},{:.4},{:.2},{:.0}",
                        s.ade_m, s.fde_m, s.heading_deg, r.seconds
                    );
                }
                None => {
                    let _ = writeln!(md, "| {} | {why} |||||||||||||", row.label);
                }
            }
        }
        let path = out.join(format!("table{t}.md"));
        std::fs::write(&path, md).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let path = out.join("tables.csv");
    std::fs::write(&path, csv).map_err(|e| format!("{}: {e}", path.display()))
}

pub(super) fn write_charts(out: &Path, ds: &Dataset, results: &[Outcome]) -> Result<(), String> {
    let write = |name: &str, svg: String| {
        let p = out.join(name);
        std::fs::write(&p, svg).map_err(|e| format!("{}: {e}", p.display()))
    };
    let table1: Vec<&RowResult> = results
        .iter()
        .filter(|r| r.0.table == 1)
        .filter_map(|r| r.1.as_ref())
        .collect();
    // Fig. 6b: error against the prediction horizon.
    let series: Vec<Series> = table1
        .iter()
        .map(|r| Series {
            name: r.label.clone(),
            points: r
                .summary
                .mse_at
                .iter()
                .enumerate()
                .map(|(i, v)| (1.0 + 0.5 * i as f64, *v))
                .collect(),
            dots: true,
            dashed: false,
        })
        .collect();
    write(
        "fig6b-horizon.svg",
        lines(
            &format!("MSE against horizon ({})", ds.name),
            "horizon s",
            "MSE",
            &series,
            false,
        ),
    )?;
    // Fig. 7: observed, true and predicted paths, x-z (top view) and z-y (side view).
    for (e, &i) in ds.examples.iter().enumerate() {
        let s = &ds.test[i];
        for (plane, (u, v), (xl, yl)) in [
            ("xz", (0usize, 2usize), ("x m", "z m")),
            ("zy", (2, 1), ("z m", "y m")),
        ] {
            let pts = |ps: &[Pose7]| {
                ps.iter()
                    .map(|p| (p[u] as f64, p[v] as f64))
                    .collect::<Vec<_>>()
            };
            let last = s.observed()[s.t_obs() - 1];
            let with_start = |ps: &[Pose7]| {
                std::iter::once(last)
                    .chain(ps.iter().copied())
                    .collect::<Vec<_>>()
            };
            let mut series = vec![
                Series {
                    name: "observed".into(),
                    points: pts(s.observed()),
                    dots: true,
                    dashed: false,
                },
                Series {
                    name: "ground truth".into(),
                    points: pts(&with_start(s.future())),
                    dots: true,
                    dashed: true,
                },
            ];
            for r in &table1 {
                if let Some(p) = r.examples.get(e) {
                    series.push(Series {
                        name: r.label.clone(),
                        points: pts(&with_start(p)),
                        dots: false,
                        dashed: false,
                    });
                }
            }
            write(
                &format!("fig7-{e}-{plane}.svg"),
                lines(
                    &format!("{} sample {} ({plane})", ds.name, s.meta.id),
                    xl,
                    yl,
                    &series,
                    plane == "xz",
                ),
            )?;
        }
    }
    // Training curves of the CXA runs.
    for (row, res, _) in results {
        if res.is_none() || !matches!(row.method, Method::Cxa(..)) {
            continue;
        }
        let log = out.join("runs").join(&row.key).join("log.csv");
        let Ok(text) = std::fs::read_to_string(&log) else {
            continue;
        };
        let (mut tr, mut te) = (Vec::new(), Vec::new());
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let (Some(ep), Some(a)) = (
                f.first().and_then(|v| v.parse::<f64>().ok()),
                f.get(1).and_then(|v| v.parse::<f64>().ok()),
            ) else {
                continue;
            };
            tr.push((ep, a));
            if let Some(b) = f.get(2).and_then(|v| v.parse::<f64>().ok()) {
                te.push((ep, b));
            }
        }
        let series = vec![
            Series {
                name: "train".into(),
                points: tr,
                dots: false,
                dashed: false,
            },
            Series {
                name: "test".into(),
                points: te,
                dots: false,
                dashed: true,
            },
        ];
        write(
            &format!("training-{}.svg", row.key),
            lines(
                &format!("{} ({})", row.label, ds.name),
                "epoch",
                "normalised MSE",
                &series,
                false,
            ),
        )?;
    }
    Ok(())
}

/// Table I across datasets: ADE and E-MSE per dataset, their means, and each
/// method's mean ADE against constant velocity's.
/// `OUT/table<t>-average.md` for each table made: per dataset and mean ADE
/// and E-MSE, and the mean's change against the table's reference row
/// (constant velocity, CXA fusion, Y alone). Rows that ran nowhere are left out.
pub(super) fn write_average(out: &Path, per: &[(String, Vec<Outcome>)]) -> Result<(), String> {
    for (table, title, first, first_key) in [
        (1u8, "I", "CV", "cv"),
        (2, "II", "CXA", "cxa-cxa-"),
        (3, "III", "Y", "cxa-cxa-y"),
    ] {
        let keys: Vec<(String, String)> = per[0]
            .1
            .iter()
            .filter(|r| {
                r.0.table == table
                    && per.iter().any(|(_, rows)| {
                        rows.iter()
                            .any(|x| x.0.table == table && x.0.key == r.0.key && x.1.is_some())
                    })
            })
            .map(|r| (r.0.key.clone(), r.0.label.clone()))
            .collect();
        if keys.is_empty() {
            continue;
        }
        // (mean ADE, mean E-MSE, each dataset's (ADE, E-MSE))
        type Means = (f64, f64, Vec<(f64, f64)>);
        let mean_of = |key: &str| -> Option<Means> {
            let mut v = Vec::new();
            for (_, rows) in per {
                let r = rows
                    .iter()
                    .find(|r| r.0.table == table && r.0.key == key)?
                    .1
                    .as_ref()?;
                v.push((r.summary.ade_m, r.summary.e_mse));
            }
            let n = v.len() as f64;
            Some((
                v.iter().map(|x| x.0).sum::<f64>() / n,
                v.iter().map(|x| x.1).sum::<f64>() / n,
                v,
            ))
        };
        let mut md = format!("# Table {title} averaged over the datasets\n\n| method |");
        for (n, _) in per {
            let _ = write!(md, " {n} ADE m | {n} E-MSE |");
        }
        let _ = writeln!(
            md,
            " mean ADE m | mean E-MSE | ADE vs {first} | E-MSE vs {first} |"
        );
        md += "|---|";
        md += &"---|---|".repeat(per.len());
        md += "---|---|---|---|\n";
        // The reference row: CV, the CXA fusion, Y alone (none when skipped).
        let reference = keys
            .iter()
            .find(|(k, _)| {
                if table == 2 {
                    k.starts_with(first_key)
                } else {
                    k == first_key
                }
            })
            .and_then(|(k, _)| mean_of(k));
        for (key, label) in &keys {
            match mean_of(key) {
                Some((ade, e, v)) => {
                    let _ = write!(md, "| {label} |");
                    for (a, e) in v {
                        let _ = write!(md, " {a:.3} | {e:.3e} |");
                    }
                    let rel = |x: f64, r: Option<f64>| {
                        r.map_or("-".into(), |r| format!("{:+.1} %", 100.0 * (x / r - 1.0)))
                    };
                    let _ = writeln!(
                        md,
                        " {ade:.3} | {e:.3e} | {} | {} |",
                        rel(ade, reference.as_ref().map(|r| r.0)),
                        rel(e, reference.as_ref().map(|r| r.1))
                    );
                }
                None => {
                    let _ = writeln!(md, "| {label} | not on every dataset |");
                }
            }
        }
        let p = out.join(format!("table{table}-average.md"));
        std::fs::write(&p, md).map_err(|e| format!("{}: {e}", p.display()))?;
    }
    Ok(())
}
