//! The local map a vision-language model is shown: a 1 m grid, obstacle points, the recent
//! trajectory, the robot's footprint and heading, centred on the robot with world-aligned axes (x right,
//! y up), drawn into an RGB buffer at a fixed scale (no text, so no fonts) and encoded as PNG:
//! [`render_local_map`] for the advisor (world frame), [`render_scan`] for the captioner
//! (robot frame, heading right).

use nalgebra::Vector2;
use plotters::prelude::*;
use serp_core::ase::AdvisorContext;
use serp_core::footprint::{Footprint, MAX_VERTICES};
use serp_core::kinematics::Pose;
use std::fmt;

/// Background.
pub const BACKGROUND: RGBColor = WHITE;
/// Grid lines, every metre of the world frame.
pub const GRID: RGBColor = RGBColor(220, 220, 220);
/// Obstacle points.
pub const OBSTACLE: RGBColor = BLACK;
/// The recent trajectory.
pub const TRAJECTORY: RGBColor = RGBColor(40, 90, 220);
/// The footprint.
pub const FOOTPRINT: RGBColor = RGBColor(40, 170, 60);
/// The heading line.
pub const HEADING: RGBColor = RGBColor(220, 30, 30);

/// Radius of an obstacle dot [px].
const DOT_PX: i32 = 3;

/// Length of the heading line [m].
const HEADING_M: f64 = 0.8;

/// How the local map is drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct MapView {
    /// The robot's footprint (body frame, origin at the pose's reference point).
    pub footprint: Footprint,
    /// Width and height of the square image, in pixels.
    pub size_px: u32,
    /// Scale [m per pixel].
    pub metres_per_px: f64,
}

impl MapView {
    /// A 256 × 256 px view at 3 cm per pixel (7.7 m across) of a robot with `footprint`.
    pub fn new(footprint: Footprint) -> Self {
        MapView {
            footprint,
            size_px: 256,
            metres_per_px: 0.03,
        }
    }

    /// Width of the area shown, in metres.
    pub fn span(&self) -> f64 {
        f64::from(self.size_px) * self.metres_per_px
    }

    /// Pixel of world point `(x, y)` seen from `pose`.
    fn pixel(&self, pose: Pose, x: f64, y: f64) -> (i32, i32) {
        let centre = f64::from(self.size_px) / 2.0;
        let px = centre + (x - pose.x) / self.metres_per_px;
        let py = centre - (y - pose.y) / self.metres_per_px;
        (px.round() as i32, py.round() as i32)
    }
}

/// The map could not be drawn or encoded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MapError(pub String);

impl fmt::Display for MapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "local map: {}", self.0)
    }
}

impl std::error::Error for MapError {}

/// What a map shows: world-frame points, a trajectory and the robot at its pose.
struct Drawing<'a> {
    /// The robot's pose, at the centre of the image.
    pose: Pose,
    /// Obstacle points [m].
    points: &'a [[f64; 2]],
    /// Past poses of the robot, oldest first.
    trajectory: Vec<Pose>,
}

/// The PNG of the local map at the failing tick of `ctx`: its nearest obstacle points, its
/// trajectory and the robot at its pose.
pub fn render_local_map(ctx: &AdvisorContext, view: &MapView) -> Result<Vec<u8>, MapError> {
    let c = &ctx.failure.context;
    let drawing = Drawing {
        pose: c.tick.pose,
        points: &c.nearest,
        trajectory: c.trajectory.iter().map(|t| t.pose).collect(),
    };
    render(&drawing, view)
}

/// The PNG of one scan in the robot frame (x forward, to the right of the image; y left,
/// up): the robot at the centre heading right, `points` [m] around it, no trajectory.
pub fn render_scan(points: &[[f64; 2]], view: &MapView) -> Result<Vec<u8>, MapError> {
    let drawing = Drawing {
        pose: Pose::default(),
        points,
        trajectory: Vec::new(),
    };
    render(&drawing, view)
}

fn render(drawing: &Drawing, view: &MapView) -> Result<Vec<u8>, MapError> {
    let size = view.size_px;
    if size == 0 || !(view.metres_per_px.is_finite() && view.metres_per_px > 0.0) {
        return Err(MapError(format!(
            "a {size} px view at {} m/px is empty",
            view.metres_per_px
        )));
    }
    let mut rgb = vec![0u8; 3 * size as usize * size as usize];
    draw(&mut rgb, drawing, view).map_err(|e| MapError(e.to_string()))?;
    let mut png_bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut png_bytes, size, size);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder
        .write_header()
        .and_then(|mut w| w.write_image_data(&rgb).and_then(|()| w.finish()))
        .map_err(|e| MapError(e.to_string()))?;
    Ok(png_bytes)
}

fn draw(
    rgb: &mut [u8],
    drawing: &Drawing,
    view: &MapView,
) -> Result<(), Box<dyn std::error::Error>> {
    let pose = drawing.pose;
    let root = BitMapBackend::with_buffer(rgb, (view.size_px, view.size_px)).into_drawing_area();
    root.fill(&BACKGROUND)?;
    let half = view.span() / 2.0;
    let metres = |centre: f64| (centre - half).ceil() as i64..=(centre + half).floor() as i64;
    for m in metres(pose.x) {
        let x = m as f64;
        let ends = vec![
            view.pixel(pose, x, pose.y - half),
            view.pixel(pose, x, pose.y + half),
        ];
        root.draw(&PathElement::new(ends, GRID))?;
    }
    for m in metres(pose.y) {
        let y = m as f64;
        let ends = vec![
            view.pixel(pose, pose.x - half, y),
            view.pixel(pose, pose.x + half, y),
        ];
        root.draw(&PathElement::new(ends, GRID))?;
    }
    let path: Vec<(i32, i32)> = drawing
        .trajectory
        .iter()
        .map(|p| view.pixel(pose, p.x, p.y))
        .collect();
    root.draw(&PathElement::new(path, TRAJECTORY.stroke_width(2)))?;
    let mut corners = [Vector2::zeros(); MAX_VERTICES];
    let n = view.footprint.world_vertices(pose, &mut corners);
    let outline: Vec<(i32, i32)> = corners[..n]
        .iter()
        .map(|v| view.pixel(pose, v.x, v.y))
        .collect();
    root.draw(&Polygon::new(outline, FOOTPRINT.filled()))?;
    let tip = view.pixel(
        pose,
        pose.x + HEADING_M * pose.theta.cos(),
        pose.y + HEADING_M * pose.theta.sin(),
    );
    let centre = view.pixel(pose, pose.x, pose.y);
    root.draw(&PathElement::new(
        vec![centre, tip],
        HEADING.stroke_width(3),
    ))?;
    for [x, y] in drawing.points {
        root.draw(&Circle::new(
            view.pixel(pose, *x, *y),
            DOT_PX,
            OBSTACLE.filled(),
        ))?;
    }
    root.present()?;
    Ok(())
}
