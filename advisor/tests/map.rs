//! The local map PNG: decodes, has the configured size, shows what it should where.

mod common;

use common::{Situation, footprint};
use serp_advisor::map::{FOOTPRINT, GRID, HEADING, OBSTACLE, TRAJECTORY};
use serp_advisor::{MapView, render_local_map, render_scan};

/// Decoded RGB image: width, height, pixels.
fn decode(png_bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::Cursor::new(png_bytes));
    let mut reader = decoder.read_info().expect("a PNG header");
    let mut buf = vec![0; reader.output_buffer_size().expect("a buffer size")];
    let info = reader.next_frame(&mut buf).expect("a frame");
    assert_eq!(info.color_type, png::ColorType::Rgb);
    (info.width, info.height, buf)
}

#[test]
fn the_map_shows_obstacles_trajectory_and_robot_where_they_are() {
    let situation = Situation::wedged();
    let ctx = situation.context();
    let view = MapView::new(footprint());
    let (w, h, rgb) = decode(&render_local_map(&ctx, &view).unwrap());
    assert_eq!((w, h), (256, 256));
    let pose = ctx.failure.context.tick.pose;
    let at = |x: f64, y: f64| {
        let px = (128.0 + (x - pose.x) / view.metres_per_px).round() as usize;
        let py = (128.0 - (y - pose.y) / view.metres_per_px).round() as usize;
        let i = 3 * (py * w as usize + px);
        [rgb[i], rgb[i + 1], rgb[i + 2]]
    };
    let rgb_of = |c: plotters::style::RGBColor| [c.0, c.1, c.2];
    for [x, y] in &ctx.failure.context.nearest {
        assert_eq!(at(*x, *y), rgb_of(OBSTACLE), "obstacle at ({x}, {y})");
    }
    // 15 cm behind the reference point, inside the footprint.
    let (c, s) = (pose.theta.cos(), pose.theta.sin());
    assert_eq!(at(pose.x - 0.15 * c, pose.y - 0.15 * s), rgb_of(FOOTPRINT));
    // The trajectory 1.6 m behind (tick 10 of the approach).
    let tick = ctx.failure.context.trajectory[10].pose;
    assert_eq!(at(tick.x, tick.y), rgb_of(TRAJECTORY));
    assert_eq!(
        at(pose.x - 2.5, pose.y + 2.5),
        [255, 255, 255],
        "empty space"
    );
    assert_eq!(at(2.0, 3.5), rgb_of(GRID), "the grid line x = 2 m");
    let small = MapView {
        size_px: 64,
        ..view.clone()
    };
    assert_eq!(decode(&render_local_map(&ctx, &small).unwrap()).0, 64);
    let broken = MapView {
        metres_per_px: 0.0,
        ..view
    };
    assert!(render_local_map(&ctx, &broken).is_err());
}

#[test]
fn a_scan_is_drawn_in_the_robot_frame_heading_right() {
    let view = MapView::new(footprint());
    let points = [[2.0, 1.0], [-1.5, -0.5]];
    let (w, _, rgb) = decode(&render_scan(&points, &view).unwrap());
    let at = |x: f64, y: f64| {
        let px = (128.0 + x / view.metres_per_px).round() as usize;
        let py = (128.0 - y / view.metres_per_px).round() as usize;
        let i = 3 * (py * w as usize + px);
        [rgb[i], rgb[i + 1], rgb[i + 2]]
    };
    let rgb_of = |c: plotters::style::RGBColor| [c.0, c.1, c.2];
    for [x, y] in points {
        assert_eq!(at(x, y), rgb_of(OBSTACLE), "obstacle at ({x}, {y})");
    }
    assert_eq!(
        at(-0.15, 0.0),
        rgb_of(FOOTPRINT),
        "behind the reference point"
    );
    assert_eq!(at(0.6, 0.0), rgb_of(HEADING), "the heading points along +x");
}
