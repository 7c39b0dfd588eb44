//! serpd's configuration file (TOML). Profiles for real bases and the simulator live in
//! `config/` (`hunter2.toml`, `scout-mini.toml`, `ardupilot-rover.toml`, `sim.toml`); the
//! default path is `/etc/serpd/serpd.toml`.
//!
//! Every table is listed below with its defaults; unknown keys are errors, and every error
//! names the file, the line and the key (`serpd.toml: line 7: operator.fs_gcs_timeout: …`).
//!
//! ```toml
//! robot_id = "hunter-01"            # required: names the robot in dumps and logs
//!
//! [base]                            # required
//! driver = "agilex"                 # "agilex" (CAN) or "mavlink" (ArduPilot Rover)
//! bus = "can0"                      # agilex: can0, vcan0 or udp://LOCAL,REMOTE (cannelloni)
//! # address = "serial:/dev/serial/by-id/usb-ArduPilot_fmuv3-if00:921600"   # mavlink
//! feedback_timeout = 0.1            # [s] no base feedback this long → stop (agilex)
//! startup_timeout = 3.0             # [s] CAN mode / GUIDED+arm must be confirmed by then
//!
//! [vehicle]                         # required: serp_core::vehicle's profile format
//!
//! [mpc]                             # optional: planner parameters (the parameter table)
//!
//! [params]                          # optional: live parameters kept across restarts
//! # state_file = "/var/lib/serpd/params.parm"   # `serpd params save` writes the live values
//!                                   # there (a checked .parm); read at start over [mpc]; off if unset
//! persist = false                   # true: also save every applied change (≤ once a second)
//!
//! [perception]                      # required
//! listen = "0.0.0.0:20010"          # UDP address the perception feed (SRPF) arrives on
//! source = "127.0.0.1:20011"        # required: the only sender accepted (port 0 = any port
//!                                   # of that address); others are counted and dropped
//! stale_after = 0.5                 # [s] no perception this long → stop
//! range = 8.0                       # [m] scan points beyond this are ignored
//!
//! [map]                             # the occupancy grid the global path is searched on
//! origin = [-20.0, -20.0]           # world position of the grid's corner [m]
//! size = [40.0, 40.0]               # [m]
//! resolution = 0.1                  # [m/cell]
//!                                   # (the clearance the global path keeps beyond the
//!                                   # footprint is a live parameter: [mpc] plan_margin)
//!
//! [control]
//! rate = 50.0                       # control-loop rate [Hz]
//! ref_speed = 0.8                   # cruise speed along the path [m/s]
//! goal_tolerance = 0.3              # goal reached within this distance [m]
//! yaw_tolerance = 0.25              # ... and, for a goal with a heading, within this of it [rad]
//! replan_period = 1.0               # [s] global path refresh
//!
//! [operator]                        # the ground-station link (README: Security)
//! link = "udpin:127.0.0.1:14550"    # udpin:ADDRESS|INTERFACE:PORT, udpout:HOST:PORT, serial:PATH:BAUD
//! system_id = 1
//! fs_gcs_timeout = 5.0              # [s] GCS heartbeat lost → hold; 0 = off
//! # signing_key = "/etc/serpd/mavlink.key"  # MAVLink 2 signing (`serpd keys gen`); unset: unsigned
//! accept_unsigned_kill = true       # with a key: obey unsigned disarm/HOLD (stopping is safe)
//! # gcs_address = "192.168.1.20"    # udpin: answer only this ground station (IP or IP:PORT)
//! # origin = [47.3977, 8.5456, 488.0]  # lat [deg], lon [deg], alt [m AMSL] of the world's (0, 0)
//!
//! [safety]
//! arm_at_start = false              # start armed: only for a base on a virtual bus on this
//!                                   # machine (the simulator): agilex on vcan* or on udp://
//!                                   # with both addresses loopback, mavlink on a loopback
//!                                   # udpin:/udpout:/tcpout: address; refused otherwise, so
//!                                   # a crash-restart of a real robot never comes back armed
//!
//! [ase]                             # local replanning; thresholds and epochs: [mpc.ase]
//! advisor = "offline"               # IL advisor: "offline" (rules) or "openai"
//! vision = false                    # openai: attach a PNG of the local map (VLMs)
//! # memory = "/var/lib/serpd/params.mem"   # parameter memory (recall P where it worked); off if unset
//! captions = "describer"            # memory's scene captions: "describer" (rules) or "vlm" ([ase.openai])
//! embedder = "hash"                 # caption embeddings: "hash" (word hashing) or "minilm" (needs --features minilm)
//! # minilm_dir = "/var/lib/serpd/all-minilm-l6-v2"  # default: where scripts/fetch-minilm puts it
//! recall_similarity = 0.8           # least cosine of two captions for a recall (MiniLM: ≈ 0.98)
//! [ase.openai]                      # any OpenAI-compatible server (vLLM, Ollama, …)
//! base_url = "http://127.0.0.1:8000/v1"
//! model = "gpt-4o-mini"
//! api_key_env = "OPENAI_API_KEY"    # the key's environment variable (unset: no key)
//! request_timeout = 60.0            # [s] per attempt; the robot holds meanwhile
//! max_retries = 3
//!
//! [gcot]                            # optional: global replanning; absent = no tasks
//! url = "http://127.0.0.1:8471"     # the GCOT service's root (POST /v1/plan)
//! # token_env = "SERP_GCOT_TOKEN"   # environment variable holding its bearer token
//! timeout_s = 10.0                  # [s] per attempt; the robot holds meanwhile
//! retries = 2                       # retries on errors worth retrying (5xx, 429, timeouts)
//!
//! control_socket = "/run/serpd/serpd.sock"   # local control socket (mode 0600)
//!
//! [log]
//! format = "text"                   # "text" or "json"
//! ```

