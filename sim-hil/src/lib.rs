//! serp-sim: the vehicle on the other end of every wire.
//!
//! [`vehicle`] is the plant: a bicycle (or diff-drive) model whose actuators obey speed,
//! acceleration, steering and steering-rate limits, integrated on the exact arc.
//! [`firmware`] is the AgileX base firmware behind the CAN bus: standby until asked for CAN
//! control, the 500 ms command watchdog, E-stop and RC takeover, feedback at its periods.
//! [`world`] is the 2-D world it drives in (walls, doors, boxes, posts, tagged objects) with ray
//! casting, clearance, footprint collision and object visibility; [`lidar`] scans that
//! world with seeded noise; [`scenario`] reads a TOML scenario (vehicle, start, lidar,
//! world, timed events) and replays its events. [`ardupilot`] is ArduPilot Rover behind a
//! MAVLink link (GUIDED velocity targets, GUID_TIMEOUT, takeover injections). [`runtime`] runs
//! all of it in real time — the AgileX firmware on a CAN transport or the Rover on a MAVLink
//! link — with a perception feed: the `serp-sim` binary.

pub mod ardupilot;
pub mod firmware;
pub mod lidar;
pub mod runtime;
pub mod scenario;
pub mod vehicle;
pub mod world;
