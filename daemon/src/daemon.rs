//! `serpd run`: reads the parameter state file (`[params]`), starts the base, then the tasks —
//! perception receiver and its silence watch, control loop, navigator, base watcher, operator
//! link, with `[gcot]`
//! the global planner, with `[params] persist` the parameter persister — and runs until
//! SIGINT/SIGTERM or until a task that safety depends on ends. On the way out the base gets a
//! stop frame, then unsaved parameter changes are saved (with `persist`).

use crate::config::AdvisorKind;
use crate::config::{BaseConfig, Config, GcotConfig};
use crate::control::ControlLoop;
use crate::control_socket;
use crate::events::{Events, Severity};
use crate::global_plan;
use crate::navigator::Navigator;
use crate::operator::authority::Policy;
use crate::operator::geo::Origin;
use crate::operator::goals::MapBounds;
use crate::operator::peer::GcsPin;
use crate::operator::telemetry::Scales;
use crate::operator::{self, Identity, Link, LinkConfig, Signing};
use crate::param_memory::ParamMemory;
use crate::param_state::{self, ParamState};
use crate::perception_feed::{self, Gate};
use crate::perception_watch;
use crate::recovery::{AseParts, BoxedAdvisor};
use crate::safety::StopReason;
use crate::state::Shared;
use serp_advisor::{LlmAdvisor, LlmAdvisorSettings, MapView};
use serp_core::ase::OfflineAdvisor;
use serp_core::kinematics::Kinematics;
use serp_core::mpc::RobotModel;
use serp_gcot_api::client::{ClientSettings, GcotClient};
use serp_hal::agilex;
use serp_hal::base::{
    AgileXBase, AgileXConfig, AnyBase, Base, Health, MavlinkBase, MavlinkConfig, RoverSteering,
    Steering,
};
use serp_llm::OpenAiClient;
use serp_mavlink::address::LinkAddress;
use serp_mavlink::key_file;
use std::fmt;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::sync::watch;
use tokio::task::JoinSet;
use tracing::{error, info};

/// Why the daemon could not run.
#[derive(Debug)]
pub enum RunError {
    /// The base did not start (bus missing, start-up refused or timed out).
    Base(String),
    /// A socket could not be opened.
    Io(String),
    /// The configuration was valid TOML but unusable for the planner.
    Setup(String),
    /// A task that safety depends on ended.
    TaskEnded(&'static str),
    /// The parameter state file (`[params] state_file`) is damaged or invalid.
    State(String),
}

impl RunError {
    /// The process exit code: 2 for a state file that needs fixing (like a bad config:
    /// restarting cannot help), else 1.
    pub fn exit_code(&self) -> u8 {
        match self {
            RunError::State(_) => 2,
            _ => 1,
        }
    }
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunError::Base(e) => write!(f, "base: {e}"),
            RunError::Io(e) => write!(f, "{e}"),
            RunError::Setup(e) => write!(f, "setup: {e}"),
            RunError::TaskEnded(what) => write!(f, "the {what} task ended"),
            RunError::State(e) => f.write_str(e),
        }
    }
}

impl std::error::Error for RunError {}

/// Runs the daemon with `config` until SIGINT/SIGTERM or a fatal task end.
pub async fn run(config: Config) -> Result<(), RunError> {
    Daemon::start(config)
        .await?
        .run_until(shutdown_signal())
        .await
}

/// A started daemon: its tasks run until [`Daemon::run_until`] returns.
pub struct Daemon {
    shared: Arc<Shared>,
    base: Arc<AnyBase>,
    tasks: JoinSet<&'static str>,
    /// Ends the control loop and the navigator (they run on threads of their own).
    stop: watch::Sender<bool>,
}

