//! How the daemon and serp-sim are wired (the CAN bus on vcan0 or loopback UDP, the perception
//! feed on loopback UDP), and the daemon's configuration for the run.

use super::DemoError;
use super::setup::Setup;
use crate::config::{BaseConfig, Config};
use crate::course::covering;
use std::io;
use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::path::Path;
use tracing::info;

/// The daemon's configuration for the simulator.
pub(crate) const SIM_CONFIG: &str = include_str!("../../../config/sim.toml");
/// How the embedded configuration is named in errors.
const SIM_CONFIG_FILE: &str = "config/sim.toml (built in)";

/// The CAN bus between the daemon and serp-sim.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Bus {
    /// SocketCAN on vcan0, both sides.
    Vcan,
    /// Cannelloni-format UDP on loopback.
    Udp { daemon: SocketAddr, sim: SocketAddr },
}

/// How the daemon and serp-sim are wired.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Wires {
    bus: Bus,
    /// serp-sim sends the perception feed from here…
    pub(super) feed_sim: SocketAddr,
    /// …to the daemon, here.
    pub(super) feed_daemon: SocketAddr,
}

/// The virtual CAN interface the demo uses where it exists.
const VCAN: &str = "vcan0";

impl Wires {
    /// vcan0 for the bus if it opens here, else UDP; the feed on free loopback ports.
    pub(super) async fn choose() -> Result<Wires, DemoError> {
        let no_ports = |e: io::Error| DemoError::Setup(format!("no free loopback UDP port: {e}"));
        let [bus_daemon, bus_sim, feed_sim, feed_daemon] = free_ports().map_err(no_ports)?;
        let bus = match serp_hal::can::open(VCAN).await {
            Ok(_) => Bus::Vcan,
            Err(e) => {
                info!(reason = %e, "CAN over UDP on loopback instead of {VCAN}");
                Bus::Udp {
                    daemon: bus_daemon,
                    sim: bus_sim,
                }
            }
        };
        Ok(Wires {
            bus,
            feed_sim,
            feed_daemon,
        })
    }

    /// The report's name of the CAN transport: `udp` or `vcan0`.
    pub(super) fn transport(&self) -> &'static str {
        match self.bus {
            Bus::Vcan => VCAN,
            Bus::Udp { .. } => "udp",
        }
    }

    /// The CAN bus in words, for the banner.
    pub(super) fn describe_bus(&self) -> String {
        match self.bus {
            Bus::Vcan => format!("SocketCAN on {VCAN}"),
            Bus::Udp { daemon, sim } => {
                format!("cannelloni over UDP, daemon {daemon} <-> sim {sim}")
            }
        }
    }

    /// The daemon's `base.bus`.
    fn daemon_bus(&self) -> String {
        match self.bus {
            Bus::Vcan => VCAN.into(),
            Bus::Udp { daemon, sim } => format!("udp://{daemon},{sim}"),
        }
    }

    /// serp-sim's `--bus`.
    pub(super) fn sim_bus(&self) -> String {
        match self.bus {
            Bus::Vcan => VCAN.into(),
            Bus::Udp { daemon, sim } => format!("udp://{sim},{daemon}"),
        }
    }

    /// serp-sim's `--feed`.
    pub(super) fn sim_feed(&self) -> String {
        format!("udp://{},{}", self.feed_sim, self.feed_daemon)
    }
}

/// `N` distinct free UDP ports on 127.0.0.1 (held together while picked, then released).
fn free_ports<const N: usize>() -> io::Result<[SocketAddr; N]> {
    let mut held = Vec::with_capacity(N);
    let mut ports = [SocketAddr::from((Ipv4Addr::LOCALHOST, 0)); N];
    for port in &mut ports {
        let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0))?;
        *port = socket.local_addr()?;
        held.push(socket);
    }
    Ok(ports)
}

/// The daemon's configuration: the embedded `config/sim.toml` with this run's wires (the
/// perception feed pinned to serp-sim's end of it), the
/// operator link `gcs`, the control socket `socket`, armed at start, no GCS failsafe, the
/// scenario's vehicle, and a map that covers the scenario. Checked as a file would be.
pub(super) fn daemon_config(
    setup: &Setup,
    wires: &Wires,
    gcs: &str,
    socket: &Path,
) -> Result<Config, DemoError> {
    let invalid = |e: serp_core::toml_source::SourceError| DemoError::Setup(e.to_string());
    let mut config = Config::parse(SIM_CONFIG, SIM_CONFIG_FILE).map_err(invalid)?;
    if let BaseConfig::Agilex { bus, .. } = &mut config.base {
        *bus = wires.daemon_bus();
    }
    config.perception.listen = wires.feed_daemon;
    config.perception.source = Some(wires.feed_sim);
    config.operator.link = gcs.to_owned();
    config.operator.fs_gcs_timeout = 0.0;
    config.safety.arm_at_start = true;
    config.control_socket = socket.to_owned();
    config.vehicle = setup.scenario.profile;
    config.map = covering(config.map, &setup.scenario, setup.goal);
    Config::parse(&config.to_toml(), "the demo's daemon configuration").map_err(invalid)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::testing::corridor;
    use crate::state::Goal;

    #[test]
    fn the_daemon_config_is_sim_toml_with_the_run_s_wires() {
        let setup = corridor(&[]);
        let at = |port| SocketAddr::from((Ipv4Addr::LOCALHOST, port));
        let wires = Wires {
            bus: Bus::Udp {
                daemon: at(4000),
                sim: at(4001),
            },
            feed_sim: at(4002),
            feed_daemon: at(4003),
        };
        let socket = Path::new("/tmp/x/serpd.sock");
        let c = daemon_config(&setup, &wires, "udpout:127.0.0.1:9999", socket).unwrap();
        let BaseConfig::Agilex { bus, .. } = &c.base else {
            panic!("{:?}", c.base)
        };
        assert_eq!(bus, "udp://127.0.0.1:4000,127.0.0.1:4001");
        assert_eq!(wires.sim_bus(), "udp://127.0.0.1:4001,127.0.0.1:4000");
        assert_eq!(wires.sim_feed(), "udp://127.0.0.1:4002,127.0.0.1:4003");
        assert_eq!(c.perception.listen, at(4003));
        assert_eq!(
            c.perception.source,
            Some(at(4002)),
            "serp-sim's end of --feed"
        );
        assert_eq!(c.operator.link, "udpout:127.0.0.1:9999");
        assert_eq!(c.operator.fs_gcs_timeout, 0.0);
        assert!(c.safety.arm_at_start);
        assert_eq!(c.control_socket, socket);
        let sim = Config::parse(SIM_CONFIG, "sim.toml").unwrap();
        assert_eq!(
            c.vehicle, sim.vehicle,
            "the corridor's Hunter 2.0 is sim.toml's"
        );
        assert_eq!(c.map, sim.map, "sim.toml's map already covers the corridor");
        let far = covering(
            sim.map,
            &setup.scenario,
            Some(Goal {
                x: 40.0,
                y: -15.0,
                yaw: None,
            }),
        );
        assert_eq!((far.origin, far.size), ([-5.0, -17.0], [47.0, 27.0]));
    }
}
