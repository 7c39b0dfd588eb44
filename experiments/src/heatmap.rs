//! Fig. 5d: the evolved values (q_s, p_v, η, α, β, γ, ω; one row each, top to bottom) over
//! the epochs of one SERP episode (one column each, P⁽⁰⁾ first), as a PNG heatmap without
//! text (labels belong to the markdown). Each row is normalised on its own, in log space
//! (the values move multiplicatively): its smallest value is dark blue, its largest yellow
//! (a viridis-like ramp), a constant row is mid-ramp.

use crate::trials::{EpochPoint, Method, Trial};
use plotters::prelude::*;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// Size of one cell [px].
const CELL: (u32, u32) = (36, 36);

/// Margin around the cells [px].
const MARGIN: u32 = 8;

/// Viridis anchors, low to high.
const RAMP: [(u8, u8, u8); 5] = [
    (68, 1, 84),
    (59, 82, 139),
    (33, 145, 140),
    (94, 201, 98),
    (253, 231, 37),
];

/// The representative SERP episode: among the SERP trials of `scenario` in bin `bin` that
/// were verified after at least one epoch, the one with the median epoch count (the
/// lowest trial index among equals); failing that, the first SERP trial with epochs.
pub fn representative<'a>(trials: &'a [Trial], scenario: &str, bin: &str) -> Option<&'a Trial> {
    let serp = |t: &&Trial| t.method == Method::Serp && t.path.len() > 1;
    let mut pool: Vec<&Trial> = trials
        .iter()
        .filter(serp)
        .filter(|t| t.scenario == scenario && t.bin == bin && t.verified)
        .collect();
    pool.sort_by_key(|t| (t.epochs, t.trial));
    pool.get(pool.len() / 2)
        .copied()
        .or_else(|| trials.iter().find(serp))
}

/// The ramp's colour at `x` ∈ [0, 1].
fn colour(x: f64) -> RGBColor {
    let x = x.clamp(0.0, 1.0) * (RAMP.len() - 1) as f64;
    let i = (x.floor() as usize).min(RAMP.len() - 2);
    let f = x - i as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    let (a, b) = (RAMP[i], RAMP[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Per-row log-normalised values: `rows[r][c]` ∈ [0, 1] for value r at column c.
pub fn normalise(path: &[EpochPoint]) -> Vec<Vec<f64>> {
    (0..7)
        .map(|r| {
            let logs: Vec<f64> = path.iter().map(|p| p.values[r].max(1e-9).ln()).collect();
            let lo = logs.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = logs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            logs.iter()
                .map(|&l| {
                    if hi - lo > 1e-12 {
                        (l - lo) / (hi - lo)
                    } else {
                        0.5
                    }
                })
                .collect()
        })
        .collect()
}

/// Draws `path` as the heatmap into the PNG file `out`.
pub fn write(path: &[EpochPoint], out: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let rows = normalise(path);
    let (w, h) = (
        2 * MARGIN + CELL.0 * path.len().max(1) as u32,
        2 * MARGIN + CELL.1 * rows.len() as u32,
    );
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        for (r, row) in rows.iter().enumerate() {
            for (c, &x) in row.iter().enumerate() {
                let x0 = (MARGIN + CELL.0 * c as u32) as i32;
                let y0 = (MARGIN + CELL.1 * r as u32) as i32;
                let x1 = x0 + CELL.0 as i32 - 1;
                let y1 = y0 + CELL.1 as i32 - 1;
                root.draw(&Rectangle::new([(x0, y0), (x1, y1)], colour(x).filled()))?;
            }
        }
        root.present()?;
    }
    write_png(out, (w, h), &rgb)
}

/// Writes the 8-bit RGB image `rgb` of `size` (width, height) [px] as the PNG file `out`.
pub fn write_png(
    out: &Path,
    size: (u32, u32),
    rgb: &[u8],
) -> Result<(), Box<dyn std::error::Error>> {
    let mut encoder = png::Encoder::new(BufWriter::new(File::create(out)?), size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.write_header()?.write_image_data(rgb)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(k: Option<usize>, eta: f64) -> EpochPoint {
        EpochPoint {
            k,
            kind: None,
            values: [1.0, 2.0, eta, 1.0, 1.0, 1.0, 1.0],
        }
    }

    #[test]
    fn rows_are_normalised_each_on_its_own_in_log_space() {
        let rows = normalise(&[
            point(None, 1.0),
            point(Some(0), 10.0),
            point(Some(1), 100.0),
        ]);
        assert_eq!(rows.len(), 7);
        assert_eq!(rows[0], vec![0.5; 3]);
        assert!((rows[2][1] - 0.5).abs() < 1e-12 && rows[2][2] == 1.0 && rows[2][0] == 0.0);
        assert_eq!(colour(0.0), RGBColor(68, 1, 84));
        assert_eq!(colour(1.0), RGBColor(253, 231, 37));
    }
}
