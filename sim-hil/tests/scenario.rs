//! Scenario files: the samples parse and play out, errors name the file, line and field,
//! and the event queue fires each event once, in time order. Vehicle files: the `[vehicle]`
//! table among others.

use std::path::PathBuf;

use nalgebra::Vector2;
use serp_core::kinematics::{Kinematics, Pose};
use serp_sim::lidar::Lidar;
use serp_sim::scenario::{Event, EventQueue, Scenario, ScenarioError, TimedEvent, load_vehicle};
use serp_sim::vehicle::VehicleProfile;
use serp_sim::world::{BoxObstacle, Object, World, WorldError};

fn sample(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name);
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

const ROBOT: &str = "name = \"t\"\n[robot]\nprofile = \"hunter2\"\nstart = [0.0, 0.0, 0.0]\n";

/// The error for `ROBOT` followed by `rest` (so `rest` starts on line 5).
fn error(rest: &str) -> ScenarioError {
    match Scenario::from_toml(&format!("{ROBOT}{rest}"), "t.toml") {
        Ok(_) => panic!("accepted:\n{rest}"),
        Err(e) => e,
    }
}

#[test]
fn the_corridor_sample_parses() {
    let s = sample("corridor.toml");
    assert_eq!(s.name, "corridor");
    assert_eq!(s.profile, VehicleProfile::hunter2());
    assert_eq!(s.start, Pose::new(1.0, 0.0, 0.0));
    assert_eq!(
        (s.lidar.rays, s.lidar.noise, s.lidar.mount_x),
        (360, 0.01, 0.3)
    );
    assert!(s.lidar.is_full_circle());
    assert_eq!(s.world.walls().len(), 4);
    assert_eq!(s.world.door("fire_door").map(|d| d.width), Some(1.2));
    assert_eq!(s.world.boxes().len(), 1);
    assert!(
        !s.world.objects()[0].solid,
        "the exit sign is not an obstacle"
    );
    assert!(matches!(
        s.events[..],
        [TimedEvent {
            at: 4.0,
            event: Event::SpawnBox(_)
        }]
    ));
    Lidar::new(s.lidar).unwrap();
}

#[test]
fn the_two_rooms_sample_parses() {
    let s = sample("two_rooms.toml");
    assert_eq!(s.name, "two rooms");
    assert_eq!(s.world.walls().len(), 6);
    assert_eq!(s.world.door("kitchen").map(|d| d.width), Some(1.2));
    let ball = s.world.object("ball1").unwrap();
    assert_eq!((ball.tag.as_str(), ball.solid), ("basketball", true));
    let times: Vec<f64> = s.events.iter().map(|e| e.at).collect();
    assert_eq!(times, [8.0, 9.0]);
}

#[test]
fn corridor_box_spawn_blocks_the_lidar() {
    let s = sample("corridor.toml");
    let (mut world, mut queue) = (s.world.clone(), s.event_queue());
    // Along y = −0.5 the first box (y > 0.1) is out of the way and the door is open, so the
    // ray reaches the end wall; the spawned box (x ∈ [8.75, 9.25], |y + 0.6| < 0.25) is not.
    let ray = |w: &World| w.ray_cast(Vector2::new(1.0, -0.5), Vector2::new(1.0, 0.0), 30.0);
    assert_eq!(ray(&world), Some(19.0));
    assert!(queue.apply_due(3.9, &mut world).is_empty());
    assert_eq!(queue.apply_due(4.0, &mut world).len(), 1);
    assert!((ray(&world).unwrap() - 7.75).abs() < 1e-12);
}

#[test]
fn two_rooms_events_narrow_the_door_and_remove_the_ball() {
    let s = sample("two_rooms.toml");
    let (mut world, mut queue) = (s.world.clone(), s.event_queue());
    // Through the door 0.4 m off its centre line, towards the far wall at x = 10.
    let ray = |w: &World| w.ray_cast(Vector2::new(1.0, 0.4), Vector2::new(1.0, 0.0), 20.0);
    let sees_ball = |w: &World| w.visible_objects(s.start, 10.0, 1.0).count();
    assert_eq!(ray(&world), Some(9.0));
    assert_eq!(sees_ball(&world), 1);
    let mut log = Vec::new();
    for step in 0..=100 {
        let now = 0.1 * step as f64;
        log.extend(
            queue
                .apply_due(now, &mut world)
                .iter()
                .map(|a| (now, a.to_string())),
        );
    }
    let lines: Vec<&str> = log.iter().map(|(_, l)| l.as_str()).collect();
    assert_eq!(
        lines,
        [
            "t = 8.000 s: set door \"kitchen\" to 0.50 m",
            "t = 9.000 s: remove object \"ball1\""
        ]
    );
    assert!((log[0].0 - 8.0).abs() < 1e-9 && (log[1].0 - 9.0).abs() < 1e-9);
    assert_eq!(ray(&world), Some(4.0), "the narrowed door's jamb");
    assert_eq!(sees_ball(&world), 0);
    assert!(world.object("ball1").is_none());
    assert!(queue.applied().iter().all(|a| a.outcome.is_ok()));
    assert_eq!(queue.remaining(), 0);
}