use crate::operator::geo::Origin;
use crate::operator::peer::GcsPin;
use serde::{Deserialize, Serialize};
use serp_core::params::PlannerParams;
use serp_core::toml_source::{Source, SourceError};
use serp_core::vehicle::VehicleProfile;
use serp_llm::OpenAiSettings;
use serp_mavlink::address::LinkAddress;
use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};

/// Where `serpd run` and `serpd check` look when no `--config` is given.
pub const DEFAULT_PATH: &str = "/etc/serpd/serpd.toml";

/// The whole configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Names the robot in dumps, logs and STATUSTEXT.
    pub robot_id: String,
    /// The base driver and its bus.
    pub base: BaseConfig,
    /// Geometry and limits of the vehicle.
    pub vehicle: VehicleProfile,
    /// Planner parameters; missing keys take the parameter table's defaults.
    #[serde(default)]
    pub mpc: PlannerParams,
    /// Live parameters kept across restarts.
    #[serde(default)]
    pub params: ParamsConfig,
    /// The perception feed.
    pub perception: PerceptionConfig,
    /// The occupancy grid for the global path.
    #[serde(default)]
    pub map: MapConfig,
    /// The control loop.
    #[serde(default)]
    pub control: ControlConfig,
    /// The operator (ground station) link.
    #[serde(default)]
    pub operator: OperatorConfig,
    /// Arming policy.
    #[serde(default)]
    pub safety: SafetyConfig,
    /// Local replanning (ASE): the advisor.
    #[serde(default)]
    pub ase: AseConfig,
    /// Global replanning: the GCOT service; none: no tasks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gcot: Option<GcotConfig>,
    /// Path of the local control socket (`serpd status`, `serpd params dump` use it).
    #[serde(default = "default_socket")]
    pub control_socket: PathBuf,
    /// Logging.
    #[serde(default)]
    pub log: LogConfig,
}

/// The base driver.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "driver", rename_all = "lowercase", deny_unknown_fields)]
pub enum BaseConfig {
    /// An AgileX base (Hunter, Scout) speaking protocol v2 on a CAN bus.
    Agilex {
        /// `can0`, `vcan0` or `udp://LOCAL,REMOTE` (cannelloni format).
        bus: String,
        /// No feedback for this long is lost feedback [s].
        #[serde(default = "default_feedback_timeout")]
        feedback_timeout: f64,
        /// CAN mode must be confirmed within this [s].
        #[serde(default = "default_agilex_startup")]
        startup_timeout: f64,
    },
    /// An ArduPilot Rover flight controller over MAVLink (GUIDED velocity targets).
    Mavlink {
        /// MAVLink connection string (`serial:/dev/…:921600`, `udpout:…`, `udpin:…`).
        address: String,
        /// GUIDED + armed must be confirmed within this [s].
        #[serde(default = "default_mavlink_startup")]
        startup_timeout: f64,
    },
}

/// The live parameters kept across restarts, as ArduPilot keeps its own
/// ([`crate::param_state`]).
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ParamsConfig {
    /// The checked `.parm` the live parameters are saved to (`serpd params save`, or every
    /// change with `persist`) and read from at start, over `[mpc]`; none: not kept.
    pub state_file: Option<PathBuf>,
    /// Save every applied change too (PARAM_SET, `set_params`, `params load`, ASE's
    /// adaptations), at most once a second.
    pub persist: bool,
}

/// The perception feed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceptionConfig {
    /// UDP address the SRPF datagrams arrive on.
    pub listen: SocketAddr,
    /// The only address datagrams are accepted from (port 0: any port of that address), so
    /// that no other program can forge the robot's pose. Required; an `Option` only so that
    /// its absence gets an error saying why ([`Config::parse`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<SocketAddr>,
    /// Perception older than this stops the robot [s].
    #[serde(default = "default_stale_after")]
    pub stale_after: f64,
    /// Scan points beyond this range are ignored [m].
    #[serde(default = "default_range")]
    pub range: f64,
}

/// The occupancy grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapConfig {
    /// World position of the grid's lower-left corner [m].
    pub origin: [f64; 2],
    /// Extent [m].
    pub size: [f64; 2],
    /// Cell size [m].
    pub resolution: f64,
    /// Gone: the clearance the global path keeps is `[mpc] plan_margin` (a live parameter
    /// ASE may lower). Accepted only to refuse it with that advice.
    #[serde(default, skip_serializing)]
    pub inflation: Option<f64>,
}

/// The control loop.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// Loop rate [Hz].
    pub rate: f64,
    /// Cruise speed along the path [m/s].
    pub ref_speed: f64,
    /// Goal reached within this distance [m].
    pub goal_tolerance: f64,
    /// A goal with a heading is reached within `goal_tolerance` and this much of the heading
    /// [rad] — or, failing the heading, once the robot has stopped there (at the end of its
    /// path: a car cannot turn on the spot, so that is the best it can do).
    pub yaw_tolerance: f64,
    /// Global path refresh period [s].
    pub replan_period: f64,
}

