//! `serp-gcot`: the GCOT global-replanning service and its bench.
//!
//! - `serp-gcot serve --graph PATH --listen 127.0.0.1:8471`: `POST /v1/plan`,
//!   `GET /healthz` over the scene graph at PATH (a hierarchical JSON file, or a HOV-SG
//!   export directory).
//!   With `--state FILE` the graph's updates from feedback are kept in FILE and replayed
//!   at the next start.
//! - `serp-gcot state list|clear --state FILE`: what FILE keeps, one line per update; or
//!   empty it (refused while a server has it open).
//! - `serp-gcot bench --suite gcot/suite --out DIR`: GCOT against SayPlan on the task
//!   suite; prints a markdown table and writes `bench.md` and `bench.json`.
//!
//! Both use the offline reasoner unless `--model` names a chat model on an
//! OpenAI-compatible server, and the hashing embedder unless `--embedder minilm`.

use std::fmt;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

use clap::{Args, Parser, Subcommand, ValueEnum};
use serp_embed::{HashEmbedder, TextEmbedder};
use serp_gcot::bench::{Bench, Progress, by_house, house_markdown, markdown, summarise};
use serp_gcot::service::{ServiceSettings, serve};
use serp_gcot::suite::{Split, Variant, load_suite};
use serp_gcot::{
    DEFAULT_TOUCH_TOLERANCE, Engine, EngineSettings, Limits, ModelReasoner, OfflineReasoner,
    Reasoner, SceneGraph, StateFile, TokenCounter, load_hovsg, load_json,
};
use serp_gcot::{MeaningRule, calibrate};
use serp_gcot_api::Method;
use serp_llm::{OpenAiClient, OpenAiSettings};

#[derive(Parser)]
#[command(
    name = "serp-gcot",
    version,
    about = "GCOT global replanning over scene graphs"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve POST /v1/plan and GET /healthz.
    ///
    /// Under load: a new connection must send complete request headers within
    /// --header-timeout-s, a keep-alive one its next request's within --idle-timeout-s of
    /// its last reply, else it is closed; a request body must arrive within
    /// --body-timeout-s of its headers, else 408 `request_timeout` and the connection is
    /// closed. At most --max-connections are open: a newcomer beyond that closes the
    /// connection that has waited longest for headers (never one busy with a request; when
    /// all are busy it waits for one). Accept errors (no file descriptor left) back off
    /// 100 ms and are logged at most once a second.
    Serve(ServeArgs),
    /// List or clear the graph updates a `serve --state FILE` keeps.
    #[command(subcommand)]
    State(StateCommand),
    /// Run GCOT and SayPlan on the task suite.
    Bench(BenchArgs),
}

#[derive(Subcommand)]
enum StateCommand {
    /// Print one line per kept update (unix time [s], kind, ids, session), then any
    /// damaged byte ranges. Reads without locking: works beside a running server.
    List(StateFileArg),
    /// Empty the file, so the next start serves the graph as loaded. Refused while a
    /// server has the file open.
    Clear(StateFileArg),
}

#[derive(Args)]
struct StateFileArg {
    /// The state file.
    #[arg(long)]
    state: PathBuf,
}

/// What both commands plan with.
#[derive(Args)]
struct PlanningArgs {
    /// Text embedder for retrieval.
    #[arg(long, value_enum, default_value_t = EmbedderKind::Hash)]
    embedder: EmbedderKind,
    /// Directory of the MiniLM model files (default: the set-up's cache).
    #[arg(long)]
    minilm_dir: Option<PathBuf>,
    /// Chat model name; without it the offline reasoner answers.
    #[arg(long)]
    model: Option<String>,
    /// OpenAI-compatible API base for --model.
    #[arg(long, default_value = "https://api.openai.com/v1")]
    base_url: String,
    /// Environment variable holding the API key for --model.
    #[arg(long, default_value = "OPENAI_API_KEY")]
    api_key_env: String,
    /// Narrowest passage the robot fits through, metres.
    #[arg(long, default_value_t = 0.6)]
    robot_width: f64,
    /// Most wall time per plan request, seconds.
    #[arg(long, default_value_t = Seconds(Duration::from_secs(30)))]
    timeout_s: Seconds,
}

