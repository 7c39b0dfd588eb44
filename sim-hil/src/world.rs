//! The simulated 2-D world: walls, doors, boxes, round posts and tagged objects, with the
//! geometric queries the sensors and the collision check need.
//!
//! Everything is in the world frame, metres and radians. The world is stored twice: as the
//! elements it was built from ([`Segment`] walls, [`Door`]s, [`BoxObstacle`]s, [`Post`]s,
//! [`Object`]s) and as a flat cache of the solid segments and circles that block rays. Every operation
//! that changes the world (adding an element, a scripted event) rebuilds the cache; the
//! queries ([`World::ray_cast`], [`World::clearance`], [`World::collides`],
//! [`World::visible_objects`]) only read it and never allocate.
//!
//! What blocks what:
//!
//! | element | lidar rays | collisions | line of sight (detection) |
//! | --- | --- | --- | --- |
//! | wall, door jamb, box edge | yes | yes | yes |
//! | post (circle) | yes | yes | no |
//! | solid object (circle) | yes | yes | no |
//! | non-solid object | no | no | no |
//!
//! Objects never hide each other from detection: a detector reports what is in its field of
//! view unless a wall or box is in the way.

use core::fmt;

use nalgebra::{Rotation2, Vector2};
use serp_core::footprint::{Footprint, MAX_VERTICES};
use serp_core::kinematics::{Pose, wrap_angle};

/// Relative tolerance on a segment's parameter: a ray through a segment's end point (a box
/// corner) counts as a hit.
const PARAM_EPS: f64 = 1e-12;

/// A straight wall from `a` to `b` [m, world frame]; a ray hitting it stops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// First end [m].
    pub a: Vector2<f64>,
    /// Second end [m].
    pub b: Vector2<f64>,
}

/// A door: a frame from `from` to `to` set in a wall line, with an opening `width` [m]
/// centred in the frame. The two stretches of frame beside the opening (the jambs) are solid.
/// `width = 0` is a closed door; `width` = the frame length leaves no jambs.
#[derive(Clone, Debug, PartialEq)]
pub struct Door {
    /// Name used by scripted events (`narrow_door`).
    pub id: String,
    /// One end of the frame [m].
    pub from: Vector2<f64>,
    /// The other end of the frame [m].
    pub to: Vector2<f64>,
    /// Width of the opening [m], `0 ≤ width ≤ |to − from|`.
    pub width: f64,
}

/// A rectangular box obstacle: centre [m], side lengths along its own x and y axes [m], and
/// yaw [rad] (CCW from the world x axis).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxObstacle {
    /// Centre [m].
    pub centre: Vector2<f64>,
    /// Length along the box's x axis and width along its y axis [m]; both positive.
    pub size: Vector2<f64>,
    /// Rotation of the box's x axis from the world x axis [rad].
    pub yaw: f64,
}

/// A round post (a cylinder seen from above): centre [m] and radius [m]. Posts are anonymous
/// obstacles — many of them make a field like the BARN worlds' — and, like solid objects,
/// block rays and collide exactly as circles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Post {
    /// Centre [m].
    pub centre: Vector2<f64>,
    /// Radius [m], positive.
    pub radius: f64,
}

/// A tagged object that detection can report (a ball, a person, a charger).
#[derive(Clone, Debug, PartialEq)]
pub struct Object {
    /// Unique name, used by scripted events (`remove_object`).
    pub id: String,
    /// Class label a detector reports, e.g. `"basketball"`.
    pub tag: String,
    /// Centre [m].
    pub position: Vector2<f64>,
    /// Radius [m], positive.
    pub radius: f64,
    /// Whether the object is an obstacle (a circle for the lidar and the collision check).
    pub solid: bool,
}

/// An object seen by [`World::visible_objects`], with its position relative to the viewer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sighting<'a> {
    /// The object seen.
    pub object: &'a Object,
    /// Distance from the viewing pose to the object's centre [m].
    pub range: f64,
    /// Direction of the centre, CCW from the viewer's heading [rad], in (−π, π].
    pub bearing: f64,
}

