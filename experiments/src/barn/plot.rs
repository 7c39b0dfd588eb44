//! `barn.png`, without text (the legend is here and in the README):
//!
//! - top: the mean score of each world run, one bar per world in index order, full height
//!   = 0.5; green when every run succeeded, orange when one failed without a collision, red
//!   when one collided; the grey line is DWA's mean score over its runs on those worlds;
//! - below: up to four worlds drawn to scale (x from −5 to 1 m, y from 2 to 14 m, north up)
//!   — the first world run and the three lowest-scoring others — with their posts (grey),
//!   the first run's trajectory (blue), the start (black) and the goal circle (green).

use super::Benchmark;
use super::drive::GOAL_RADIUS;
use super::posts::POST_RADIUS;
use super::runs::Results;
use super::score::{GOAL, START};
use plotters::prelude::*;
use std::path::Path;

/// Margin around everything [px].
const MARGIN: i32 = 10;
/// Width of one world's score bar [px].
const BAR: i32 = 3;
/// Height of a bar of score 0.5 [px].
const BAR_HEIGHT: i32 = 180;
/// Scale of the world panels [px/m] and their extent [m].
const SCALE: f64 = 30.0;
const VIEW_X: (f64, f64) = (-5.0, 1.0);
const VIEW_Y: (f64, f64) = (2.0, 14.0);
/// Worlds drawn to scale.
const PANELS: usize = 4;

type Error = Box<dyn std::error::Error>;

/// The worlds drawn to scale: the first one run, then the lowest-scoring others.
pub fn panel_worlds(results: &Results) -> Vec<usize> {
    let mut scored: Vec<(usize, f64)> = results
        .worlds
        .iter()
        .map(|&w| (w, mean_score(results, w)))
        .collect();
    let Some(&(first, _)) = scored.first() else {
        return Vec::new();
    };
    scored.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    let others = scored.iter().map(|&(w, _)| w).filter(|&w| w != first);
    std::iter::once(first).chain(others).take(PANELS).collect()
}

fn mean_score(results: &Results, world: usize) -> f64 {
    let (sum, n) = results
        .lines()
        .filter(|r| r.world == world)
        .fold((0.0, 0usize), |(s, n), r| (s + r.metric, n + 1));
    if n == 0 { 0.0 } else { sum / n as f64 }
}

/// Draws the figure into the PNG file `out`.
pub fn write(results: &Results, bench: &Benchmark, out: &Path) -> Result<(), Error> {
    let panel = (
        ((VIEW_X.1 - VIEW_X.0) * SCALE) as i32,
        ((VIEW_Y.1 - VIEW_Y.0) * SCALE) as i32,
    );
    let bars_width = BAR * results.worlds.len() as i32;
    let panels_width = (panel.0 + MARGIN) * PANELS as i32;
    let w = (2 * MARGIN + bars_width.max(panels_width)) as u32;
    let h = (3 * MARGIN + BAR_HEIGHT + panel.1) as u32;
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        draw_bars(&root, results)?;
        let top = 2 * MARGIN + BAR_HEIGHT;
        for (k, world) in panel_worlds(results).into_iter().enumerate() {
            let left = MARGIN + k as i32 * (panel.0 + MARGIN);
            draw_world(&root, results, bench, world, (left, top))?;
        }
        root.present()?;
    }
    crate::heatmap::write_png(out, (w, h), &rgb)
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

fn draw_bars(root: &Area, results: &Results) -> Result<(), Error> {
    let base = MARGIN + BAR_HEIGHT;
    let height = |score: f64| (score / 0.5 * f64::from(BAR_HEIGHT)).round() as i32;
    for (k, &world) in results.worlds.iter().enumerate() {
        let runs = results.lines().filter(|r| r.world == world);
        let (collided, failed) = runs.fold((false, false), |(c, f), r| {
            (c || r.collided, f || !r.success)
        });
        let colour = match (collided, failed) {
            (true, _) => RGBColor(200, 40, 40),
            (false, true) => RGBColor(240, 150, 30),
            _ => RGBColor(60, 160, 80),
        };
        let x0 = MARGIN + BAR * k as i32;
        let top = base - height(mean_score(results, world)).max(1);
        root.draw(&Rectangle::new(
            [(x0, top), (x0 + BAR - 2, base)],
            colour.filled(),
        ))?;
    }
    if let Some(dwa) = results.all.dwa {
        let y = base - height(dwa.score);
        let x1 = MARGIN + BAR * results.worlds.len() as i32;
        root.draw(&PathElement::new(
            vec![(MARGIN, y), (x1, y)],
            RGBColor(120, 120, 120),
        ))?;
    }
    root.draw(&PathElement::new(
        vec![
            (MARGIN, base + 1),
            (MARGIN + BAR * results.worlds.len() as i32, base + 1),
        ],
        BLACK,
    ))?;
    Ok(())
}

fn draw_world(
    root: &Area,
    results: &Results,
    bench: &Benchmark,
    world: usize,
    (left, top): (i32, i32),
) -> Result<(), Error> {
    let px = |x: f64, y: f64| {
        (
            left + ((x - VIEW_X.0) * SCALE).round() as i32,
            top + ((VIEW_Y.1 - y) * SCALE).round() as i32,
        )
    };
    let (x1, y1) = px(VIEW_X.1, VIEW_Y.0);
    root.draw(&Rectangle::new(
        [(left, top), (x1, y1)],
        RGBColor(200, 200, 200),
    ))?;
    let radius = (POST_RADIUS * SCALE).round() as i32;
    for c in bench.grids[world].occupied_centres() {
        root.draw(&Circle::new(
            px(c.x, c.y),
            radius,
            RGBColor(110, 110, 110).filled(),
        ))?;
    }
    let goal_radius = (GOAL_RADIUS * SCALE).round() as i32;
    root.draw(&Circle::new(
        px(GOAL.x, GOAL.y),
        goal_radius,
        RGBColor(60, 160, 80),
    ))?;
    root.draw(&Circle::new(px(START.x, START.y), 4, BLACK.filled()))?;
    let first = results.outcomes.iter().find(|o| o.run.world == world);
    if let Some(o) = first {
        let line: Vec<(i32, i32)> = o.trajectory.iter().map(|p| px(p[1], p[2])).collect();
        root.draw(&PathElement::new(
            line,
            RGBColor(30, 80, 220).stroke_width(2),
        ))?;
    }
    Ok(())
}