impl Daemon {
    /// Reads the parameter state file (if any), starts the base, then every task.
    pub async fn start(config: Config) -> Result<Daemon, RunError> {
        let restored = param_state::restore(&config).map_err(|e| RunError::State(e.to_string()))?;
        restored.log();
        let robot = config
            .vehicle
            .robot_model()
            .map_err(|e| RunError::Setup(e.to_string()))?;
        let listen = config.perception.listen;
        let feed = UdpSocket::bind(listen)
            .await
            .map_err(|e| RunError::Io(format!("perception.listen {listen}: {e}")))?;
        let source = config
            .perception
            .source
            .ok_or_else(|| RunError::Setup("perception.source is not set".into()))?;
        let stale_after = Duration::from_secs_f64(config.perception.stale_after);
        let gate = Gate::new(source, stale_after);
        let base = Arc::new(start_base(&config).await?);
        info!(robot = %config.robot_id, "base ready");
        let (events, events_rx) = Events::new(256);
        let shared = Shared::new(
            config.robot_id.clone(),
            config.hash(),
            restored.params,
            config.safety.arm_at_start,
            events,
        );
        let shared = Arc::new(shared.with_param_state(ParamState::configured(&config.params)));
        let advisor = advisor(&config, &robot)?;
        let gcot = config.gcot.as_ref().map(gcot_client).transpose()?;
        let memory = match &config.ase.memory {
            Some(path) => Some(
                ParamMemory::configured(path, &config.robot_id, &config.ase, &robot.footprint)
                    .map_err(|e| RunError::Setup(format!("ase.memory: {e}")))?,
            ),
            None => None,
        };
        let control = ControlLoop::new(
            shared.clone(),
            base.clone(),
            robot,
            config.control,
            config.perception.clone(),
            AseParts { advisor, memory },
        )
        .map_err(RunError::Setup)?;
        let navigator = Navigator::new(
            shared.clone(),
            &config.map,
            &config.vehicle,
            config.perception.range,
            config.control.replan_period,
        )
        .map_err(|e| RunError::Setup(format!("map: {e}")))?;
        let link = Link::open(link_config(&config)?, shared.clone(), base.clone())
            .await
            .map_err(|e| RunError::Io(format!("operator.link {}: {e}", config.operator.link)))?;
        let socket = control_socket::bind(&config.control_socket)
            .await
            .map_err(|e| {
                RunError::Io(format!(
                    "control_socket {}: {e}",
                    config.control_socket.display()
                ))
            })?;
        let mut tasks = JoinSet::new();
        let (s, health) = (shared.clone(), base.health());
        tasks.spawn(async move {
            control_socket::serve(socket, s, health).await;
            "control socket"
        });
        let (stop, stopped) = watch::channel(false);
        let halt = stopped.clone();
        tasks.spawn_blocking(move || on_own_thread("control loop", control.run(halt)));
        tasks.spawn_blocking(move || on_own_thread("navigator", navigator.run(stopped)));
        tasks.spawn(perception(feed, shared.clone(), gate));
        let s = shared.clone();
        tasks.spawn(async move {
            perception_watch::run(s, stale_after).await;
            "perception watch"
        });
        if let Some(client) = gcot {
            let s = shared.clone();
            tasks.spawn(async move {
                global_plan::run(s, Arc::new(client)).await;
                "global planner"
            });
        }
        tasks.spawn(watch_base(shared.clone(), base.clone()));
        if config.params.persist {
            let s = shared.clone();
            tasks.spawn(async move {
                param_state::persist(s).await;
                "parameter persister"
            });
        }
        tasks.spawn(async move {
            if let Err(e) = operator::run(Arc::new(link), events_rx).await {
                error!(error = %e, "operator link failed");
            }
            "operator link"
        });
        shared
            .events
            .emit(Severity::Info, format_args!("serpd {} up", config.robot_id));
        Ok(Daemon {
            shared,
            base,
            tasks,
            stop,
        })
    }

    /// The state the tasks share (to set goals, read status, arm — as the operator would).
    pub fn shared(&self) -> &Arc<Shared> {
        &self.shared
    }