/// Why the world refused a change.
#[derive(Clone, Debug, PartialEq)]
pub enum WorldError {
    /// A coordinate, size or angle (`what`) is NaN or infinite.
    NonFinite {
        /// Which quantity, e.g. `"box size"`.
        what: &'static str,
    },
    /// A wall or door frame whose two ends coincide.
    ZeroLength {
        /// `"wall"` or `"door frame"`.
        what: &'static str,
    },
    /// A box side or an object radius (`what`) that is not positive [m].
    NonPositive {
        /// Which quantity.
        what: &'static str,
        /// Its value [m].
        value: f64,
    },
    /// A door opening that is negative or wider than its frame [m].
    DoorWidth {
        /// Requested opening [m].
        width: f64,
        /// Frame length [m].
        frame: f64,
    },
    /// A second door or object with an id already in use.
    DuplicateId {
        /// `"door"` or `"object"`.
        kind: &'static str,
        /// The id.
        id: String,
    },
    /// An empty door id or object id or tag (`what`).
    Empty {
        /// Which string.
        what: &'static str,
    },
    /// No door has this id.
    UnknownDoor(String),
    /// No object has this id.
    UnknownObject(String),
}

impl fmt::Display for WorldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFinite { what } => write!(f, "{what} is not finite"),
            Self::ZeroLength { what } => write!(f, "{what} has zero length"),
            Self::NonPositive { what, value } => write!(f, "{what} {value:?} is not positive"),
            Self::DoorWidth { width, frame } if *width > *frame => {
                write!(f, "width {width:?} exceeds the frame length {frame:?}")
            }
            Self::DoorWidth { width, .. } => write!(f, "width {width:?} is negative"),
            Self::DuplicateId { kind, id } => write!(f, "{kind} id \"{id}\" is already used"),
            Self::Empty { what } => write!(f, "{what} is empty"),
            Self::UnknownDoor(id) => write!(f, "no door \"{id}\""),
            Self::UnknownObject(id) => write!(f, "no object \"{id}\""),
        }
    }
}

impl std::error::Error for WorldError {}

impl Segment {
    /// Segment from `a` to `b` [m].
    pub fn new(a: Vector2<f64>, b: Vector2<f64>) -> Self {
        Segment { a, b }
    }

    /// Length [m].
    pub fn length(&self) -> f64 {
        (self.b - self.a).norm()
    }

    /// Distance [m] along the unit direction `dir` from `origin` to this segment, if the
    /// ray meets it. A ray lying along the segment hits its nearer end (0 if it starts on it).
    pub fn ray_hit(&self, origin: Vector2<f64>, dir: Vector2<f64>) -> Option<f64> {
        let e = self.b - self.a;
        let w = self.a - origin;
        let denom = cross(dir, e);
        if denom.abs() <= 1e-12 * e.norm() {
            return collinear_hit(w, self.b - origin, dir);
        }
        let t = cross(w, e) / denom;
        let s = cross(w, dir) / denom;
        (t >= 0.0 && (-PARAM_EPS..=1.0 + PARAM_EPS).contains(&s)).then_some(t)
    }