fn spawn(x: f64) -> Event {
    Event::SpawnBox(BoxObstacle {
        centre: Vector2::new(x, 0.0),
        size: Vector2::new(0.5, 0.5),
        yaw: 0.0,
    })
}

#[test]
fn the_event_queue_applies_each_event_once_in_time_order() {
    let mut world = World::new();
    world
        .add_object(Object {
            id: "a".into(),
            tag: "cone".into(),
            position: Vector2::new(0.0, 5.0),
            radius: 0.1,
            solid: true,
        })
        .unwrap();
    let events = vec![
        TimedEvent {
            at: 2.0,
            event: spawn(2.0),
        },
        TimedEvent {
            at: 1.0,
            event: spawn(1.0),
        },
        TimedEvent {
            at: 2.0,
            event: Event::RemoveObject("a".into()),
        },
        TimedEvent {
            at: 2.0,
            event: Event::RemoveObject("a".into()),
        },
        TimedEvent {
            at: 3.0,
            event: spawn(3.0),
        },
    ];
    let mut queue = EventQueue::new(events.clone());
    assert_eq!(queue.next_time(), Some(1.0));
    assert!(queue.apply_due(0.5, &mut world).is_empty());
    let first: Vec<Event> = queue
        .apply_due(1.5, &mut world)
        .iter()
        .map(|a| a.event.event.clone())
        .collect();
    assert_eq!(first, [spawn(1.0)]);
    assert!(
        queue.apply_due(1.5, &mut world).is_empty(),
        "not applied twice"
    );
    let due = queue.apply_due(2.5, &mut world);
    let fired: Vec<&TimedEvent> = due.iter().map(|a| &a.event).collect();
    assert_eq!(
        fired,
        [&events[0], &events[2], &events[3]],
        "ties in the given order"
    );
    assert_eq!(due[1].outcome, Ok(()));
    assert_eq!(due[2].outcome, Err(WorldError::UnknownObject("a".into())));
    assert!(
        due[2].to_string().ends_with("failed: no object \"a\""),
        "{}",
        due[2]
    );
    assert_eq!((queue.remaining(), queue.next_time()), (1, Some(3.0)));
    assert!(queue.apply_due(f64::NAN, &mut world).is_empty());
    assert_eq!(queue.apply_due(100.0, &mut world).len(), 1);
    assert_eq!(queue.applied().len(), 5);
    assert_eq!(world.boxes().len(), 3);
    assert!(queue.apply_due(200.0, &mut world).is_empty());
}

#[test]
fn a_semantic_error_names_the_file_line_and_element() {
    let door = "[[door]]\nid = \"kitchen\"\nfrom = [5.0, -1.0]\nto = [5.0, 1.0]\nwidth = 3.0\n";
    assert_eq!(
        error(door).to_string(),
        "t.toml: line 9: door \"kitchen\": width 3.0 exceeds the frame length 2.0"
    );
    let twice = "[[object]]\nid = \"a\"\ntag = \"t\"\nat = [1.0, 1.0]\nradius = 0.1\n";
    let e = error(&format!("{twice}{twice}"));
    assert_eq!((e.line, e.field.as_str()), (Some(11), "object \"a\""));
    let e = error(
        "[[wall]]\nfrom = [0.0, 0.0]\nto = [5.0, 0.0]\n[[wall]]\nfrom = [1.0, 1.0]\nto = [1.0, 1.0]\n",
    );
    assert_eq!((e.line, e.field.as_str()), (Some(8), "wall[1]"));
    assert_eq!(e.message, "wall has zero length");
    let e = error("[[box]]\ncentre = [1.0, 1.0]\nsize = [0.0, 1.0]\n");
    assert_eq!(
        e.to_string(),
        "t.toml: line 5: box[0]: box size 0.0 is not positive"
    );
    let e = error("[lidar]\nrays = 360\nfov = 7.0\n");
    assert_eq!(
        e.to_string(),
        "t.toml: line 7: lidar.fov: 7 must be in (0, 2π]"
    );
    let e = error("[lidar]\nrange_max = 0.01\n");
    assert_eq!((e.line, e.field.as_str()), (Some(6), "lidar.range_max"));
}

