//! Deterministic scene captions from a lidar scan, for when no VLM describes the scene.
//!
//! The caption is what the parameter memory embeds, so it says what matters to the MPC's
//! parameters — how much room there is and how fast the robot goes — in a fixed template
//! with rounded numbers: similar scenes give identical or near-identical captions, e.g.
//! `corridor 2.4 m wide; narrowest gap ahead 1.2 m at 3.1 m; clutter 0.8 points/m² within
//! 4 m; nearest obstacle 0.6 m left; speed 0.9 m/s`. Words relative to the footprint
//! ("narrow corridor", "tight gap", "blocked ahead") and to the speed ("slow", "fast") say
//! the same in the form embedders read best.

use std::f64::consts::PI;
use std::fmt;

/// A corridor narrower than this many footprint widths is called "narrow": the words
/// matter to embedders, which read numbers poorly (MiniLM scores captions that differ only
/// in their numbers ≈ 0.98 alike).
const NARROW: f64 = 2.5;
/// A corridor wider than this many footprint widths is called "wide".
const WIDE: f64 = 5.0;
/// A gap leaving less than this fraction of the footprint width spare is called "tight".
const TIGHT: f64 = 0.5;
/// Below this speed [m/s] the caption says "slow".
const SLOW: f64 = 0.5;
/// Above this speed [m/s] the caption says "fast".
const FAST: f64 = 1.2;

/// Shortest forward bin used, whatever [`SceneDescriber::bin_length`] says [m].
const MIN_BIN: f64 = 0.01;
/// Most forward bins used, whatever the range and bin length say.
const MAX_BINS: f64 = 10_000.0;

/// Settings of the scene measurements. All lengths in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneDescriber {
    /// Radius within which points are considered at all [m].
    pub range: f64,
    /// Points with |x| within this of the robot measure the corridor width [m].
    pub corridor_window: f64,
    /// Lateral half-width of the band ahead searched for gaps [m], where no wall beside the
    /// robot narrows it; a passage that wide on both sides reads as open.
    pub lateral_half_span: f64,
    /// Length of the forward bins in which gaps are measured [m].
    pub bin_length: f64,
    /// Rounding step of lengths in the caption [m].
    pub length_step: f64,
    /// Rounding step of the speed in the caption [m/s].
    pub speed_step: f64,
    /// Rounding step of the clutter density in the caption [points/m²].
    pub clutter_step: f64,
}

impl Default for SceneDescriber {
    fn default() -> Self {
        SceneDescriber {
            range: 4.0,
            corridor_window: 0.5,
            lateral_half_span: 2.5,
            bin_length: 0.5,
            length_step: 0.1,
            speed_step: 0.1,
            clutter_step: 0.1,
        }
    }
}

/// The measured scene, rounded as the caption shows it. Lengths [m].
#[derive(Clone, Debug, PartialEq)]
pub struct SceneSummary {
    /// Free lateral distance to the nearest point on the left (y > 0) and on the right
    /// beside the robot (|x| ≤ corridor window); `None`: nothing on that side in range.
    pub side_clearance: (Option<f64>, Option<f64>),
    /// The narrowest passage ahead: (width, distance ahead) of the bin whose widest free
    /// lateral interval is smallest; `None`: nothing ahead in the band.
    pub narrowest_gap: Option<(f64, f64)>,
    /// The robot's footprint width, to tell a gap it fits through from a blocked one.
    pub footprint_width: f64,
    /// Points per m² within [`SceneDescriber::range`].
    pub clutter: f64,
    /// Distance and direction (`"ahead"`, `"ahead-left"`, `"left"`, …) of the nearest point.
    pub nearest: Option<(f64, &'static str)>,
    /// Forward speed [m/s]; `None` if not finite.
    pub speed: Option<f64>,
    /// Range the clutter and nearest obstacle were measured in.
    pub range: f64,
}

impl SceneDescriber {
    /// Measures the scene from `points` — obstacle points in the robot frame (x forward,
    /// y left) [m], e.g. one lidar scan; non-finite points are ignored — the robot's
    /// `footprint_width` [m] and its `speed` [m/s].
    pub fn summarise(&self, points: &[[f64; 2]], footprint_width: f64, speed: f64) -> SceneSummary {
        let near: Vec<[f64; 2]> = points
            .iter()
            .copied()
            .filter(|p| p[0].is_finite() && p[1].is_finite() && p[0].hypot(p[1]) <= self.range)
            .collect();
        let length = |v: f64| round_to(v, self.length_step);

        let beside = near.iter().filter(|p| p[0].abs() <= self.corridor_window);
        let left = beside
            .clone()
            .filter(|p| p[1] >= 0.0)
            .map(|p| p[1])
            .reduce(f64::min);
        let right = beside
            .filter(|p| p[1] < 0.0)
            .map(|p| -p[1])
            .reduce(f64::min);

        let nearest = near
            .iter()
            .map(|p| (p[0].hypot(p[1]), p[1].atan2(p[0])))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(d, bearing)| (length(d), direction(bearing)));