    /// Euclidean distance [m] from `p` to the closest point of the segment.
    pub fn distance_to(&self, p: Vector2<f64>) -> f64 {
        let e = self.b - self.a;
        let len2 = e.norm_squared();
        let s = if len2 > 0.0 {
            ((p - self.a).dot(&e) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (self.a + e * s - p).norm()
    }

    /// Whether this segment and `other` share at least one point (touching counts).
    pub fn intersects(&self, other: &Segment) -> bool {
        let (p, q) = (self, other);
        let o1 = orient(p.a, p.b, q.a);
        let o2 = orient(p.a, p.b, q.b);
        let o3 = orient(q.a, q.b, p.a);
        let o4 = orient(q.a, q.b, p.b);
        if o1 * o2 < 0.0 && o3 * o4 < 0.0 {
            return true;
        }
        (o1 == 0.0 && on_segment(p, q.a))
            || (o2 == 0.0 && on_segment(p, q.b))
            || (o3 == 0.0 && on_segment(q, p.a))
            || (o4 == 0.0 && on_segment(q, p.b))
    }
}

impl Door {
    /// Length of the frame [m].
    pub fn frame_length(&self) -> f64 {
        (self.to - self.from).norm()
    }

    /// The solid jambs either side of the opening: none when fully open, one segment
    /// spanning the frame when closed, two otherwise.
    pub fn jambs(&self) -> [Option<Segment>; 2] {
        let frame = self.frame_length();
        if self.width <= 0.0 {
            return [Some(Segment::new(self.from, self.to)), None];
        }
        if self.width >= frame {
            return [None, None];
        }
        let jamb = (self.to - self.from) * (0.5 * (frame - self.width) / frame);
        [
            Some(Segment::new(self.from, self.from + jamb)),
            Some(Segment::new(self.to - jamb, self.to)),
        ]
    }
}

impl BoxObstacle {
    /// The four corners [m], counter-clockwise.
    pub fn corners(&self) -> [Vector2<f64>; 4] {
        let r = Rotation2::new(self.yaw);
        let (hx, hy) = (0.5 * self.size.x, 0.5 * self.size.y);
        [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
            .map(|(x, y)| self.centre + r * Vector2::new(x, y))
    }

    /// The four edges [m], counter-clockwise.
    pub fn edges(&self) -> [Segment; 4] {
        let c = self.corners();
        [0, 1, 2, 3].map(|i| Segment::new(c[i], c[(i + 1) % 4]))
    }
}

/// The simulated world (see the module doc).
#[derive(Clone, Debug, Default)]
pub struct World {
    walls: Vec<Segment>,
    doors: Vec<Door>,
    boxes: Vec<BoxObstacle>,
    posts: Vec<Post>,
    objects: Vec<Object>,
    /// Cache: walls, door jambs and box edges.
    segments: Vec<Segment>,
    /// Cache: the corners of each box, for containment tests.
    box_corners: Vec<[Vector2<f64>; 4]>,
}

impl World {
    /// An empty world.
    pub fn new() -> Self {
        World::default()
    }

    /// Adds a wall; refuses non-finite or zero-length ones.
    pub fn add_wall(&mut self, wall: Segment) -> Result<(), WorldError> {
        check_finite("wall", &[wall.a.x, wall.a.y, wall.b.x, wall.b.y])?;
        if wall.length() == 0.0 {
            return Err(WorldError::ZeroLength { what: "wall" });
        }
        self.walls.push(wall);
        self.rebuild();
        Ok(())
    }

    /// Adds a door; refuses an empty or repeated id, a non-finite or zero-length frame, or
    /// an opening outside `[0, frame length]`.
    pub fn add_door(&mut self, door: Door) -> Result<(), WorldError> {
        if door.id.is_empty() {
            return Err(WorldError::Empty { what: "door id" });
        }
        if self.door(&door.id).is_some() {
            return Err(WorldError::DuplicateId {
                kind: "door",
                id: door.id,
            });
        }
        let (f, t) = (door.from, door.to);
        check_finite("door frame", &[f.x, f.y, t.x, t.y])?;
        if door.frame_length() == 0.0 {
            return Err(WorldError::ZeroLength { what: "door frame" });
        }
        check_door_width(door.width, door.frame_length())?;
        self.doors.push(door);
        self.rebuild();
        Ok(())
    }

    /// Adds a box (scripted spawn or initial layout); refuses non-finite values and sides
    /// that are not positive.
    pub fn spawn_box(&mut self, b: BoxObstacle) -> Result<(), WorldError> {
        check_finite("box", &[b.centre.x, b.centre.y, b.size.x, b.size.y, b.yaw])?;
        for value in [b.size.x, b.size.y] {
            if value <= 0.0 {
                return Err(WorldError::NonPositive {
                    what: "box size",
                    value,
                });
            }
        }
        self.boxes.push(b);
        self.rebuild();
        Ok(())
    }

    /// Adds a post; refuses a non-finite centre or a radius that is not positive.
    pub fn add_post(&mut self, post: Post) -> Result<(), WorldError> {
        check_finite("post", &[post.centre.x, post.centre.y, post.radius])?;
        if post.radius <= 0.0 {
            return Err(WorldError::NonPositive {
                what: "post radius",
                value: post.radius,
            });
        }
        self.posts.push(post);
        Ok(())
    }

    /// Adds an object; refuses an empty or repeated id, an empty tag, a non-finite position
    /// or a radius that is not positive.
    pub fn add_object(&mut self, o: Object) -> Result<(), WorldError> {
        if o.id.is_empty() {
            return Err(WorldError::Empty { what: "object id" });
        }
        if o.tag.is_empty() {
            return Err(WorldError::Empty { what: "object tag" });
        }
        if self.object(&o.id).is_some() {
            return Err(WorldError::DuplicateId {
                kind: "object",
                id: o.id,
            });
        }
        check_finite("object", &[o.position.x, o.position.y, o.radius])?;
        if o.radius <= 0.0 {
            return Err(WorldError::NonPositive {
                what: "object radius",
                value: o.radius,
            });
        }
        self.objects.push(o);
        Ok(())
    }

    /// Sets door `id`'s opening to `width` [m] (0 closes it; the frame length opens it fully).
    pub fn set_door_width(&mut self, id: &str, width: f64) -> Result<(), WorldError> {
        let door = self
            .doors
            .iter_mut()
            .find(|d| d.id == id)
            .ok_or_else(|| WorldError::UnknownDoor(id.to_owned()))?;
        check_door_width(width, door.frame_length())?;
        door.width = width;
        self.rebuild();
        Ok(())
    }

    /// Removes object `id` and returns it.
    pub fn remove_object(&mut self, id: &str) -> Result<Object, WorldError> {
        let i = self
            .objects
            .iter()
            .position(|o| o.id == id)
            .ok_or_else(|| WorldError::UnknownObject(id.to_owned()))?;
        Ok(self.objects.remove(i))
    }

    /// The walls, in the order added.
    pub fn walls(&self) -> &[Segment] {
        &self.walls
    }

    /// The doors, in the order added.
    pub fn doors(&self) -> &[Door] {
        &self.doors
    }

    /// Door `id`, if any.
    pub fn door(&self, id: &str) -> Option<&Door> {
        self.doors.iter().find(|d| d.id == id)
    }

    /// The boxes, in the order added.
    pub fn boxes(&self) -> &[BoxObstacle] {
        &self.boxes
    }

    /// The posts, in the order added.
    pub fn posts(&self) -> &[Post] {
        &self.posts
    }

    /// The objects, in the order added.
    pub fn objects(&self) -> &[Object] {
        &self.objects
    }

    /// Object `id`, if any.
    pub fn object(&self, id: &str) -> Option<&Object> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// Every solid segment: walls, door jambs and box edges.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Distance [m] from `origin` along `dir` (any non-zero length) to the nearest solid
    /// segment, post or solid object, if one is hit within `max_range` [m]. A ray starting
    /// inside a post or a solid object hits at 0.
    pub fn ray_cast(&self, origin: Vector2<f64>, dir: Vector2<f64>, max_range: f64) -> Option<f64> {
        let norm = dir.norm();
        if !(norm > 0.0 && norm.is_finite()) {
            return None;
        }
        let d = dir / norm;
        let segments = self.segments.iter().filter_map(|s| s.ray_hit(origin, d));
        let circles = self
            .circles()
            .filter_map(|(c, r)| ray_circle(origin, d, c, r));
        segments
            .chain(circles)
            .filter(|&t| t <= max_range)
            .min_by(f64::total_cmp)
    }

    /// Distance [m] from `p` to the nearest solid segment, post or solid object; 0 inside a
    /// box, a post or a solid object, infinite in an empty world.
    pub fn clearance(&self, p: Vector2<f64>) -> f64 {
        if self.box_corners.iter().any(|c| point_in_polygon(p, c)) {
            return 0.0;
        }
        let segments = self.segments.iter().map(|s| s.distance_to(p));
        let circles = self.circles().map(|(c, r)| ((p - c).norm() - r).max(0.0));
        segments.chain(circles).fold(f64::INFINITY, f64::min)
    }

    /// Whether the closed polygon with world-frame `vertices` [m] (any simple polygon, in
    /// either order) touches or overlaps a solid segment, box, post or solid object (a
    /// circle collides when its centre is inside the polygon or an edge comes within its
    /// radius). Fewer than 3 vertices never collide.
    pub fn collides(&self, vertices: &[Vector2<f64>]) -> bool {
        if vertices.len() < 3 {
            return false;
        }
        let hits_segment = self.segments.iter().any(|s| {
            polygon_edges(vertices).any(|e| e.intersects(s)) || point_in_polygon(s.a, vertices)
        });
        let inside_box = self
            .box_corners
            .iter()
            .any(|c| point_in_polygon(vertices[0], c));
        let hits_circle = self.circles().any(|(c, r)| {
            point_in_polygon(c, vertices) || polygon_edges(vertices).any(|e| e.distance_to(c) <= r)
        });
        hits_segment || inside_box || hits_circle
    }

    /// Whether the robot `footprint` placed at `pose` collides (see [`World::collides`]).
    pub fn collides_footprint(&self, footprint: &Footprint, pose: Pose) -> bool {
        let mut corners = [Vector2::zeros(); MAX_VERTICES];
        let n = footprint.world_vertices(pose, &mut corners);
        self.collides(&corners[..n])
    }

    /// Whether the straight line from `from` to `to` [m] misses every wall, door jamb and box
    /// edge (objects do not block it).
    pub fn line_of_sight(&self, from: Vector2<f64>, to: Vector2<f64>) -> bool {
        let sight = Segment::new(from, to);
        !self.segments.iter().any(|s| s.intersects(&sight))
    }

    /// The objects whose centres are within `range` [m] of `pose`, within `fov` [rad] (the
    /// full angle, centred on the heading) and in line of sight, in the order added.
    pub fn visible_objects(
        &self,
        pose: Pose,
        range: f64,
        fov: f64,
    ) -> impl Iterator<Item = Sighting<'_>> + '_ {
        let eye = Vector2::new(pose.x, pose.y);
        self.objects.iter().filter_map(move |object| {
            let rel = object.position - eye;
            let bearing = wrap_angle(rel.y.atan2(rel.x) - pose.theta);
            let sighting = Sighting {
                object,
                range: rel.norm(),
                bearing,
            };
            let in_view = sighting.range <= range && bearing.abs() <= 0.5 * fov;
            (in_view && self.line_of_sight(eye, object.position)).then_some(sighting)
        })
    }

    /// Every circle that blocks rays and collides: posts and solid objects (centre [m],
    /// radius [m]).
    fn circles(&self) -> impl Iterator<Item = (Vector2<f64>, f64)> + '_ {
        let posts = self.posts.iter().map(|p| (p.centre, p.radius));
        let objects = self.objects.iter().filter(|o| o.solid);
        posts.chain(objects.map(|o| (o.position, o.radius)))
    }

    /// Refills the segment and corner caches from the elements.
    fn rebuild(&mut self) {
        self.segments.clear();
        self.segments.extend_from_slice(&self.walls);
        let jambs = self.doors.iter().flat_map(|d| d.jambs()).flatten();
        self.segments.extend(jambs);
        self.segments
            .extend(self.boxes.iter().flat_map(|b| b.edges()));
        self.box_corners.clear();
        self.box_corners
            .extend(self.boxes.iter().map(|b| b.corners()));
    }
}

/// Refuses a door opening outside `[0, frame]`.
fn check_door_width(width: f64, frame: f64) -> Result<(), WorldError> {
    if !width.is_finite() {
        return Err(WorldError::NonFinite { what: "door width" });
    }
    if width < 0.0 || width > frame {
        return Err(WorldError::DoorWidth { width, frame });
    }
    Ok(())
}

fn check_finite(what: &'static str, values: &[f64]) -> Result<(), WorldError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(WorldError::NonFinite { what })
    }
}

/// z component of the 2-D cross product.
fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Twice the signed area of triangle (a, b, c): > 0 when c is left of a→b.
fn orient(a: Vector2<f64>, b: Vector2<f64>, c: Vector2<f64>) -> f64 {
    cross(b - a, c - a)
}

/// For `p` collinear with segment `s`: whether it lies within the segment's bounding box.
fn on_segment(s: &Segment, p: Vector2<f64>) -> bool {
    p.x >= s.a.x.min(s.b.x)
        && p.x <= s.a.x.max(s.b.x)
        && p.y >= s.a.y.min(s.b.y)
        && p.y <= s.a.y.max(s.b.y)
}

/// Ray along a segment it is parallel to; `wa`, `wb` are the ends relative to the origin.
fn collinear_hit(wa: Vector2<f64>, wb: Vector2<f64>, dir: Vector2<f64>) -> Option<f64> {
    if cross(wa, dir).abs() > 1e-12 * (1.0 + wa.norm()) {
        return None;
    }
    let (ta, tb) = (wa.dot(&dir), wb.dot(&dir));
    if ta * tb <= 0.0 {
        Some(0.0)
    } else if ta > 0.0 {
        Some(ta.min(tb))
    } else {
        None
    }
}

/// First distance along the unit `dir` from `origin` to the circle (centre `c`, radius `r`);
/// 0 if the origin is inside.
fn ray_circle(origin: Vector2<f64>, dir: Vector2<f64>, c: Vector2<f64>, r: f64) -> Option<f64> {
    let w = origin - c;
    let b = dir.dot(&w);
    let k = w.norm_squared() - r * r;
    if k <= 0.0 {
        return Some(0.0);
    }
    let disc = b * b - k;
    if disc < 0.0 || b > 0.0 {
        return None;
    }
    // Both roots are positive; the smaller one, written to avoid cancellation: k / (−b + √disc).
    Some(k / (-b + disc.sqrt()))
}

/// The closed polygon's edges.
fn polygon_edges(v: &[Vector2<f64>]) -> impl Iterator<Item = Segment> + '_ {
    (0..v.len()).map(move |i| Segment::new(v[i], v[(i + 1) % v.len()]))
}

/// Even-odd crossing test (any simple polygon, either orientation).
fn point_in_polygon(p: Vector2<f64>, v: &[Vector2<f64>]) -> bool {
    let mut inside = false;
    for e in polygon_edges(v) {
        if (e.a.y > p.y) != (e.b.y > p.y) {
            let x = e.a.x + (p.y - e.a.y) * (e.b.x - e.a.x) / (e.b.y - e.a.y);
            if p.x < x {
                inside = !inside;
            }
        }
    }
    inside
}