#[derive(Args)]
struct ServeArgs {
    /// The scene graph: a hierarchical JSON file or a HOV-SG export directory.
    #[arg(long)]
    graph: PathBuf,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:8471")]
    listen: SocketAddr,
    /// Environment variable holding the bearer token clients must send (unset: none).
    #[arg(long)]
    token_env: Option<String>,
    /// Largest request body accepted, bytes.
    #[arg(long, default_value_t = ServiceSettings::default().max_body_bytes)]
    max_body: usize,
    /// Seconds a new connection has to send its first request's complete headers.
    #[arg(long, default_value_t = Seconds(ServiceSettings::default().header_timeout))]
    header_timeout_s: Seconds,
    /// Seconds a request body has, from the end of its headers, to arrive in full.
    #[arg(long, default_value_t = Seconds(ServiceSettings::default().body_timeout))]
    body_timeout_s: Seconds,
    /// Seconds a keep-alive connection has, from a reply, to send its next request's
    /// complete headers.
    #[arg(long, default_value_t = Seconds(ServiceSettings::default().idle_timeout))]
    idle_timeout_s: Seconds,
    /// Most connections open at once.
    #[arg(long, default_value_t = ServiceSettings::default().max_connections)]
    max_connections: usize,
    /// Keep every update feedback makes to the graph in this file (created if missing;
    /// appended and synced before the reply), and replay it onto the graph at start.
    #[arg(long)]
    state: Option<PathBuf>,
    #[command(flatten)]
    planning: PlanningArgs,
}

/// A duration on the command line: a positive, finite number of seconds.
#[derive(Clone, Copy)]
struct Seconds(Duration);

impl FromStr for Seconds {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let seconds: f64 = text
            .trim()
            .parse()
            .map_err(|_| format!("`{text}` is not a number of seconds"))?;
        if seconds <= 0.0 {
            return Err(format!("{text} s: a time limit must be more than 0 s"));
        }
        Duration::try_from_secs_f64(seconds)
            .map(Seconds)
            .map_err(|e| format!("{text} s: {e}"))
    }
}

impl fmt::Display for Seconds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0.as_secs_f64())
    }
}

#[derive(Args)]
struct BenchArgs {
    /// The suite directory (holding houses/ and tasks/).
    #[arg(long, default_value = "gcot/suite")]
    suite: PathBuf,
    /// Where to write bench.md and bench.json.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Which form of the houses to plan over.
    #[arg(long, value_enum, default_value_t = VariantArg::Both)]
    variant: VariantArg,
    /// Instead of the bench: search the offline reasoner's meaning rule on the tuned
    /// split of the label-only houses and print the best rules with their held-out
    /// scores, and the calibrated rule's.
    #[arg(long)]
    calibrate: bool,
    #[command(flatten)]
    planning: PlanningArgs,
}

/// The suite's house forms a bench run plans over.
#[derive(Clone, Copy, ValueEnum)]
enum VariantArg {
    /// Label-only houses (the headline), then annotated ones.
    Both,
    /// Objects with a label, a position and a size only, as builders output them.
    LabelOnly,
    /// Objects with affordances and descriptions too.
    Annotated,
}