        SceneSummary {
            side_clearance: (left.map(length), right.map(length)),
            narrowest_gap: self
                .narrowest_gap(&near, left, right)
                .map(|(w, d)| (length(w), length(d))),
            footprint_width: length(footprint_width.max(0.0)),
            clutter: round_to(
                near.len() as f64 / (PI * self.range * self.range),
                self.clutter_step,
            ),
            nearest,
            speed: speed.is_finite().then(|| round_to(speed, self.speed_step)),
            range: self.range,
        }
    }

    /// The caption of [`SceneDescriber::summarise`]'s result.
    pub fn describe(&self, points: &[[f64; 2]], footprint_width: f64, speed: f64) -> String {
        self.summarise(points, footprint_width, speed).to_string()
    }

    /// (width, distance) of the narrowest passage ahead: in each forward bin of points
    /// ahead within the lateral band, the widest free interval across (band edges count as
    /// walls) and the distance of the points bounding it; the bin where that interval is
    /// smallest. Walls beside the robot (`left`, `right` clearances) narrow the band: the
    /// lidar sees nothing behind them, which must not read as room.
    fn narrowest_gap(
        &self,
        near: &[[f64; 2]],
        left: Option<f64>,
        right: Option<f64>,
    ) -> Option<(f64, f64)> {
        let half = self.lateral_half_span;
        let (lo, hi) = (
            -right.unwrap_or(half).min(half),
            left.unwrap_or(half).min(half),
        );
        // Guard settings from config: no zero-length bins, no absurd bin counts.
        let bin_length = self.bin_length.max(MIN_BIN);
        let bins = (self.range / bin_length).ceil().clamp(1.0, MAX_BINS) as usize;
        let mut binned: Vec<Vec<[f64; 2]>> = vec![Vec::new(); bins];
        for p in near
            .iter()
            .filter(|p| p[0] > 0.0 && (lo..=hi).contains(&p[1]))
        {
            binned[((p[0] / bin_length) as usize).min(bins - 1)].push(*p);
        }
        binned
            .iter_mut()
            .filter(|bin| !bin.is_empty())
            .filter_map(|bin| {
                bin.sort_by(|a, b| a[1].total_cmp(&b[1]));
                // Band edges as points without a distance (x = ∞).
                let edges = std::iter::once([f64::INFINITY, lo])
                    .chain(bin.iter().copied())
                    .chain([[f64::INFINITY, hi]]);
                edges
                    .clone()
                    .zip(edges.skip(1))
                    .map(|(a, b)| (b[1] - a[1], a[0].min(b[0])))
                    .max_by(|a, b| a.0.total_cmp(&b.0))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
    }
}

impl fmt::Display for SceneSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.side_clearance {
            (Some(l), Some(r)) => {
                let width = l + r;
                let kind = if width < NARROW * self.footprint_width {
                    "narrow corridor"
                } else if width > WIDE * self.footprint_width {
                    "wide corridor"
                } else {
                    "corridor"
                };
                write!(f, "{kind} {} m wide", num(width))?
            }
            (Some(l), None) => write!(f, "wall {} m left, open right", num(l))?,
            (None, Some(r)) => write!(f, "wall {} m right, open left", num(r))?,
            (None, None) => write!(f, "open on both sides")?,
        }
        match self.narrowest_gap {
            Some((w, d)) if w < self.footprint_width => write!(
                f,
                "; blocked ahead at {} m (widest gap {} m, robot {} m wide)",
                num(d),
                num(w),
                num(self.footprint_width)
            )?,
            Some((w, d)) => {
                let tight = w - self.footprint_width < TIGHT * self.footprint_width;
                let kind = if tight { "tight" } else { "narrowest" };
                write!(f, "; {kind} gap ahead {} m at {} m", num(w), num(d))?
            }
            None => write!(f, "; clear ahead")?,
        }
        let range = num(self.range);
        write!(
            f,
            "; clutter {} points/m² within {range} m",
            num(self.clutter)
        )?;
        match self.nearest {
            Some((d, dir)) => write!(f, "; nearest obstacle {} m {dir}", num(d))?,
            None => write!(f, "; no obstacle within {range} m")?,
        }
        match self.speed {
            Some(v) if v.abs() < SLOW => write!(f, "; slow speed {} m/s", num(v)),
            Some(v) if v.abs() > FAST => write!(f, "; fast speed {} m/s", num(v)),
            Some(v) => write!(f, "; speed {} m/s", num(v)),
            None => write!(f, "; speed unknown"),
        }
    }
}

