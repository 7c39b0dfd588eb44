//! serpd against the simulator: one run's configuration (`config/sim.toml` with free ports,
//! a control socket of its own and the run's options) in a scratch directory, and the
//! commands that start `serp-sim` on the corridor scenario and `serpd run` to match.

use crate::{binary, free_udp_ports, repo};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Options of a run.
pub struct Setup {
    /// CAN bus of both sides (e.g. `vcan0`); `None` for a UDP link on free ports.
    pub bus: Option<String>,
    /// `safety.arm_at_start`.
    pub armed: bool,
    /// `operator.fs_gcs_timeout` [s]; 0 switches the failsafe off.
    pub fs_gcs_timeout: f64,
    /// TOML appended to the configuration (e.g. an `[mpc]` table).
    pub extra: String,
    /// Lines added to the `[operator]` table (e.g. `signing_key = "…"`).
    pub operator: String,
    /// serpd listens (`udpin`) on the operator port and the ground station connects to it;
    /// otherwise serpd sends (`udpout`) to a ground station listening there.
    pub listen: bool,
    /// The ground station signs with this key (hex) from its first message.
    pub gcs_key: Option<String>,
    /// The operator link instead of the UDP one on the operator port (e.g. a serial line).
    pub link: Option<String>,
}

impl Default for Setup {
    fn default() -> Self {
        Setup {
            bus: None,
            armed: false,
            fs_gcs_timeout: 0.0,
            extra: String::new(),
            operator: String::new(),
            listen: false,
            gcs_key: None,
            link: None,
        }
    }
}

/// A scratch directory removed at the end.
struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The files and ports of one run; the scratch directory goes when this is dropped.
pub struct Sil {
    dir: TempDir,
    /// serpd's configuration file.
    pub config: PathBuf,
    /// serpd's control socket.
    pub socket: PathBuf,
    /// serpd's operator port: where it sends (`udpout`, the ground station listens here), or
    /// with [`Setup::listen`] where it listens.
    pub operator_port: u16,
    /// Whether serpd listens on [`Sil::operator_port`].
    pub listen: bool,
    sim_bus: String,
    feed: String,
    /// Where serpd takes perception from, and where it listens for it.
    feed_ends: (SocketAddr, SocketAddr),
}

impl Sil {
    /// Picks free ports and writes the run's configuration.
    pub fn prepare(setup: &Setup) -> Sil {
        let ports = free_udp_ports(5);
        let dir =
            std::env::temp_dir().join(format!("serpd-sil-{}-{}", std::process::id(), ports[0]));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let config = dir.join("serpd.toml");
        let socket = dir.join("serpd.sock");
        std::fs::write(&config, config_text(setup, &ports, &socket)).expect("write config");
        let sim_bus = setup
            .bus
            .clone()
            .unwrap_or_else(|| format!("udp://127.0.0.1:{},127.0.0.1:{}", ports[1], ports[0]));
        Sil {
            dir: TempDir(dir),
            config,
            socket,
            operator_port: ports[4],
            listen: setup.listen,
            sim_bus,
            feed: format!("udp://127.0.0.1:{},127.0.0.1:{}", ports[2], ports[3]),
            feed_ends: (
                SocketAddr::from(([127, 0, 0, 1], ports[2])),
                SocketAddr::from(([127, 0, 0, 1], ports[3])),
            ),
        }
    }

    /// The scratch directory (for files a test makes).
    pub fn dir(&self) -> &Path {
        &self.dir.0
    }

    /// `serp-sim` on the corridor scenario, printing ground truth every 50 ms.
    pub fn simulator(&self) -> Command {
        let mut sim = self.simulator_without_feed();
        sim.args(["--feed", &self.feed]);
        sim
    }

    /// `serp-sim` as [`Sil::simulator`], but sending no perception: the base only (a test
    /// may send perception itself, from [`Sil::feed_ends`]'s first address).
    pub fn simulator_without_feed(&self) -> Command {
        let mut sim = Command::new(binary("serp-sim", "serp-sim"));
        sim.args([
            "--bus",
            &self.sim_bus,
            "--state-period",
            "0.05",
            "--scenario",
        ])
        .arg(repo().join("sim-hil/scenarios/corridor.toml"));
        sim
    }