#[test]
fn syntax_and_type_errors_name_the_line_and_field() {
    let e = error("[lidar]\nrays = \"many\"\n");
    assert_eq!(
        e.to_string(),
        "t.toml: line 6: lidar.rays: invalid type: string \"many\", expected usize"
    );
    let e = error("[[door]]\nid = \"d\"\nfrom = [0.0, 0.0]\nto = [1.0, 0.0]\nwidht = 1.0\n");
    assert_eq!((e.line, e.field.as_str()), (Some(9), "door[0].widht"));
    assert!(e.message.starts_with("unknown field `widht`"), "{e}");
    let e = error("[[wall]]\nfrom = [0.0, 0.0, 1.0]\nto = [1.0, 0.0]\n");
    assert_eq!(
        e.to_string(),
        "t.toml: line 6: wall[0].from: invalid length 3, expected [x, y]"
    );
    let e = error("[[event]]\nat = 1.0\nspawn_box = { centre = [1.0, 1.0], size = [1.0] }\n");
    assert_eq!(
        (e.line, e.field.as_str()),
        (Some(7), "event[0].spawn_box.size")
    );
    let e = error("[[door]]\nid = \"d\"\nfrom = [0.0, 0.0]\nto = [1.0, 0.0]\n");
    assert_eq!(
        (e.line, e.field.as_str(), e.message.as_str()),
        (Some(5), "door[0]", "missing field `width`")
    );
    let e = error("\n\ncolour = \"red\"\n");
    assert_eq!(
        (e.line, e.field.as_str()),
        (Some(7), "robot.colour"),
        "inside [robot]"
    );
    let e = error("[lidar]\nbeams = 3\n");
    assert_eq!((e.line, e.field.as_str()), (Some(6), "lidar.beams"));
    let e = error("[lidar]\nrays = = 3\n");
    assert_eq!((e.line, e.field.as_str()), (Some(6), ""));
    let e = Scenario::from_toml(
        "[robot]\nprofile = \"hunter2\"\nstart = [0.0, 0.0, 0.0]\n",
        "n.toml",
    )
    .unwrap_err();
    assert_eq!(e.to_string(), "n.toml: line 1: missing field `name`");
    let e = Scenario::load("/nonexistent/x.toml").unwrap_err();
    assert_eq!((e.file.as_str(), e.line), ("/nonexistent/x.toml", None));
}

#[test]
fn event_errors_name_the_event() {
    let e = error("[[event]]\nat = 1.0\n");
    assert_eq!(
        e.to_string(),
        "t.toml: line 5: event[0]: needs exactly one of spawn_box, narrow_door, remove_object"
    );
    let e = error("[[event]]\nat = -1.0\nremove_object = \"x\"\n");
    assert!(e.message.contains("≥ 0"), "{e}");
    // Fired in time order, so the later-listed removal at t = 1 comes first and the second
    // (listed first, at t = 2) finds nothing.
    let object = "[[object]]\nid = \"ball\"\ntag = \"ball\"\nat = [1.0, 1.0]\nradius = 0.1\n";
    let events = "[[event]]\nat = 2.0\nremove_object = \"ball\"\n[[event]]\nat = 1.0\nremove_object = \"ball\"\n";
    let e = error(&format!("{object}{events}"));
    assert_eq!(
        e.to_string(),
        "t.toml: line 10: event[0] (remove object \"ball\"): no object \"ball\""
    );
    let e = error("[[event]]\nat = 1.0\nnarrow_door = { id = \"nope\", width = 0.5 }\n");
    assert_eq!(e.message, "no door \"nope\"");
}

#[test]
fn vehicle_profiles_by_name_or_inline() {
    let robot = |profile: &str| {
        format!("name = \"t\"\n[robot]\nprofile = {profile}\nstart = [1.0, 2.0, 0.5]\n")
    };
    let fields = "track = 0.5, length = 0.6, width = 0.5, rear_overhang = 0.3, \
                  max_speed = 1.0, max_accel = 1.0, max_steer = 1.0, max_steer_rate = 2.0";
    let bicycle = robot(&format!(
        "{{ kinematics = \"bicycle\", wheelbase = 0.8, {fields} }}"
    ));
    let s = Scenario::from_toml(&bicycle, "b.toml").unwrap();
    assert_eq!(s.profile.kinematics, Kinematics::Bicycle { wheelbase: 0.8 });
    assert_eq!((s.profile.track, s.profile.max_steer_rate), (0.5, 2.0));
    assert_eq!(s.start, Pose::new(1.0, 2.0, 0.5));
    let diff = robot(&format!("{{ kinematics = \"diff\", {fields} }}"));
    let s = Scenario::from_toml(&diff, "d.toml").unwrap();
    assert_eq!(s.profile.kinematics, Kinematics::DiffDrive);
    let e = Scenario::from_toml(&robot("\"hunter3\""), "u.toml").unwrap_err();
    assert_eq!(
        e.to_string(),
        "u.toml: line 3: robot.profile: unknown vehicle profile \"hunter3\" (known: \"hunter2\", \"scout-mini\")"
    );
    let bad = robot(&format!(
        "{{ kinematics = \"diff\", {} }}",
        fields.replace("max_accel = 1.0", "max_accel = -1.0")
    ));
    let e = Scenario::from_toml(&bad, "v.toml").unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (Some(3), "robot.profile"));
    assert!(e.message.contains("max_accel"), "{e}");
    let typo = robot(&format!(
        "{{ kinematics = \"bicycle\", wheelbase = \"x\", {fields} }}"
    ));
    let e = Scenario::from_toml(&typo, "w.toml").unwrap_err();
    assert_eq!(e.field, "robot.profile.wheelbase");
    let e =
        Scenario::from_toml(&robot("\"hunter2\"").replace("0.5]", "nan]"), "n.toml").unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (Some(4), "robot.start"));
}