/// The operator link.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OperatorConfig {
    /// Where the link listens or sends ([`serp_mavlink::address`]).
    pub link: String,
    /// Our MAVLink system id.
    pub system_id: u8,
    /// GCS heartbeat lost for this long → hold [s]; 0 switches the failsafe off.
    pub fs_gcs_timeout: f64,
    /// The MAVLink 2 signing key file (32 bytes, mode 0600); none: an unsigned link.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub signing_key: Option<PathBuf>,
    /// With a key: obey unsigned (or badly signed) disarm and HOLD, because stopping is the
    /// safe direction. `false` for sites where an unsigned stop must be refused too.
    pub accept_unsigned_kill: bool,
    /// With `udpin`: the only ground station the link accepts (`IP` or `IP:PORT`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gcs_address: Option<String>,
    /// Latitude [deg], longitude [deg] and altitude [m AMSL] of the world frame's (0, 0), so
    /// ground stations can show the robot on a map and send goals as latitude/longitude.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub origin: Option<[f64; 3]>,
}

/// Arming policy.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Start armed. Only for a base on a virtual bus on this machine (the simulator): the
    /// check refuses it otherwise, since a real robot restarted after a crash would come back
    /// armed; a real base waits for an explicit arm.
    pub arm_at_start: bool,
}

/// Local replanning: which advisor the IL epochs ask, and the parameter memory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AseConfig {
    /// The advisor.
    pub advisor: AdvisorKind,
    /// With `openai`: send the model a PNG of the local map (for vision-language models).
    pub vision: bool,
    /// The server, with `advisor = "openai"`.
    pub openai: Option<OpenAiSettings>,
    /// The parameter memory's file (created if missing); none: no memory.
    pub memory: Option<PathBuf>,
    /// Who captions the memory's scenes.
    pub captions: CaptionsKind,
    /// What embeds the memory's captions.
    pub embedder: EmbedderKind,
    /// With `embedder = "minilm"`: the model's directory (`scripts/fetch-minilm DIR`);
    /// none: serp-embed's default (`$SERP_MINILM_DIR`, else `~/.cache/serp/all-minilm-l6-v2`).
    pub minilm_dir: Option<PathBuf>,
    /// The least cosine similarity of a remembered caption to the current one for its P to
    /// be recalled, in (0, 1]. The embedders differ: the hash embedder scores the same kind
    /// of scene ≈ 0.87–0.95, MiniLM ≈ 0.99, and other kinds of scene ≤ 0.85 and ≤ 0.98.
    pub recall_similarity: f32,
}

impl Default for AseConfig {
    fn default() -> Self {
        AseConfig {
            advisor: AdvisorKind::default(),
            vision: false,
            openai: None,
            memory: None,
            captions: CaptionsKind::default(),
            embedder: EmbedderKind::default(),
            minilm_dir: None,
            recall_similarity: serp_memory::RecallConfig::default().min_similarity,
        }
    }
}

/// The GCOT service that plans tasks ([`crate::global_plan`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GcotConfig {
    /// The service's root URL, `http://` or `https://` (the client posts to `/v1/plan`).
    pub url: String,
    /// Name of the environment variable holding the bearer token (read at start-up; it must
    /// be set then); none: no token.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub token_env: Option<String>,
    /// Time allowed for one attempt [s].
    #[serde(default = "default_gcot_timeout")]
    pub timeout_s: f64,
    /// Retries after the first attempt (5xx, 429, timeouts, connection errors).
    #[serde(default = "default_gcot_retries")]
    pub retries: u32,
}

/// Most retries `[gcot] retries` accepts: more would hold the robot for minutes.
pub const MAX_GCOT_RETRIES: u32 = 10;

/// What embeds captions for the parameter memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EmbedderKind {
    /// [`serp_embed::HashEmbedder`]: shared wording, no language model; microseconds.
    #[default]
    Hash,
    /// all-MiniLM-L6-v2 on candle (serpd built with `--features minilm`); ≈ 16 ms a
    /// caption, so scenes are embedded on the ASE thread.
    Minilm,
}

/// Who captions scenes for the parameter memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CaptionsKind {
    /// The deterministic [`serp_memory::SceneDescriber`], on the control thread.
    #[default]
    Describer,
    /// A vision-language model at `[ase.openai]` ([`serp_advisor::VlmCaptioner`]), on the
    /// ASE thread, falling back to the describer whenever it fails.
    Vlm,
}

/// Which advisor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AdvisorKind {
    /// serp's rules ([`serp_core::ase::OfflineAdvisor`]); no network.
    #[default]
    Offline,
    /// An OpenAI-compatible chat model ([`serp_advisor::LlmAdvisor`]), falling back to
    /// the rules whenever it fails.
    Openai,
}

/// Log output.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    /// Line format.
    pub format: LogFormat,
}

/// Line format of the logs on stderr.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    /// Human-readable (journald adds its own timestamps).
    #[default]
    Text,
    /// One JSON object per line.
    Json,
}

fn default_socket() -> PathBuf {
    PathBuf::from("/run/serpd/serpd.sock")
}
fn default_feedback_timeout() -> f64 {
    0.1
}
fn default_agilex_startup() -> f64 {
    3.0
}
fn default_mavlink_startup() -> f64 {
    10.0
}
fn default_gcot_timeout() -> f64 {
    10.0
}
fn default_gcot_retries() -> u32 {
    2
}
fn default_stale_after() -> f64 {
    0.5
}
fn default_range() -> f64 {
    8.0
}

impl Default for MapConfig {
    fn default() -> Self {
        MapConfig {
            origin: [-20.0, -20.0],
            size: [40.0, 40.0],
            resolution: 0.1,
            inflation: None,
        }
    }
}

impl Default for ControlConfig {
    fn default() -> Self {
        ControlConfig {
            rate: 50.0,
            ref_speed: 0.8,
            goal_tolerance: 0.3,
            yaw_tolerance: 0.25,
            replan_period: 1.0,
        }
    }
}

