//! The run's outputs: a markdown report (Tables II and III, P*, the heatmap's legend,
//! timings), the JSON of everything, and the heatmap PNG.

use crate::trials::{Bin, POINT_NAMES};
use crate::{Results, heatmap};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// File names inside the output folder.
pub const MARKDOWN: &str = "results.md";
/// See [`MARKDOWN`].
pub const JSON: &str = "results.json";
/// See [`MARKDOWN`].
pub const HEATMAP: &str = "heatmap.png";

fn percent(x: f64) -> String {
    format!("{:.0} %", 100.0 * x)
}

fn opt(x: Option<f64>) -> String {
    x.map_or("—".into(), |x| format!("{x:.2}"))
}

/// The markdown report; `heatmap` names the episode drawn, if any.
pub fn markdown(r: &Results, heatmap: Option<&crate::trials::Trial>) -> String {
    let mut md = String::new();
    let s = &r.settings;
    let _ = writeln!(
        md,
        "# SERP SIL experiments\n\n{} trials per scenario and bin, seed {}, Y = {}, IL every {} epochs (SERP), grid {}³.\n",
        s.trials, s.seed, s.ase.epochs, s.ase.il_every, s.grid_points
    );
    let _ = writeln!(md, "## P* (grid search)\n");
    let _ = writeln!(
        md,
        "| scenario | q_s | p_v | η | time [s] | min clearance [m] | verified cells |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for p in &r.pstar {
        match p.best {
            Some(b) => {
                let _ = writeln!(
                    md,
                    "| {} | {:.3} | {:.3} | {:.3} | {:.1} | {:.3} | {}/{} |",
                    p.scenario,
                    b.p[0],
                    b.p[1],
                    b.p[2],
                    b.time,
                    b.clearance,
                    p.verified_cells,
                    p.cells.len()
                );
            }
            None => {
                let _ = writeln!(
                    md,
                    "| {} | — | — | — | — | — | 0/{} |",
                    p.scenario,
                    p.cells.len()
                );
            }
        }
    }
    let _ = writeln!(
        md,
        "\n## Table II: SR / MAEC over all trials (failures = Y) / MAEC over successes\n"
    );
    let _ = write!(md, "| scenario | deviation |");
    for m in &s.methods {
        let _ = write!(md, " {} |", m.name());
    }
    let _ = write!(md, "\n|---|---|");
    for _ in &s.methods {
        let _ = write!(md, "---|");
    }
    md.push('\n');
    for name in &s.scenarios {
        for bin in &s.bins {
            let _ = write!(md, "| {name} | {} |", bin.label());
            for m in &s.methods {
                let row = r
                    .table2
                    .iter()
                    .find(|t| &t.scenario == name && t.bin == bin.label() && t.method == *m);
                let cell = match row {
                    Some(t) if t.rates.trials > 0 && m.budget() > 0 => format!(
                        "{} / {:.2} / {}",
                        percent(t.rates.sr),
                        t.rates.maec_all,
                        opt(t.rates.maec_verified)
                    ),
                    Some(t) if t.rates.trials > 0 => percent(t.rates.sr),
                    _ => "no P*".into(),
                };
                let _ = write!(md, " {cell} |");
            }
            md.push('\n');
        }
    }
    if !r.table3.is_empty() {
        let _ = writeln!(
            md,
            "\n## Table III: door × extra boxes, from the table defaults (last drive)\n"
        );
        let _ = writeln!(
            md,
            "| door | boxes | ASE | success | epochs | time [s] | speed avg ± std [m/s] | accel avg ± std [m/s²] |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
        for row in &r.table3 {
            let m = &row.motion;
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {:.1} | {:.2} ± {:.2} | {:.2} ± {:.2} |",
                row.cell.door.name(),
                row.cell.extras,
                if row.cell.ase { "with" } else { "without" },
                if row.success { "✓" } else { "✗" },
                row.epochs,
                m.time,
                m.speed_mean,
                m.speed_std,
                m.accel_mean,
                m.accel_std
            );
        }
    }
    if let Some(t) = heatmap {
        let _ = writeln!(
            md,
            "\n## Fig. 5d: `{HEATMAP}`\n\nSERP on `{}`, {}, trial {} ({} epochs, {}). Rows top to bottom: {}; columns: P⁽⁰⁾, then epochs 0 … {}; each row log-normalised (dark: its smallest value, yellow: its largest).\n",
            t.scenario,
            t.bin,
            t.trial,
            t.epochs,
            if t.verified { "verified" } else { "exhausted" },
            POINT_NAMES.join(", "),
            t.path.len().saturating_sub(2)
        );
        let _ = writeln!(md, "| column | kind | {} |", POINT_NAMES.join(" | "));
        let _ = writeln!(md, "|---|---|{}", "---|".repeat(POINT_NAMES.len()));
        for p in &t.path {
            let k = p.k.map_or("P⁽⁰⁾".into(), |k| k.to_string());
            let values: Vec<String> = p.values.iter().map(|v| format!("{v:.3}")).collect();
            let _ = writeln!(
                md,
                "| {k} | {} | {} |",
                p.kind.as_deref().unwrap_or("—"),
                values.join(" | ")
            );
        }
    }
    let t = &r.timings;
    let _ = writeln!(
        md,
        "\n## Timings\n\ngrid {:.1} s (mean drive {} s), Table II {:.1} s, Table III {:.1} s, total {:.1} s on {} threads.",
        t.grid_s,
        opt(t.attempt_mean_s),
        t.table2_s,
        t.table3_s,
        t.total_s,
        t.jobs
    );
    md
}

/// Writes [`MARKDOWN`], [`JSON`] and (if an episode qualifies) [`HEATMAP`] into `dir`
/// (created if missing); returns the markdown.
pub fn write(r: &Results, dir: &Path) -> Result<String, Box<dyn std::error::Error>> {
    std::fs::create_dir_all(dir)?;
    let (scenario, bin) = (
        r.settings.scenarios.first().cloned().unwrap_or_default(),
        r.settings.bins.last().map(Bin::label).unwrap_or_default(),
    );
    let chosen = heatmap::representative(&r.trials, &scenario, &bin);
    if let Some(t) = chosen {
        heatmap::write(&t.path, &dir.join(HEATMAP))?;
    }
    let md = markdown(r, chosen);
    std::fs::write(dir.join(MARKDOWN), &md)?;
    std::fs::write(dir.join(JSON), serde_json::to_string_pretty(r)?)?;
    Ok(md)
}

/// Path of the JSON in `dir`.
pub fn json_path(dir: &Path) -> PathBuf {
    dir.join(JSON)
}