/// `v` rounded to a multiple of `step` (unrounded if `step` is not positive). Steps of
/// 1/n divide by n, so 0.1 steps give the doubles nearest to one-decimal values (1.4, not
/// 1.4000000000000001).
fn round_to(v: f64, step: f64) -> f64 {
    if step <= 0.0 {
        return v;
    }
    let per_unit = (1.0 / step).round();
    if per_unit >= 1.0 && (per_unit * step - 1.0).abs() < 1e-9 {
        (v * per_unit).round() / per_unit
    } else {
        (v / step).round() * step
    }
}

/// A rounded value as the caption prints it: at most 2 decimals, no trailing zeros, no "-0".
fn num(v: f64) -> String {
    let s = format!("{:.2}", v + 0.0);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// The compass word for a bearing [rad] in the robot frame (0 ahead, +π/2 left).
fn direction(bearing: f64) -> &'static str {
    const WORDS: [&str; 8] = [
        "ahead",
        "ahead-left",
        "left",
        "behind-left",
        "behind",
        "behind-right",
        "right",
        "ahead-right",
    ];
    let sector = (bearing / (PI / 4.0)).round().rem_euclid(8.0) as usize;
    WORDS[sector % 8]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points every 5 cm along a segment.
    fn line(from: [f64; 2], to: [f64; 2]) -> Vec<[f64; 2]> {
        let n = ((to[0] - from[0]).hypot(to[1] - from[1]) / 0.05).round() as usize;
        (0..=n)
            .map(|i| {
                let t = i as f64 / n.max(1) as f64;
                [
                    from[0] + t * (to[0] - from[0]),
                    from[1] + t * (to[1] - from[1]),
                ]
            })
            .collect()
    }

    /// Walls at y = +left and y = −right from x = −3 to x = 6.
    fn corridor(left: f64, right: f64) -> Vec<[f64; 2]> {
        let mut pts = line([-3.0, left], [6.0, left]);
        pts.extend(line([-3.0, -right], [6.0, -right]));
        pts
    }

    #[test]
    fn a_corridor_of_known_width() {
        let s = SceneDescriber::default().summarise(&corridor(1.0, 1.4), 0.6, 0.93);
        assert_eq!(s.side_clearance, (Some(1.0), Some(1.4)));
        let (w, d) = s.narrowest_gap.unwrap();
        assert_eq!((w, d), (2.4, 0.1), "the walls start beside the robot");
        assert_eq!(s.nearest.map(|n| n.1), Some("left"));
        let caption = s.to_string();
        assert!(
            caption.starts_with("corridor 2.4 m wide; narrowest gap ahead 2.4 m at 0"),
            "{caption}"
        );
        assert!(
            caption.contains("; nearest obstacle 1 m left;"),
            "{caption}"
        );
        assert!(caption.ends_with("; speed 0.9 m/s"), "{caption}");
    }

    #[test]
    fn a_door_gap_of_known_width_and_distance() {
        // Corridor 3 m wide, a wall across at x = 3.1 with a 1.2 m door at y ∈ [−0.4, 0.8].
        let mut pts = corridor(1.5, 1.5);
        pts.extend(line([3.1, 0.8], [3.1, 1.5]));
        pts.extend(line([3.1, -1.5], [3.1, -0.4]));
        let d = SceneDescriber::default();
        let caption = d.describe(&pts, 0.6, 0.5);
        assert!(
            caption.starts_with("corridor 3 m wide; narrowest gap ahead 1.2 m at 3.1 m;"),
            "{caption}"
        );
        // Too narrow for a 1.5 m wide robot.
        let blocked = d.describe(&pts, 1.5, 0.5);
        assert!(
            blocked.contains("; blocked ahead at 3.1 m (widest gap 1.2 m, robot 1.5 m wide);"),
            "{blocked}"
        );
    }

    #[test]
    fn open_space_and_bad_points() {
        let d = SceneDescriber::default();
        let caption = d.describe(&[[f64::NAN, 1.0], [9.0, 0.0]], 0.6, f64::INFINITY);
        assert_eq!(
            caption,
            "open on both sides; clear ahead; clutter 0 points/m² within 4 m; no obstacle within 4 m; speed unknown"
        );
        let one = d.summarise(&[[-0.3, -0.3]], 0.6, -0.2);
        assert_eq!(one.side_clearance, (None, Some(0.3)));
        assert_eq!(one.nearest, Some((0.4, "behind-right")));
        assert_eq!(one.speed, Some(-0.2));
    }

    #[test]
    fn similar_scenes_give_the_same_caption() {
        let d = SceneDescriber::default();
        // Walls within range, so no point crosses the clutter radius.
        let mut walls = line([-2.0, 1.0], [3.0, 1.0]);
        walls.extend(line([-2.0, -1.4], [3.0, -1.4]));
        let jitter: Vec<[f64; 2]> = walls
            .iter()
            .enumerate()
            .map(|(i, p)| [p[0], p[1] + if i % 2 == 0 { 0.01 } else { -0.01 }])
            .collect();
        // Same point count, walls moved by ±1 cm: identical caption.
        assert_eq!(
            d.describe(&jitter, 0.6, 0.91),
            d.describe(&walls, 0.6, 0.88)
        );
    }

    #[test]
    fn words_say_narrow_wide_tight_slow_and_fast() {
        let d = SceneDescriber::default();
        let mut pts = corridor(0.6, 0.6);
        pts.extend(line([2.0, 0.4], [2.0, 0.6]));
        pts.extend(line([2.0, -0.6], [2.0, -0.4]));
        let caption = d.describe(&pts, 0.6, 0.3);
        assert!(
            caption.starts_with("narrow corridor 1.2 m wide; tight gap ahead 0.8 m at 2 m;"),
            "{caption}"
        );
        assert!(caption.ends_with("; slow speed 0.3 m/s"), "{caption}");
        let wide = d.describe(&corridor(1.6, 1.6), 0.6, 1.5);
        assert!(
            wide.starts_with("wide corridor 3.2 m wide;") && wide.ends_with("; fast speed 1.5 m/s"),
            "{wide}"
        );
    }

    #[test]
    fn bad_settings_do_not_panic() {
        let d = SceneDescriber {
            bin_length: 0.0,
            range: 1e12,
            ..SceneDescriber::default()
        };
        let caption = d.describe(&corridor(1.0, 1.0), 0.6, 0.5);
        assert!(caption.starts_with("corridor 2 m wide;"), "{caption}");
    }

    #[test]
    fn numbers_print_short() {
        assert_eq!(num(2.4000000001), "2.4");
        assert_eq!(num(3.0), "3");
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(0.25), "0.25");
        assert_eq!(direction(0.1), "ahead");
        assert_eq!(direction(-PI), "behind");
        assert_eq!(direction(-PI / 2.0), "right");
    }
}