    /// The perception feed's ends: the source serpd believes, and where serpd listens.
    pub fn feed_ends(&self) -> (SocketAddr, SocketAddr) {
        self.feed_ends
    }

    /// The running daemon's `status` reply (its control socket).
    pub fn status(&self) -> serde_json::Value {
        self.try_status()
            .expect("a status reply on serpd's control socket")
    }

    /// The running daemon's `status` reply; `None` if no daemon answers (yet).
    pub fn try_status(&self) -> Option<serde_json::Value> {
        use std::io::{BufRead, Write};
        let mut stream = std::os::unix::net::UnixStream::connect(&self.socket).ok()?;
        stream.write_all(b"{\"cmd\":\"status\"}\n").ok()?;
        let mut line = String::new();
        std::io::BufReader::new(stream).read_line(&mut line).ok()?;
        serde_json::from_str(&line).ok()
    }

    /// Polls the daemon's `status` until `want` makes a value of it; fails after `limit` [s]
    /// with `what` and the last status.
    pub fn until<T>(
        &self,
        limit: f64,
        what: &str,
        mut want: impl FnMut(&serde_json::Value) -> Option<T>,
    ) -> T {
        let end = Instant::now() + Duration::from_secs_f64(limit);
        let mut last = None;
        while Instant::now() < end {
            if let Some(status) = self.try_status() {
                if let Some(found) = want(&status) {
                    return found;
                }
                last = Some(status);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("{what}: not within {limit} s; last status: {last:?}");
    }

    /// `serpd ARGS --config <this run's config>`: a client command (`goal`, `status`, …).
    pub fn cli(&self, args: &[&str]) -> Command {
        let mut cli = Command::new(binary("serpd", "serpd"));
        cli.args(args).arg("--config").arg(&self.config);
        cli
    }

    /// `serpd run` with this run's configuration, stdout discarded.
    pub fn daemon(&self) -> Command {
        let mut daemon = Command::new(binary("serpd", "serpd"));
        daemon
            .args(["run", "--config"])
            .arg(&self.config)
            .stdout(Stdio::null());
        daemon
    }
}

/// config/sim.toml with this run's ports, control socket and options.
fn config_text(setup: &Setup, ports: &[u16], socket: &Path) -> String {
    let text = std::fs::read_to_string(repo().join("config/sim.toml")).expect("config/sim.toml");
    let bus = setup
        .bus
        .clone()
        .unwrap_or_else(|| format!("udp://127.0.0.1:{},127.0.0.1:{}", ports[0], ports[1]));
    let swaps = [
        (
            "bus = \"udp://127.0.0.1:20000,127.0.0.1:20001\"",
            format!("bus = \"{bus}\""),
        ),
        (
            "listen = \"127.0.0.1:20010\"",
            format!("listen = \"127.0.0.1:{}\"", ports[3]),
        ),
        (
            "source = \"127.0.0.1:20011\"",
            format!("source = \"127.0.0.1:{}\"", ports[2]),
        ),
        (
            "link = \"udpout:127.0.0.1:14550\"",
            match &setup.link {
                Some(link) => format!("link = {link:?}"),
                None => format!(
                    "link = \"{}:127.0.0.1:{}\"",
                    if setup.listen { "udpin" } else { "udpout" },
                    ports[4]
                ),
            },
        ),
        (
            "control_socket = \"/tmp/serpd-sim.sock\"",
            format!("control_socket = {:?}", socket.display().to_string()),
        ),
        (
            "arm_at_start = true",
            format!("arm_at_start = {}", setup.armed),
        ),
        (
            "fs_gcs_timeout = 5.0",
            format!(
                "fs_gcs_timeout = {}\n{}",
                setup.fs_gcs_timeout, setup.operator
            ),
        ),
    ];
    let text = swaps.iter().fold(text, |text, (from, to)| {
        assert!(
            text.contains(from),
            "config/sim.toml no longer has `{from}`"
        );
        text.replace(from, to)
    });
    text + "\n" + &setup.extra
}