    /// Runs until `stop` completes or a task ends (an error), then stops the base.
    pub async fn run_until(mut self, stop: impl Future<Output = ()>) -> Result<(), RunError> {
        let outcome = tokio::select! {
            ended = self.tasks.join_next() => {
                let what = ended.map_or("unknown", |r| r.unwrap_or("panicked"));
                Err(RunError::TaskEnded(what))
            }
            () = stop => Ok(()),
        };
        let _ = self
            .shared
            .safety
            .kill(&*self.base, StopReason::Shutdown)
            .await;
        info!("base stopped; exiting");
        let _ = self.stop.send(true);
        self.tasks.abort_all();
        while self.tasks.join_next().await.is_some() {}
        param_state::flush(&self.shared).await;
        outcome
    }
}

/// Runs `task` on the calling (blocking-pool) thread with a runtime of its own: the control
/// loop's and the navigator's compute then never occupies the workers that carry the operator
/// link, so a kill datagram is read at once. Returns `name` when the task ends.
fn on_own_thread(name: &'static str, task: impl Future<Output = ()>) -> &'static str {
    match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(runtime) => runtime.block_on(task),
        Err(e) => error!(error = %e, "cannot start the {name} runtime"),
    }
    name
}

async fn perception(socket: UdpSocket, shared: Arc<Shared>, gate: Gate) -> &'static str {
    perception_feed::receive(socket, shared, gate).await;
    "perception feed"
}

/// Latches a stop on every base health change out of `Ready`, and reports every change.
async fn watch_base<B: Base>(shared: Arc<Shared>, base: Arc<B>) -> &'static str {
    let mut health = base.health();
    let mut last = *health.borrow_and_update();
    while health.changed().await.is_ok() {
        let now = *health.borrow_and_update();
        if now == last {
            continue;
        }
        if now == Health::Ready {
            shared.events.emit(
                Severity::Notice,
                format_args!("base ready again: arm to drive"),
            );
        } else {
            shared
                .events
                .emit(Severity::Critical, format_args!("base: {now}: stopped"));
            let _ = shared.safety.kill(&*base, StopReason::Base(now)).await;
        }
        last = now;
    }
    "base watcher"
}

async fn shutdown_signal() {
    let ctrl_c = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(s) => s,
                Err(_) => return std::future::pending().await,
            };
        tokio::select! {
            _ = ctrl_c => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    let _ = ctrl_c.await;
}

/// The operator link `[operator]` describes, with its signing key read from its file.
fn link_config(config: &Config) -> Result<LinkConfig, RunError> {
    let op = &config.operator;
    let setup = |key: &str, e: String| RunError::Setup(format!("operator.{key}: {e}"));
    let is_vehicle = matches!(config.base, BaseConfig::Agilex { .. });
    let signing = match &op.signing_key {
        Some(file) => Some(Signing {
            key: key_file::load(file).map_err(|e| setup("signing_key", e.to_string()))?,
            file: file.clone(),
        }),
        None => None,
    };
    Ok(LinkConfig {
        address: LinkAddress::parse(&op.link).map_err(|e| setup("link", e))?,
        gcs_address: op
            .gcs_address
            .as_deref()
            .map(GcsPin::parse)
            .transpose()
            .map_err(|e| setup("gcs_address", e))?,
        identity: Identity::for_base(op.system_id, is_vehicle),
        fs_gcs_timeout: op.fs_gcs_timeout,
        scales: Scales {
            max_speed: config.vehicle.max_speed,
            tick_period_ms: 1e3 / config.control.rate,
        },
        signing,
        policy: Policy {
            accept_unsigned_kill: op.accept_unsigned_kill,
        },
        origin: op
            .origin
            .map(Origin::new)
            .transpose()
            .map_err(|e| setup("origin", e))?,
        map: MapBounds {
            origin: config.map.origin,
            size: config.map.size,
        },
    })
}