impl Default for OperatorConfig {
    fn default() -> Self {
        OperatorConfig {
            link: "udpin:127.0.0.1:14550".into(),
            system_id: 1,
            fs_gcs_timeout: 5.0,
            signing_key: None,
            accept_unsigned_kill: true,
            gcs_address: None,
            origin: None,
        }
    }
}

/// A value outside its allowed range: the key and why.
struct Invalid {
    key: String,
    message: String,
}

fn invalid(key: &str, message: impl Into<String>) -> Invalid {
    Invalid {
        key: key.into(),
        message: message.into(),
    }
}

impl Config {
    /// Reads and checks the file at `path`: a regular file of at most
    /// [`TEXT_LIMIT`](crate::regular_file::TEXT_LIMIT) bytes.
    pub fn load(path: &Path) -> Result<Config, SourceError> {
        let file = path.display().to_string();
        let text = crate::regular_file::read_to_string(path, crate::regular_file::TEXT_LIMIT)
            .map_err(|e| SourceError::file(&file, format!("cannot read: {e}")))?;
        Config::parse(&text, &file)
    }

    /// Parses and checks `text`; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Config, SourceError> {
        let src = Source { text, file };
        let config: Config = src.deserialize()?;
        config.check().map_err(|e| {
            let line = key_line(text, &e.key);
            SourceError {
                file: file.into(),
                line,
                field: e.key,
                message: e.message,
            }
        })?;
        Ok(config)
    }

    /// The checks serde cannot make: ranges and cross-key rules.
    fn check(&self) -> Result<(), Invalid> {
        if self.robot_id.trim().is_empty() {
            return Err(invalid("robot_id", "must not be empty"));
        }
        self.mpc.validate().map_err(|e| Invalid {
            key: param_key(&e),
            message: e.to_string(),
        })?;
        self.check_base()?;
        self.check_safety()?;
        self.check_perception_source()?;
        positive("perception.stale_after", self.perception.stale_after)?;
        positive("perception.range", self.perception.range)?;
        self.check_map()?;
        self.check_control()?;
        self.check_operator()?;
        self.check_ase()?;
        self.check_gcot()?;
        self.check_params()
    }

    fn check_operator(&self) -> Result<(), Invalid> {
        let op = &self.operator;
        let fs = op.fs_gcs_timeout;
        if !(fs.is_finite() && fs >= 0.0) {
            return Err(invalid(
                "operator.fs_gcs_timeout",
                format!("{fs} must be ≥ 0 (0 = off)"),
            ));
        }
        if op.system_id == 0 {
            return Err(invalid("operator.system_id", "0 is the broadcast id"));
        }
        let link = LinkAddress::parse(&op.link).map_err(|e| invalid("operator.link", e))?;
        if matches!(link, LinkAddress::TcpOut { .. }) {
            return Err(invalid(
                "operator.link",
                "TCP is not offered: udpin, udpout or serial (ground stations use UDP)",
            ));
        }
        if let Some(pin) = &op.gcs_address {
            GcsPin::parse(pin).map_err(|e| invalid("operator.gcs_address", e))?;
            if !matches!(link, LinkAddress::UdpIn { .. }) {
                return Err(invalid(
                    "operator.gcs_address",
                    "only a udpin link chooses its ground station",
                ));
            }
        }
        if let Some(origin) = op.origin {
            Origin::new(origin).map_err(|e| invalid("operator.origin", e))?;
        }
        if op
            .signing_key
            .as_deref()
            .is_some_and(|p| p.as_os_str().is_empty())
        {
            return Err(invalid(
                "operator.signing_key",
                "must name a file (or be left out)",
            ));
        }
        Ok(())
    }

    fn check_params(&self) -> Result<(), Invalid> {
        let p = &self.params;
        match &p.state_file {
            Some(file) if file.file_name().is_none() => Err(invalid(
                "params.state_file",
                format!("{} does not name a file", file.display()),
            )),
            None if p.persist => Err(invalid(
                "params.persist",
                "needs params.state_file (where to save the parameters)",
            )),
            _ => Ok(()),
        }
    }

    fn check_gcot(&self) -> Result<(), Invalid> {
        let Some(gcot) = &self.gcot else {
            return Ok(());
        };
        if !(gcot.url.starts_with("http://") || gcot.url.starts_with("https://")) {
            return Err(invalid(
                "gcot.url",
                format!("{:?} is not an http:// or https:// URL", gcot.url),
            ));
        }
        if gcot
            .token_env
            .as_deref()
            .is_some_and(|v| v.trim().is_empty())
        {
            return Err(invalid(
                "gcot.token_env",
                "must name a variable (or be left out)",
            ));
        }
        positive("gcot.timeout_s", gcot.timeout_s)?;
        if gcot.retries > MAX_GCOT_RETRIES {
            return Err(invalid(
                "gcot.retries",
                format!("{} is more than {MAX_GCOT_RETRIES}", gcot.retries),
            ));
        }
        Ok(())
    }

    fn check_ase(&self) -> Result<(), Invalid> {
        let ase = &self.ase;
        if ase.embedder == EmbedderKind::Minilm && !cfg!(feature = "minilm") {
            return Err(invalid(
                "ase.embedder",
                "\"minilm\" needs serpd built with `--features minilm`",
            ));
        }
        let similarity = ase.recall_similarity;
        if !(similarity > 0.0 && similarity <= 1.0) {
            return Err(invalid(
                "ase.recall_similarity",
                format!("{similarity} must be in (0, 1]"),
            ));
        }
        if ase.captions == CaptionsKind::Vlm && ase.openai.is_none() {
            return Err(invalid(
                "ase.captions",
                "\"vlm\" needs an [ase.openai] table (base_url, model, …)",
            ));
        }
        match (ase.advisor, &ase.openai) {
            (AdvisorKind::Openai, None) => Err(invalid(
                "ase.advisor",
                "\"openai\" needs an [ase.openai] table (base_url, model, …)",
            )),
            (AdvisorKind::Offline, _) if ase.vision => {
                Err(invalid("ase.vision", "only the openai advisor sees images"))
            }
            (_, Some(openai)) => openai
                .check()
                .map(drop)
                .map_err(|e| invalid("ase.openai", e.to_string())),
            _ => Ok(()),
        }
    }

    fn check_base(&self) -> Result<(), Invalid> {
        match &self.base {
            BaseConfig::Agilex {
                bus,
                feedback_timeout,
                startup_timeout,
            } => {
                serp_hal::can::TransportSpec::parse(bus)
                    .map_err(|e| invalid("base.bus", e.to_string()))?;
                positive("base.feedback_timeout", *feedback_timeout)?;
                positive("base.startup_timeout", *startup_timeout)
            }
            BaseConfig::Mavlink {
                address,
                startup_timeout,
            } => {
                if !address.contains(':') {
                    return Err(invalid(
                        "base.address",
                        format!(
                            "{address:?} is not a MAVLink connection string (udpin:…, serial:…)"
                        ),
                    ));
                }
                positive("base.startup_timeout", *startup_timeout)
            }
        }
    }

    fn check_perception_source(&self) -> Result<(), Invalid> {
        match self.perception.source {
            None => Err(invalid(
                "perception.source",
                "missing: name the address the perception feed comes from, e.g. \
                 \"127.0.0.1:20011\" (port 0: any port of that address); datagrams from any \
                 other sender are dropped, so no other program can forge the robot's pose",
            )),
            Some(source) if source.ip().is_unspecified() => Err(invalid(
                "perception.source",
                format!("{source}: no datagram comes from an unspecified address"),
            )),
            Some(_) => Ok(()),
        }
    }

    fn check_safety(&self) -> Result<(), Invalid> {
        if !self.safety.arm_at_start {
            return Ok(());
        }
        virtual_base(&self.base).map_err(|why| {
            invalid(
                "safety.arm_at_start",
                format!(
                    "true only for the simulator, and {why}: a real robot restarted after a \
                     crash would come back armed (arm it over MAVLink instead)"
                ),
            )
        })
    }

    fn check_map(&self) -> Result<(), Invalid> {
        let m = &self.map;
        positive("map.resolution", m.resolution)?;
        positive("map.size", m.size[0].min(m.size[1]))?;
        if let Some(inflation) = m.inflation {
            return Err(invalid(
                "map.inflation",
                format!(
                    "is gone: set [mpc] plan_margin, the clearance the global path keeps \
                     beyond the footprint on every side (inflation − width/2 = {:.3} m here)",
                    inflation - 0.5 * self.vehicle.width
                ),
            ));
        }
        if !(m.origin[0].is_finite() && m.origin[1].is_finite()) {
            return Err(invalid("map.origin", "must be finite"));
        }
        let cells = (m.size[0] / m.resolution) * (m.size[1] / m.resolution);
        if cells > 4.0e6 {
            return Err(invalid(
                "map.size",
                format!("{cells:.0} cells: at most 4 million (coarsen map.resolution)"),
            ));
        }
        Ok(())
    }

    fn check_control(&self) -> Result<(), Invalid> {
        let c = &self.control;
        if !(c.rate.is_finite() && (5.0..=200.0).contains(&c.rate)) {
            return Err(invalid(
                "control.rate",
                format!("{} Hz is outside [5, 200]", c.rate),
            ));
        }
        positive("control.ref_speed", c.ref_speed)?;
        if c.ref_speed > self.vehicle.max_speed {
            return Err(invalid(
                "control.ref_speed",
                format!(
                    "{} m/s exceeds vehicle.max_speed ({} m/s)",
                    c.ref_speed, self.vehicle.max_speed
                ),
            ));
        }
        positive("control.goal_tolerance", c.goal_tolerance)?;
        positive("control.yaw_tolerance", c.yaw_tolerance)?;
        positive("control.replan_period", c.replan_period)
    }

    /// The effective configuration as TOML (defaults filled in), for `serpd check`.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot print the config: {e}\n"))
    }

    /// A hash of the effective configuration (FNV-1a 64 over its TOML), so a dump can say
    /// which configuration it came from.
    pub fn hash(&self) -> u64 {
        crate::dump::config_hash(self.to_toml().as_bytes())
    }
}

