//! serp-sim in this process (the corridor scenario, AgileX firmware on loopback UDP CAN, the
//! perception feed) and the daemon's configuration to match: for the daemon's integration
//! tests that start a whole [`serpd::daemon::Daemon`].

use serp_sim::runtime::{self, Link, Options};
use serp_sim::scenario::Scenario;
use serpd::config::{BaseConfig, Config};
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `N` distinct free UDP ports on 127.0.0.1.
pub fn free_ports<const N: usize>() -> [SocketAddr; N] {
    let held: Vec<UdpSocket> = (0..N)
        .map(|_| UdpSocket::bind("127.0.0.1:0").unwrap())
        .collect();
    std::array::from_fn(|i| held[i].local_addr().unwrap())
}

/// config/sim.toml on `ports` — CAN: 0 the daemon's, 1 the simulator's; perception feed: 2
/// the simulator's, 3 the daemon's; 4 the operator link's peer — with the control socket at
/// `socket`, armed at start, no GCS failsafe. Check it with [`checked`] once edited.
pub fn sim_config(ports: &[SocketAddr; 5], socket: &Path) -> Config {
    let text = std::fs::read_to_string(repo().join("config/sim.toml")).unwrap();
    let mut config = Config::parse(&text, "config/sim.toml").unwrap();
    if let BaseConfig::Agilex { bus, .. } = &mut config.base {
        *bus = format!("udp://{},{}", ports[0], ports[1]);
    }
    config.perception.listen = ports[3];
    config.perception.source = Some(ports[2]);
    config.operator.link = format!("udpout:{}", ports[4]);
    config.operator.fs_gcs_timeout = 0.0;
    config.safety.arm_at_start = true;
    config.control_socket = socket.to_path_buf();
    config
}

/// `config` checked as a file would be.
pub fn checked(config: Config) -> Config {
    Config::parse(&config.to_toml(), "the test's configuration").unwrap()
}

/// The simulator on the corridor, talking to the daemon on `ports` (see [`sim_config`]).
pub fn simulator(ports: &[SocketAddr; 5]) -> tokio::task::JoinHandle<()> {
    let scenario = Scenario::load(repo().join("sim-hil/scenarios/corridor.toml")).unwrap();
    let options = Options {
        link: Link::Can(format!("udp://{},{}", ports[1], ports[0])),
        feed: Some((ports[2], ports[3])),
        rate: 200.0,
        duration: None,
        state_period: 1e6,
        stdin_commands: false,
    };
    tokio::spawn(async move {
        if let Err(e) = runtime::run(scenario, options).await {
            panic!("simulator: {e}");
        }
    })
}