/// The IL advisor the configuration names.
fn advisor(config: &Config, robot: &RobotModel) -> Result<BoxedAdvisor, RunError> {
    let ase = &config.ase;
    let Some(openai) = ase
        .openai
        .as_ref()
        .filter(|_| ase.advisor == AdvisorKind::Openai)
    else {
        return Ok(Box::new(OfflineAdvisor));
    };
    let client =
        OpenAiClient::new(openai).map_err(|e| RunError::Setup(format!("ase.openai: {e}")))?;
    let settings = LlmAdvisorSettings {
        vision: ase.vision.then(|| MapView::new(robot.footprint.clone())),
        ..LlmAdvisorSettings::default()
    };
    info!(model = %openai.model, url = %openai.base_url, vision = ase.vision, "ASE advisor: OpenAI-compatible");
    Ok(Box::new(LlmAdvisor::new(client, settings)))
}

/// The GCOT client `[gcot]` describes, with the token from its environment variable.
fn gcot_client(gcot: &GcotConfig) -> Result<GcotClient, RunError> {
    let token = match &gcot.token_env {
        Some(var) => Some(std::env::var(var).map_err(|_| {
            RunError::Setup(format!("gcot.token_env: ${var} is not set (or not UTF-8)"))
        })?),
        None => None,
    };
    let timeout = Duration::try_from_secs_f64(gcot.timeout_s)
        .map_err(|e| RunError::Setup(format!("gcot.timeout_s = {}: {e}", gcot.timeout_s)))?;
    let settings = ClientSettings {
        base_url: gcot.url.clone(),
        token,
        timeout,
        retries: gcot.retries,
        backoff: GCOT_BACKOFF,
    };
    let client = GcotClient::new(settings).map_err(|e| RunError::Setup(format!("gcot: {e}")))?;
    info!(url = %gcot.url, "global replanning: GCOT");
    Ok(client)
}

/// Wait before the first retry of a GCOT request (doubled for each further one).
const GCOT_BACKOFF: Duration = Duration::from_millis(500);

/// Opens the bus and runs the driver's start-up sequence.
async fn start_base(config: &Config) -> Result<AnyBase, RunError> {
    let v = &config.vehicle;
    match &config.base {
        BaseConfig::Agilex {
            bus,
            feedback_timeout,
            startup_timeout,
        } => {
            let transport = serp_hal::can::open(bus)
                .await
                .map_err(|e| RunError::Base(format!("base.bus {bus}: {e}")))?;
            let steering = match v.kinematics {
                Kinematics::Bicycle { wheelbase } => Steering::Ackermann {
                    wheelbase,
                    track: v.track,
                    max_inner: agilex::inner_from_centre(v.max_steer, wheelbase, v.track),
                },
                Kinematics::DiffDrive => Steering::Diff,
            };
            let driver = AgileXConfig {
                steering,
                feedback_timeout: Duration::from_secs_f64(*feedback_timeout),
                startup_timeout: Duration::from_secs_f64(*startup_timeout),
                ..AgileXConfig::hunter2()
            };
            AgileXBase::start(Arc::new(transport), driver)
                .await
                .map(AnyBase::AgileX)
                .map_err(|e| RunError::Base(e.to_string()))
        }
        BaseConfig::Mavlink {
            address,
            startup_timeout,
        } => {
            let steering = match v.kinematics {
                Kinematics::Bicycle { wheelbase } => RoverSteering::Bicycle {
                    wheelbase,
                    max_steer: v.max_steer,
                },
                Kinematics::DiffDrive => RoverSteering::Skid,
            };
            let driver = MavlinkConfig {
                system_id: config.operator.system_id,
                startup_timeout: Duration::from_secs_f64(*startup_timeout),
                ..MavlinkConfig::new(steering)
            };
            MavlinkBase::start(address, driver)
                .await
                .map(AnyBase::Mavlink)
                .map_err(|e| RunError::Base(e.to_string()))
        }
    }
}