impl VariantArg {
    fn variants(self) -> Vec<Variant> {
        match self {
            Self::Both => Variant::ALL.to_vec(),
            Self::LabelOnly => vec![Variant::LabelOnly],
            Self::Annotated => vec![Variant::Annotated],
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum EmbedderKind {
    /// Feature hashing of words and trigrams (always available; not a language model).
    Hash,
    /// all-MiniLM-L6-v2 (needs the `minilm` build feature and the model files).
    Minilm,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let result = match Cli::parse().command {
        Command::Serve(args) => run_serve(args),
        Command::State(StateCommand::List(args)) => list_state(&args.state),
        Command::State(StateCommand::Clear(args)) => clear_state(&args.state),
        Command::Bench(args) => run_bench(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("serp-gcot: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run_serve(args: ServeArgs) -> Result<(), String> {
    // Opened first: a file another server holds fails at once, before any embedding.
    let kept = match &args.state {
        Some(path) => Some(StateFile::open(path).map_err(|e| format!("--state: {e}"))?),
        None => None,
    };
    let graph = load_graph(&args.graph)?;
    let (embedder, reasoner) = planning_parts(&args.planning)?;
    let token = match &args.token_env {
        Some(var) => {
            Some(std::env::var(var).map_err(|_| format!("--token-env: {var} is not set"))?)
        }
        None => None,
    };
    let engine = Engine::new(
        graph,
        embedder,
        reasoner,
        counter(&args.planning),
        engine_settings(&args.planning),
    )
    .map_err(|e| format!("embedding the graph: {e}"))?;
    if let Some((file, kept)) = kept {
        engine
            .keep_state(file, &kept.updates)
            .map_err(|e| format!("--state: re-embedding the replayed graph: {e}"))?;
    }
    let settings = ServiceSettings {
        token,
        max_body_bytes: args.max_body,
        plan_timeout: args
            .planning
            .timeout_s
            .0
            .saturating_add(Duration::from_secs(1)),
        header_timeout: args.header_timeout_s.0,
        body_timeout: args.body_timeout_s.0,
        idle_timeout: args.idle_timeout_s.0,
        max_connections: args.max_connections,
        ..ServiceSettings::default()
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("tokio runtime: {e}"))?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(args.listen)
            .await
            .map_err(|e| format!("--listen {}: {e}", args.listen))?;
        tracing::info!(addr = %args.listen, "serving");
        let shutdown = async {
            let _ = tokio::signal::ctrl_c().await;
        };
        serve(listener, Arc::new(engine), settings, shutdown)
            .await
            .map_err(|e| format!("serving: {e}"))
    })
}

/// `state list`: the updates on stdout, then the skipped ranges.
fn list_state(path: &Path) -> Result<(), String> {
    let kept = StateFile::read(path).map_err(|e| e.to_string())?;
    for update in &kept.updates {
        println!("{update}");
    }
    for skipped in &kept.skipped {
        println!("skipped {skipped}");
    }
    Ok(())
}

/// `state clear`: empties the file, says how many updates it dropped.
fn clear_state(path: &Path) -> Result<(), String> {
    let dropped = StateFile::clear(path).map_err(|e| e.to_string())?;
    eprintln!("{}: cleared {dropped} kept updates", path.display());
    Ok(())
}

fn run_bench(args: BenchArgs) -> Result<(), String> {
    if args.calibrate {
        return run_calibrate(&args);
    }
    let (embedder, reasoner) = planning_parts(&args.planning)?;
    let mut suite = Vec::new();
    for variant in args.variant.variants() {
        suite.extend(load_suite(&args.suite, variant).map_err(|e| e.to_string())?);
    }
    let methods = vec![Method::Gcot, Method::Sayplan];
    let bench = Bench {
        embedder,
        reasoner,
        counter: counter(&args.planning),
        settings: engine_settings(&args.planning),
        methods: methods.clone(),
    };
    let total = suite.iter().map(|h| h.tasks.len()).sum::<usize>() * methods.len();
    let mut progress = Progress::new(total);
    let mut episodes = Vec::new();
    for house in &suite {
        episodes.extend(bench.run_house(house, &mut |e| progress.tick(e))?);
    }
    let summaries = summarise(&episodes, &methods);
    let houses = by_house(&episodes, &methods);
    let table = format!("{}\n{}", markdown(&summaries), house_markdown(&houses));
    let header = format!(
        "{} house graphs, {} episodes; embedder {}, reasoner {}, {}\n\n",
        suite.len(),
        episodes.len(),
        bench.embedder.name(),
        bench.reasoner.name(),
        bench.counter.encoding().name()
    );
    print!("{header}{table}");
    if let Some(out) = args.out {
        std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
        write(&out.join("bench.md"), &format!("{header}{table}"))?;
        let json =
            serde_json::json!({"summaries": summaries, "houses": houses, "episodes": episodes});
        write(&out.join("bench.json"), &format!("{json:#}\n"))?;
    }
    Ok(())
}

fn run_calibrate(args: &BenchArgs) -> Result<(), String> {
    let embedder = embedder(&args.planning)?;
    let reasoner = OfflineReasoner::new(embedder.clone(), Some(args.planning.robot_width));
    let suite = load_suite(&args.suite, Variant::LabelOnly).map_err(|e| e.to_string())?;
    let cases = calibrate::cases(&suite, &reasoner)?;
    let line = |rule: &MeaningRule, what: &str| {
        let (t, tn) = calibrate::score(&cases, Split::Tuned, rule);
        let (h, hn) = calibrate::score(&cases, Split::HeldOut, rule);
        println!(
            "| {what} | {:.2} | {:.1} | {:.2} | {t}/{tn} | {h}/{hn} |",
            rule.min_cosine, rule.min_z, rule.band
        );
    };
    println!(
        "meaning cases on label-only houses; embedder {}\n",
        embedder.name()
    );
    println!("| rule | min cosine | min z | band | tuned | held-out |\n|---|---|---|---|---|---|");
    line(&MeaningRule::for_embedder(embedder.name()), "calibrated");
    for (rule, _) in calibrate::search(&cases, Split::Tuned).iter().take(8) {
        line(rule, "grid");
    }
    Ok(())
}

fn write(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

/// A JSON graph file, or a HOV-SG export directory.
fn load_graph(path: &Path) -> Result<SceneGraph, String> {
    if path.is_dir() {
        load_hovsg(path, DEFAULT_TOUCH_TOLERANCE).map_err(|e| e.to_string())
    } else {
        load_json(path).map_err(|e| e.to_string())
    }
}

type Parts = (Arc<dyn TextEmbedder>, Arc<dyn Reasoner>);

fn planning_parts(args: &PlanningArgs) -> Result<Parts, String> {
    let embedder = embedder(args)?;
    let reasoner: Arc<dyn Reasoner> = match &args.model {
        None => Arc::new(OfflineReasoner::new(
            embedder.clone(),
            Some(args.robot_width),
        )),
        Some(model) => {
            let settings = OpenAiSettings {
                base_url: args.base_url.clone(),
                model: model.clone(),
                api_key_env: args.api_key_env.clone(),
                ..OpenAiSettings::default()
            };
            let client = OpenAiClient::new(&settings).map_err(|e| format!("--model: {e}"))?;
            Arc::new(ModelReasoner::new(client, model.clone()))
        }
    };
    Ok((embedder, reasoner))
}

fn embedder(args: &PlanningArgs) -> Result<Arc<dyn TextEmbedder>, String> {
    match args.embedder {
        EmbedderKind::Hash => Ok(Arc::new(HashEmbedder::default())),
        EmbedderKind::Minilm => minilm(args.minilm_dir.as_deref()),
    }
}

#[cfg(feature = "minilm")]
fn minilm(dir: Option<&Path>) -> Result<Arc<dyn TextEmbedder>, String> {
    let model = match dir {
        Some(dir) => serp_embed::MiniLm::load(dir),
        None => serp_embed::MiniLm::load_default(),
    };
    Ok(Arc::new(model.map_err(|e| format!("MiniLM: {e}"))?))
}

#[cfg(not(feature = "minilm"))]
fn minilm(_dir: Option<&Path>) -> Result<Arc<dyn TextEmbedder>, String> {
    Err("--embedder minilm needs serp-gcot built with --features minilm".to_owned())
}

fn counter(args: &PlanningArgs) -> TokenCounter {
    TokenCounter::for_model(args.model.as_deref().unwrap_or("gpt-4o"))
}

fn engine_settings(args: &PlanningArgs) -> EngineSettings {
    EngineSettings {
        limits: Limits {
            timeout: args.timeout_s.0,
            robot_width: Some(args.robot_width),
            ..Limits::default()
        },
        ..EngineSettings::default()
    }
}