/// Whether `base` is on a virtual bus on this machine, where only a simulator can be: an
/// agilex base on a `vcan*` interface or on `udp://` with both addresses loopback (a
/// cannelloni link to another host may bridge to a real robot's CAN bus), a mavlink base on
/// a loopback `udpin:`, `udpout:` or `tcpout:` address. Else why not.
fn virtual_base(base: &BaseConfig) -> Result<(), String> {
    use serp_hal::can::TransportSpec;
    match base {
        BaseConfig::Agilex { bus, .. } => match TransportSpec::parse(bus) {
            Ok(TransportSpec::SocketCan(name)) if name.starts_with("vcan") => Ok(()),
            Ok(TransportSpec::Udp { local, remote })
                if is_loopback(local.ip()) && is_loopback(remote.ip()) =>
            {
                Ok(())
            }
            _ => Err(format!(
                "base.bus {bus:?} is not a virtual bus on this machine (vcan*, or udp:// \
                 with both addresses loopback)"
            )),
        },
        BaseConfig::Mavlink { address, .. } if mavlink_on_loopback(address) => Ok(()),
        BaseConfig::Mavlink { address, .. } => Err(format!(
            "base.address {address:?} is not a loopback udpin:, udpout: or tcpout: address"
        )),
    }
}

/// Whether the MAVLink connection string `address` is `udpin:`, `udpout:` or `tcpout:` to a
/// loopback host (`127.0.0.0/8`, `[::1]`, `localhost`).
fn mavlink_on_loopback(address: &str) -> bool {
    let Some(rest) = ["udpin:", "udpout:", "tcpout:"]
        .iter()
        .find_map(|scheme| address.strip_prefix(scheme))
    else {
        return false;
    };
    let Some((host, port)) = rest.rsplit_once(':') else {
        return false;
    };
    let host = host
        .strip_prefix('[')
        .and_then(|h| h.strip_suffix(']'))
        .unwrap_or(host);
    let loopback = host == "localhost" || host.parse().is_ok_and(is_loopback);
    loopback && port.parse::<u16>().is_ok()
}