#[test]
fn optional_keys_take_their_defaults() {
    let text = format!(
        "{ROBOT}[[box]]\ncentre = [1.0, 1.0]\nsize = [1.0, 2.0]\n[[object]]\nid = \"o\"\ntag = \"t\"\nat = [0.0, 3.0]\nradius = 0.2\n"
    );
    let s = Scenario::from_toml(&text, "t.toml").unwrap();
    assert_eq!(s.lidar, serp_sim::lidar::LidarConfig::default());
    assert_eq!(s.world.boxes()[0].yaw, 0.0);
    assert!(s.world.objects()[0].solid);
    assert!(s.events.is_empty());
}

#[test]
fn the_format_example_in_the_module_doc_parses() {
    let source = include_str!("../src/scenario.rs");
    let doc: Vec<&str> = source
        .lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .map(|l| l.strip_prefix(' ').unwrap_or(l))
        .collect();
    let start = doc.iter().position(|l| *l == "```toml").unwrap() + 1;
    let len = doc[start..].iter().position(|l| *l == "```").unwrap();
    let example = doc[start..start + len].join("\n");
    let s = Scenario::from_toml(&example, "doc.toml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.name, "two rooms");
    // The doc shows the defaults (with 2π written as 6.2832).
    let full = serp_sim::lidar::LidarConfig {
        fov: std::f64::consts::TAU,
        ..s.lidar
    };
    assert!(s.lidar.is_full_circle());
    assert_eq!(full, serp_sim::lidar::LidarConfig::default());
    assert_eq!(s.events.len(), 3);
    assert!(s.world.object("ball1").is_some_and(|o| o.solid));
}

#[test]
fn a_vehicle_file_gives_its_vehicle_table_and_errors_name_file_line_and_field() {
    let dir = std::env::temp_dir().join(format!("serp-vehicle-file-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A daemon config: the vehicle among tables the simulator does not read.
    let table = toml::to_string(&VehicleProfile::scout_mini()).unwrap();
    let write = |name: &str, vehicle: &str| {
        let path = dir.join(name);
        let text = format!("[daemon]\nrate = 20\n\n[vehicle]\n{vehicle}\n[mpc]\nq_s = 1.0\n");
        std::fs::write(&path, text).unwrap();
        path
    };
    let scout = load_vehicle(write("scout-mini.toml", &table)).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(scout, VehicleProfile::scout_mini());

    let typo = load_vehicle(write("typo.toml", &table.replace("max_speed", "max_sped")));
    let e = typo.unwrap_err();
    assert!(e.file.ends_with("typo.toml"), "{e}");
    assert_eq!(e.field, "vehicle.max_sped");
    assert!(e.line.is_some_and(|l| l > 4), "the key's line: {e}");
    let negative = table.replace("max_accel = 1.5", "max_accel = -1.5");
    let e = load_vehicle(write("negative.toml", &negative)).unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (Some(4), "vehicle"), "{e}");
    assert!(e.message.contains("max_accel = -1.5"), "{e}");
    let e = load_vehicle(write("none.toml", "")).unwrap_err();
    assert!(e.to_string().contains("missing field `kinematics`"), "{e}");
    std::fs::write(dir.join("other.toml"), "[mpc]\nq_s = 1.0\n").unwrap();
    let e = load_vehicle(dir.join("other.toml")).unwrap_err();
    assert!(e.message.contains("missing field `vehicle`"), "{e}");
    let e = load_vehicle(dir.join("absent.toml")).unwrap_err();
    assert!(
        e.to_string()
            .starts_with(&dir.join("absent.toml").display().to_string())
    );
    std::fs::remove_dir_all(&dir).ok();
}
