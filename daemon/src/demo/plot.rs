//! The PNG of a run: the trajectory on a 1 m grid with the obstacle points the robot
//! perceived, the start, the goal and the end.

use super::track::{CLOUD_CELL, Tracker};
use plotters::prelude::*;

/// Largest plot [px].
const PLOT_MAX: (f64, f64) = (1600.0, 1000.0);
/// Finest plot scale [px/m].
const PLOT_MAX_SCALE: f64 = 80.0;
/// Free space around the plotted run [m].
const PLOT_MARGIN: f64 = 1.0;

const GRID: RGBColor = RGBColor(225, 225, 225);
const PERCEIVED: RGBColor = RGBColor(70, 70, 70);
const TRAJECTORY: RGBColor = RGBColor(31, 119, 180);
const START: RGBColor = RGBColor(44, 160, 44);
const GOAL: RGBColor = RGBColor(214, 39, 40);

/// The world rectangle a plot shows and its scale.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Frame {
    x: (f64, f64),
    y: (f64, f64),
    /// [px/m].
    scale: f64,
}

impl Frame {
    /// Everything in `points` with [`PLOT_MARGIN`] around, at the finest scale that fits.
    fn around(points: impl Iterator<Item = (f64, f64)>) -> Frame {
        let (mut x, mut y) = (
            (f64::INFINITY, -f64::INFINITY),
            (f64::INFINITY, -f64::INFINITY),
        );
        for (px, py) in points {
            x = (x.0.min(px), x.1.max(px));
            y = (y.0.min(py), y.1.max(py));
        }
        let x = (x.0 - PLOT_MARGIN, x.1 + PLOT_MARGIN);
        let y = (y.0 - PLOT_MARGIN, y.1 + PLOT_MARGIN);
        let scale = (PLOT_MAX.0 / (x.1 - x.0))
            .min(PLOT_MAX.1 / (y.1 - y.0))
            .min(PLOT_MAX_SCALE);
        Frame { x, y, scale }
    }

    /// Width and height [px].
    fn pixels(&self) -> (u32, u32) {
        let px = |span: (f64, f64)| ((span.1 - span.0) * self.scale).round().max(1.0) as u32;
        (px(self.x), px(self.y))
    }

    /// Lines every metre across the frame.
    fn grid(&self) -> impl Iterator<Item = Vec<(f64, f64)>> + '_ {
        let metres =
            |(lo, hi): (f64, f64)| (lo.ceil() as i64..=hi.floor() as i64).map(|m| m as f64);
        let verticals = metres(self.x).map(|x| vec![(x, self.y.0), (x, self.y.1)]);
        let horizontals = metres(self.y).map(|y| vec![(self.x.0, y), (self.x.1, y)]);
        verticals.chain(horizontals)
    }
}

/// The PNG of a run: a 1 m grid, the perceived obstacle points, the ground-truth trajectory,
/// the start (green dot), the goal (red cross in a circle of the reach radius) and the end
/// (blue dot; a red cross on a collision). No text: no fonts needed.
pub(super) fn plot(tracker: &Tracker, collided: bool) -> Result<Vec<u8>, String> {
    let start = (tracker.start.x, tracker.start.y);
    let goal = tracker.goal.map(|g| (g.x, g.y));
    let end = tracker.trajectory.last().copied().unwrap_or(start);
    let everything = tracker
        .cloud
        .points()
        .chain(tracker.trajectory.iter().copied());
    let frame = Frame::around(everything.chain([start]).chain(goal));
    let (w, h) = frame.pixels();
    let mut rgb = vec![0u8; 3 * w as usize * h as usize];
    draw(&mut rgb, frame, tracker, (start, goal, end, collided)).map_err(|e| e.to_string())?;
    encode_png(&rgb, w, h).map_err(|e| e.to_string())
}

type Marks = ((f64, f64), Option<(f64, f64)>, (f64, f64), bool);

fn draw(
    rgb: &mut [u8],
    frame: Frame,
    tracker: &Tracker,
    (start, goal, end, collided): Marks,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(rgb, frame.pixels()).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart =
        ChartBuilder::on(&root).build_cartesian_2d(frame.x.0..frame.x.1, frame.y.0..frame.y.1)?;
    chart.draw_series(frame.grid().map(|line| PathElement::new(line, GRID)))?;
    let dot = ((CLOUD_CELL * frame.scale / 2.0).round() as i32).max(1);
    chart.draw_series(
        tracker
            .cloud
            .points()
            .map(|p| Circle::new(p, dot, PERCEIVED.filled())),
    )?;
    let line = TRAJECTORY.stroke_width(3);
    chart.draw_series(LineSeries::new(tracker.trajectory.iter().copied(), line))?;
    chart.draw_series([Circle::new(start, 7, START.filled())])?;
    if let Some(goal) = goal {
        let radius = (tracker.reach_radius * frame.scale).round() as i32;
        chart.draw_series([Circle::new(goal, radius, GOAL.stroke_width(2))])?;
        chart.draw_series([Cross::new(goal, 8, GOAL.stroke_width(3))])?;
    }
    chart.draw_series([Circle::new(end, 5, TRAJECTORY.filled())])?;
    if collided {
        chart.draw_series([Cross::new(end, 12, GOAL.stroke_width(4))])?;
    }
    root.present()?;
    Ok(())
}

fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::testing::corridor;

    #[test]
    fn the_plot_is_a_png_sized_to_the_run() {
        let setup = corridor(&[]);
        let mut tracker = Tracker::new(&setup, 0.3).unwrap();
        tracker.trajectory = (0..150).map(|i| (1.0 + 0.1 * f64::from(i), 0.0)).collect();
        tracker.cloud.cells = (0..400).map(|i| (i, 24)).collect();
        let png = plot(&tracker, false).unwrap();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
        let frame = Frame::around([(0.0, -1.0), (20.0, 1.0)].into_iter());
        assert_eq!(frame.pixels(), (1600, 291));
    }
}