/// Whether `ip` is a loopback address (IPv4-mapped IPv6 ones too).
fn is_loopback(ip: IpAddr) -> bool {
    ip.to_canonical().is_loopback()
}

fn positive(key: &str, value: f64) -> Result<(), Invalid> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("{value} must be a positive number")))
    }
}

/// `mpc.<key>` of the parameter an error is about (`mpc` for cross-parameter rules).
fn param_key(e: &serp_core::params::ParamError) -> String {
    use serp_core::params::{ParamError, ParamId};
    let name = match e {
        ParamError::NonFinite { name }
        | ParamError::OutOfBounds { name, .. }
        | ParamError::NotInteger { name, .. }
        | ParamError::NeedsRestart { name } => *name,
        ParamError::Unknown(_) | ParamError::Inconsistent(_) => return "mpc".into(),
    };
    ParamId::find(name).map_or("mpc".into(), |id| format!("mpc.{}", id.spec().key))
}

/// The line that sets `key` (`table.key`) in `text`, if it is written there.
fn key_line(text: &str, key: &str) -> Option<usize> {
    let (table, leaf) = key.rsplit_once('.').unwrap_or(("", key));
    let src = Source { text, file: "" };
    let header = format!("[{table}]");
    let start = if table.is_empty() || text.starts_with(&header) {
        0
    } else {
        // At a line start: a commented-out `#[gcot]` is not the table.
        text.find(&format!("\n{header}"))? + 1
    };
    src.key_span(start..start, leaf)
        .map(|s| serp_core::toml_source::line_of(text, s.start))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile(name: &str) -> (String, String) {
        let path = format!("{}/../config/{name}", env!("CARGO_MANIFEST_DIR"));
        (std::fs::read_to_string(&path).unwrap(), path)
    }

    #[test]
    fn every_profile_in_config_loads_and_prints_back_the_same() {
        for name in [
            "hunter2.toml",
            "scout-mini.toml",
            "ardupilot-rover.toml",
            "sim.toml",
        ] {
            let (text, path) = profile(name);
            let config = Config::parse(&text, &path).unwrap_or_else(|e| panic!("{e}"));
            let again = Config::parse(&config.to_toml(), "effective").unwrap();
            assert_eq!(again, config, "{name}");
            assert_eq!(again.hash(), config.hash());
        }
    }

    fn error(from: &str, to: &str) -> SourceError {
        let (text, _) = profile("hunter2.toml");
        assert!(text.contains(from), "{from}");
        Config::parse(&text.replacen(from, to, 1), "h.toml").unwrap_err()
    }

    fn line_of(text: &str, needle: &str) -> usize {
        text.lines().position(|l| l.contains(needle)).unwrap() + 1
    }

    #[test]
    fn errors_name_the_file_the_line_and_the_key() {
        let (text, _) = profile("hunter2.toml");
        let e = error("fs_gcs_timeout = 5.0", "fs_gcs_timout = 5.0");
        assert_eq!(e.field, "operator.fs_gcs_timout", "{e}");
        assert_eq!(e.line, Some(line_of(&text, "fs_gcs_timeout")));
        assert!(e.to_string().starts_with("h.toml: line "), "{e}");
        let e = error("[log]", "[mpc]\neta = 1e9\n\n[log]");
        assert_eq!(e.field, "mpc.eta", "{e}");
        assert!(e.message.contains("outside [0, 100]"), "{e}");
        let e = error("ref_speed = 0.8", "ref_speed = 2.0");
        assert_eq!(e.field, "control.ref_speed", "{e}");
        assert_eq!(e.line, Some(line_of(&text, "ref_speed")));
        assert!(e.message.contains("exceeds vehicle.max_speed"), "{e}");
        let e = error("bus = \"can_agilex\"", "bus = \"udp://nowhere\"");
        assert_eq!(e.field, "base.bus", "{e}");
        let e = error("resolution = 0.1", "resolution = 0.1\ninflation = 0.45");
        assert_eq!(e.field, "map.inflation", "{e}");
        assert!(
            e.message.contains("plan_margin") && e.message.contains("0.078"),
            "{e}"
        );
        let e = error("kinematics = \"bicycle\"", "kinematics = \"diff\"");
        assert_eq!(e.field, "vehicle", "{e}");
        assert!(e.message.contains("wheelbase"), "{e}");
        let e = error("driver = \"agilex\"", "driver = \"roomba\"");
        assert!(e.message.contains("roomba"), "{e}");
        let e = Config::parse("robot_id = \"x\"\n", "empty.toml").unwrap_err();
        assert!(e.message.contains("missing field"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let e = Config::load(dir.path()).unwrap_err();
        assert!(
            e.message.contains("not a regular file (a directory)"),
            "{e}"
        );
        assert!(
            e.to_string().starts_with(&dir.path().display().to_string()),
            "{e}"
        );
    }

    #[test]
    fn the_ase_advisor_is_offline_unless_a_server_is_configured() {
        let (text, _) = profile("hunter2.toml");
        let config = Config::parse(&text, "h.toml").unwrap();
        assert_eq!(config.ase.advisor, AdvisorKind::Offline);
        assert_eq!(config.ase.captions, CaptionsKind::Describer);
        let vlm = "[ase]\ncaptions = \"vlm\"\n[ase.openai]\nmodel = \"qwen-vl\"\n\n[log]";
        let config = Config::parse(&text.replacen("[log]", vlm, 1), "h.toml").unwrap();
        assert_eq!(
            (config.ase.captions, config.ase.advisor),
            (CaptionsKind::Vlm, AdvisorKind::Offline),
            "the captioner reuses [ase.openai] without the openai advisor"
        );
        let openai = "[ase]\nadvisor = \"openai\"\nvision = true\nmemory = \"/var/lib/p.mem\"\n\
                      [ase.openai]\n\
                      base_url = \"http://127.0.0.1:9/v1\"\nmodel = \"qwen-vl\"\n\n[log]";
        let config = Config::parse(&text.replacen("[log]", openai, 1), "h.toml").unwrap();
        let server = config.ase.openai.as_ref().unwrap();
        assert_eq!(
            config.ase.memory.as_deref(),
            Some(Path::new("/var/lib/p.mem"))
        );
        assert_eq!(
            (server.model.as_str(), config.ase.vision),
            ("qwen-vl", true)
        );
        assert_eq!(
            Config::parse(&config.to_toml(), "effective").unwrap(),
            config
        );
        let e = error("[log]", "[ase]\nadvisor = \"openai\"\n\n[log]");
        assert_eq!(e.field, "ase.advisor", "{e}");
        let e = error("[log]", "[ase]\nvision = true\n\n[log]");
        assert_eq!(e.field, "ase.vision", "{e}");
        let e = error("[log]", "[ase]\ncaptions = \"vlm\"\n\n[log]");
        assert_eq!(e.field, "ase.captions", "{e}");
        assert!(e.to_string().starts_with("h.toml: "), "{e}");
        let e = error("[log]", "[ase]\ncaptions = \"gpt\"\n\n[log]");
        assert!(e.field.starts_with("ase.captions"), "{e}");
        let bad_url = openai.replace("http://127.0.0.1:9/v1", "ftp://x");
        let e = error("[log]", &bad_url);
        assert!(
            e.field == "ase.openai" && e.message.contains("ftp://x"),
            "{e}"
        );
    }

    /// Profile `name` armed at start with its line `from` replaced by each of `ok` (which
    /// must load) and each of `bad` (refused at `safety.arm_at_start`, naming `key`).
    fn arming(name: &str, from: &str, ok: &[&str], bad: &[&str], key: &str) {
        let (text, _) = profile(name);
        assert!(text.contains(from), "{from}");
        let armed = |to: &str| {
            let edited = text.replacen(from, to, 1).replacen(
                "arm_at_start = false",
                "arm_at_start = true",
                1,
            );
            Config::parse(&edited, "x.toml")
        };
        for to in ok {
            armed(to).unwrap_or_else(|e| panic!("{to}: {e}"));
        }
        for to in bad {
            let e = armed(to).unwrap_err();
            assert_eq!(e.field, "safety.arm_at_start", "{to}: {e}");
            assert!(e.message.contains("come back armed"), "{to}: {e}");
            assert!(e.message.contains(key), "{to}: {e}");
            let line = line_of(&text, "arm_at_start = false");
            assert_eq!(e.line, Some(line), "{to}: {e}");
        }
    }

    #[test]
    fn arm_at_start_is_refused_unless_the_base_is_on_a_virtual_bus_here() {
        let bus = "bus = \"can_agilex\"";
        let ok = [
            "bus = \"vcan0\"",
            "bus = \"vcan1\"",
            "bus = \"udp://127.0.0.1:20000,127.0.0.1:20001\"",
            "bus = \"udp://[::1]:20000,[::1]:20001\"",
        ];
        let bad = [
            bus,
            "bus = \"can0\"",
            "bus = \"udp://127.0.0.1:20000,192.168.1.20:20000\"",
            "bus = \"udp://0.0.0.0:20000,127.0.0.1:20001\"",
        ];
        arming("hunter2.toml", bus, &ok, &bad, "base.bus");
        let address = "address = \"serial:/dev/ttyFC0:921600\"";
        let ok = [
            "address = \"udpin:127.0.0.1:14551\"",
            "address = \"udpout:127.0.0.2:14551\"",
            "address = \"tcpout:localhost:5760\"",
            "address = \"tcpout:[::1]:5760\"",
        ];
        let bad = [
            address,
            "address = \"udpin:0.0.0.0:14551\"",
            "address = \"udpout:10.0.0.7:14551\"",
            "address = \"tcpin:127.0.0.1:5760\"",
        ];
        arming("ardupilot-rover.toml", address, &ok, &bad, "base.address");
    }

    #[test]
    fn the_perception_source_is_required_and_names_a_sender() {
        let (text, _) = profile("hunter2.toml");
        let config = Config::parse(&text, "h.toml").unwrap();
        assert_eq!(
            config.perception.source,
            Some("127.0.0.1:0".parse().unwrap())
        );
        let line = text.lines().find(|l| l.starts_with("source = ")).unwrap();
        let e = error(line, "");
        assert_eq!(e.field, "perception.source", "{e}");
        assert!(e.message.contains("forge the robot's pose"), "{e}");
        let e = error(line, "source = \"0.0.0.0:20011\"");
        assert_eq!(e.field, "perception.source", "{e}");
        assert_eq!(e.line, Some(line_of(&text, "source = ")), "{e}");
    }

    #[test]
    fn the_parameter_state_is_off_unless_a_file_is_configured() {
        let (text, _) = profile("hunter2.toml");
        let config = Config::parse(&text, "h.toml").unwrap();
        assert_eq!(config.params, ParamsConfig::default());
        let table =
            "[params]\nstate_file = \"/var/lib/serpd/params.parm\"\npersist = true\n\n[log]";
        let config = Config::parse(&text.replacen("[log]", table, 1), "h.toml").unwrap();
        assert_eq!(
            config.params.state_file.as_deref(),
            Some(Path::new("/var/lib/serpd/params.parm"))
        );
        assert!(config.params.persist);
        assert_eq!(
            Config::parse(&config.to_toml(), "effective").unwrap(),
            config
        );
        let e = error("[log]", "[params]\npersist = true\n\n[log]");
        assert_eq!(e.field, "params.persist", "{e}");
        assert!(e.message.contains("needs params.state_file"), "{e}");
        let e = error("[log]", "[params]\nstate_file = \"/\"\n\n[log]");
        assert_eq!(e.field, "params.state_file", "{e}");
        let e = error("[log]", "[params]\nstatefile = \"x\"\n\n[log]");
        assert!(e.message.contains("statefile"), "{e}");
    }

    #[test]
    fn gcot_is_off_unless_configured_and_its_values_are_checked() {
        let (text, _) = profile("hunter2.toml");
        assert_eq!(Config::parse(&text, "h.toml").unwrap().gcot, None);
        let table = "[gcot]\nurl = \"http://10.0.0.2:8080\"\ntoken_env = \"GCOT_TOKEN\"\n\n[log]";
        let config = Config::parse(&text.replacen("[log]", table, 1), "h.toml").unwrap();
        let gcot = config.gcot.clone().unwrap();
        assert_eq!(gcot.url, "http://10.0.0.2:8080");
        assert_eq!(gcot.token_env.as_deref(), Some("GCOT_TOKEN"));
        assert_eq!((gcot.timeout_s, gcot.retries), (10.0, 2), "defaults");
        assert_eq!(
            Config::parse(&config.to_toml(), "effective").unwrap(),
            config
        );
        for (bad, key) in [
            ("url = \"10.0.0.2:8080\"", "gcot.url"),
            ("url = \"http://x\"\ntimeout_s = 0", "gcot.timeout_s"),
            ("url = \"http://x\"\nretries = 11", "gcot.retries"),
            ("url = \"http://x\"\ntoken_env = \" \"", "gcot.token_env"),
        ] {
            let edited = text.replacen("[log]", &format!("[gcot]\n{bad}\n\n[log]"), 1);
            let e = Config::parse(&edited, "h.toml").unwrap_err();
            assert_eq!(e.field, key, "{bad}: {e}");
            let leaf = key.trim_start_matches("gcot.");
            let line = edited
                .lines()
                .position(|l| l.starts_with(leaf))
                .map(|i| i + 1);
            assert_eq!(e.line, line, "{bad}: {e}");
        }
        let e = error("[log]", "[gcot]\nurl = \"http://x\"\ntimeout = 3\n\n[log]");
        assert!(e.message.contains("timeout"), "{e}");
    }

    #[test]
    fn the_memory_embeds_with_the_hash_embedder_unless_minilm_is_built_and_asked_for() {
        let (text, _) = profile("hunter2.toml");
        let config = Config::parse(&text, "h.toml").unwrap();
        assert_eq!(config.ase.embedder, EmbedderKind::Hash);
        assert_eq!(config.ase.recall_similarity, 0.8);
        let minilm = "[ase]\nembedder = \"minilm\"\nminilm_dir = \"/m\"\n\
                      recall_similarity = 0.985\n\n[log]";
        let parsed = Config::parse(&text.replacen("[log]", minilm, 1), "h.toml");
        if cfg!(feature = "minilm") {
            let config = parsed.unwrap();
            assert_eq!(config.ase.embedder, EmbedderKind::Minilm);
            assert_eq!(config.ase.minilm_dir.as_deref(), Some(Path::new("/m")));
            assert_eq!(config.ase.recall_similarity, 0.985);
        } else {
            let e = parsed.unwrap_err();
            assert_eq!(e.field, "ase.embedder", "{e}");
            assert!(e.message.contains("--features minilm"), "{e}");
        }
        for bad in ["0", "1.5", "nan"] {
            let e = error(
                "[log]",
                &format!("[ase]\nrecall_similarity = {bad}\n\n[log]"),
            );
            assert_eq!(e.field, "ase.recall_similarity", "{bad}: {e}");
        }
        let e = error("[log]", "[ase]\nembedder = \"bert\"\n\n[log]");
        assert!(e.field.starts_with("ase.embedder"), "{e}");
    }
}
