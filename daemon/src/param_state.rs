//! Live parameters kept across restarts (`[params]`), as ArduPilot keeps its own.
//!
//! The state file (`[params] state_file`) is a `.parm` dump with its end line
//! ([`crate::dump`]), written atomically. It is written on request (`serpd params save`, the
//! control socket's `save_params`) and, with `persist = true`, after every applied change —
//! PARAM_SET, `set_params`, `params load`, ASE's adaptations: they all go through
//! [`ParamStore::update`](crate::state::ParamStore::update), whose version [`persist`]
//! watches. A burst of changes is saved once: at most one save a [`PERSIST_PERIOD`], the
//! writes on the blocking pool, so neither the control loop nor the operator link waits for
//! a disk. A daemon that stops saves what changed since the last save.
//!
//! At start ([`restore`]) the state file, if there, is read over the config's `[mpc]` —
//! restart-scope parameters included: it is a start. It must be a whole, valid dump (end
//! line required): a damaged or invalid one stops the start with the file and the line,
//! never silently ignored. A missing file is fine (the config's values, logged).

use crate::config::{Config, ParamsConfig};
use crate::dump::{self, DumpError, DumpInfo, EndCheck, Problem};
use crate::events::Severity;
use crate::state::{Shared, lock};
use serde::Serialize;
use serp_core::params::{ParamId, PlannerParams, TABLE};
use std::fmt::{self, Write as _};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime};
use tokio::time::Instant;
use tracing::{info, warn};

/// Least time between two saves of [`persist`].
pub const PERSIST_PERIOD: Duration = Duration::from_secs(1);
/// After a failed save [`persist`] tries again this soon, changed or not.
const RETRY_AFTER: Duration = Duration::from_secs(10);

/// The parameters a daemon starts with, and where they came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Restored {
    /// The parameters to start with.
    pub params: PlannerParams,
    /// Where they came from.
    pub origin: Origin,
}

/// Where the starting parameters came from.
#[derive(Clone, Debug, PartialEq)]
pub enum Origin {
    /// No `[params] state_file`: the config's `[mpc]`.
    Config,
    /// The state file is not there (yet): the config's `[mpc]`.
    Missing(PathBuf),
    /// The state file's values over `[mpc]`.
    StateFile {
        /// The state file.
        file: PathBuf,
        /// How many values it gave.
        values: usize,
        /// The parameters whose value differs from `[mpc]`: (parameter, `[mpc]`'s value, the
        /// file's value).
        differ: Vec<(ParamId, f64, f64)>,
    },
}

/// A state file that stops the start: unreadable, damaged or invalid.
#[derive(Debug)]
pub struct StateFileError(pub DumpError);

impl fmt::Display for StateFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "params.state_file: {} (serpd does not start on parameters it cannot trust: \
             repair the file, or remove it to start from [mpc])",
            self.0
        )
    }
}

impl std::error::Error for StateFileError {}

/// The parameters to start `config`'s daemon with: its `[mpc]`, with the state file's
/// values over them when there is one (see the module doc).
pub fn restore(config: &Config) -> Result<Restored, StateFileError> {
    let base = config.mpc;
    let Some(file) = &config.params.state_file else {
        return Ok(Restored {
            params: base,
            origin: Origin::Config,
        });
    };
    let values = match dump::load(file, &base, EndCheck::Required) {
        Ok(values) => values,
        Err(e) if is_missing(&e) => {
            return Ok(Restored {
                params: base,
                origin: Origin::Missing(file.clone()),
            });
        }
        Err(e) => return Err(StateFileError(e)),
    };
    let params = dump::apply(&base, &values).map_err(|e| {
        StateFileError(DumpError {
            file: file.display().to_string(),
            at: dump::Place::File,
            problem: Problem::Param(e),
        })
    })?;
    let differ = TABLE
        .iter()
        .filter(|s| base.get(s.id) != params.get(s.id))
        .map(|s| (s.id, base.get(s.id), params.get(s.id)))
        .collect();
    Ok(Restored {
        params,
        origin: Origin::StateFile {
            file: file.clone(),
            values: values.len(),
            differ,
        },
    })
}

/// Whether `e` says the file is not there.
fn is_missing(e: &DumpError) -> bool {
    matches!(&e.problem, Problem::Io { source, .. } if source.kind() == io::ErrorKind::NotFound)
}

impl Restored {
    /// Logs where the parameters came from.
    pub fn log(&self) {
        match &self.origin {
            Origin::Config => {}
            Origin::Missing(file) => info!(
                file = %file.display(),
                "params: no state file yet; starting with the config's [mpc]"
            ),
            Origin::StateFile {
                file,
                values,
                differ,
            } => info!(
                file = %file.display(),
                values,
                differ = differ.len(),
                "params: the state file's values over the config's [mpc]"
            ),
        }
    }

    /// Comment lines for `serpd check`: which values come from the state file.
    pub fn describe(&self) -> String {
        let mut text = String::new();
        match &self.origin {
            Origin::Config => {}
            Origin::Missing(file) => {
                let _ = writeln!(
                    text,
                    "# [params] state_file {}: not there (yet); a start uses [mpc] above",
                    file.display()
                );
            }
            Origin::StateFile {
                file,
                values,
                differ,
            } => {
                let _ = writeln!(
                    text,
                    "# [params] state_file {}: a start reads its {values} values over [mpc] \
                     above; {} differ:",
                    file.display(),
                    differ.len()
                );
                for (id, config, state) in differ {
                    let spec = id.spec();
                    let _ = writeln!(
                        text,
                        "#   mpc.{} = {state}  (state file, {}; [mpc]: {config})",
                        spec.key, spec.name
                    );
                }
            }
        }
        text
    }
}

/// What has been saved so far (the control socket's `status` shows it).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Saved {
    /// The parameter version last saved; `None` before the first save.
    pub version: Option<u64>,
    /// Saves made.
    pub saves: u64,
    /// Why the last save failed, if it did.
    pub last_error: Option<String>,
}

/// Where the live parameters are kept, and what was saved.
#[derive(Debug)]
pub struct ParamState {
    file: PathBuf,
    persist: bool,
    /// Held for the whole of a save, so saves never interleave and the last one has the
    /// newest values.
    writing: Mutex<()>,
    /// Updated after each save; never held across one, so `status` does not wait for a disk.
    saved: Mutex<Saved>,
}

/// The status report of a [`ParamState`].
#[derive(Debug, Serialize)]
pub struct StateReport {
    /// The state file.
    pub file: PathBuf,
    /// Whether every change is saved.
    pub persist: bool,
    /// What was saved.
    #[serde(flatten)]
    pub saved: Saved,
}

impl ParamState {
    /// The state `config` describes; `None` without a state file.
    pub fn configured(config: &ParamsConfig) -> Option<ParamState> {
        config.state_file.as_ref().map(|file| ParamState {
            file: file.clone(),
            persist: config.persist,
            writing: Mutex::new(()),
            saved: Mutex::new(Saved::default()),
        })
    }

    /// The state file.
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// Whether every change is to be saved (`persist = true`).
    pub fn persists(&self) -> bool {
        self.persist
    }

    /// The file, the policy and what was saved.
    pub fn report(&self) -> StateReport {
        StateReport {
            file: self.file.clone(),
            persist: self.persist,
            saved: lock(&self.saved).clone(),
        }
    }

    /// Writes `shared`'s live parameters to the state file (a checked `.parm`, atomically)
    /// and returns the version saved. Blocks for the write and the fsyncs: call it off the
    /// async workers.
    pub fn save(&self, shared: &Shared) -> Result<u64, DumpError> {
        let _writing = lock(&self.writing);
        // The version first: the values read after it are at least that new.
        let version = shared.params.version();
        let params = shared.params.get();
        let history = serde_json::to_value(shared.ase.episodes()).unwrap_or_default();
        let info = DumpInfo {
            robot_id: &shared.robot_id,
            time: SystemTime::now(),
            config_hash: shared.config_hash,
            ase_history: &history,
        };
        let written = dump::write_atomic(&self.file, dump::to_parm(&params, &info).as_bytes());
        let mut saved = lock(&self.saved);
        match &written {
            Ok(()) => {
                saved.version = Some(version);
                saved.saves += 1;
                saved.last_error = None;
            }
            Err(e) => saved.last_error = Some(e.to_string()),
        }
        written.map(|()| version)
    }

    /// Whether the live parameters changed since the last save (or were never saved).
    fn unsaved(&self, shared: &Shared) -> bool {
        lock(&self.saved).version != Some(shared.params.version())
    }
}

/// Saves `shared`'s parameters on the blocking pool; the outcome is logged and a failure is
/// an event. Returns whether it saved.
async fn save_off_thread(shared: &Arc<Shared>) -> bool {
    let s = shared.clone();
    let outcome = tokio::task::spawn_blocking(move || {
        s.param_state
            .as_ref()
            .map(|state| (state.file().to_owned(), state.save(&s)))
    })
    .await;
    match outcome {
        Ok(Some((_, Ok(_)))) | Ok(None) => true,
        Ok(Some((file, Err(e)))) => {
            warn!(error = %e, "params: saving the live parameters failed");
            shared.events.emit(
                Severity::Warning,
                format_args!("params not saved to {}: {}", file.display(), e.problem),
            );
            false
        }
        Err(e) => {
            warn!(error = %e, "params: the save task failed");
            false
        }
    }
}

/// With `persist = true`: saves the live parameters after every change, at most once a
/// [`PERSIST_PERIOD`] (a burst is one save), retrying a failed save after [`RETRY_AFTER`].
/// Runs as long as the daemon; returns at once without a persisting state.
pub async fn persist(shared: Arc<Shared>) {
    if !shared
        .param_state
        .as_ref()
        .is_some_and(ParamState::persists)
    {
        return;
    }
    let mut changes = shared.params.subscribe();
    // Version 0 is what the daemon started with; anything newer is a change to save.
    let mut pending = *changes.borrow_and_update() != 0;
    let mut last_save: Option<Instant> = None;
    let mut failed = false;
    loop {
        let changed = if pending {
            true
        } else if failed {
            tokio::select! {
                changed = changes.changed() => changed.is_ok(),
                () = tokio::time::sleep(RETRY_AFTER) => true,
            }
        } else {
            changes.changed().await.is_ok()
        };
        if !changed {
            return;
        }
        pending = false;
        if let Some(at) = last_save {
            tokio::time::sleep_until(at + PERSIST_PERIOD).await;
        }
        // Changes from here on wake the next round.
        changes.borrow_and_update();
        last_save = Some(Instant::now());
        failed = !save_off_thread(&shared).await;
    }
}

/// With `persist = true`, saves what changed since the last save (the daemon is stopping).
pub async fn flush(shared: &Arc<Shared>) {
    let pending = shared
        .param_state
        .as_ref()
        .is_some_and(|s| s.persists() && s.unsaved(shared));
    if pending {
        save_off_thread(shared).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::SIM_CONFIG;
    use crate::events::Events;

    /// A daemon's shared state keeping its parameters in `file`, with sim.toml's
    /// configuration; the directory goes with `_dir` (bind it, or it goes at once).
    struct Fixture {
        _dir: tempfile::TempDir,
        file: PathBuf,
        config: Config,
        shared: Arc<Shared>,
    }

    /// A [`Fixture`] whose state file is `name` in a fresh directory.
    fn fixture(name: &str, persist: bool) -> Fixture {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join(name);
        let mut config = Config::parse(SIM_CONFIG, "sim.toml").unwrap();
        config.params = ParamsConfig {
            state_file: Some(file.clone()),
            persist,
        };
        let (events, _rx) = Events::new(16);
        let shared = Shared::new("r".into(), 7, config.mpc, false, events)
            .with_param_state(ParamState::configured(&config.params));
        Fixture {
            _dir: dir,
            file,
            config,
            shared: Arc::new(shared),
        }
    }

    #[test]
    fn a_start_takes_the_config_s_values_without_a_state_file() {
        let Fixture {
            _dir,
            file,
            mut config,
            ..
        } = fixture("p.parm", false);
        let restored = restore(&config).unwrap();
        assert_eq!(restored.params, config.mpc);
        assert_eq!(restored.origin, Origin::Missing(file), "missing is fine");
        assert!(restored.describe().contains("not there (yet)"));
        config.params = ParamsConfig::default();
        assert_eq!(restore(&config).unwrap().origin, Origin::Config);
    }

    #[test]
    fn a_saved_state_is_restored_over_the_config_restart_scope_included() {
        let Fixture {
            file,
            config,
            shared,
            _dir,
        } = fixture("p.parm", false);
        shared.params.update(|p| p.set(ParamId::Eta, 1.75)).unwrap();
        assert_eq!(
            shared.param_state.as_ref().unwrap().save(&shared).unwrap(),
            1
        );
        // A restart-scope value, as a state file may carry (the MPC is sized at start).
        let mut params = shared.params.get();
        params.set(ParamId::Horizon, 12.0).unwrap();
        let text = std::fs::read_to_string(&file).unwrap();
        assert!(text.contains("\nMPC_ETA          1.75\n"), "{text}");
        let info = DumpInfo {
            robot_id: "r",
            time: SystemTime::now(),
            config_hash: 7,
            ase_history: &serde_json::Value::Null,
        };
        dump::write_atomic(&file, dump::to_parm(&params, &info).as_bytes()).unwrap();
        let restored = restore(&config).unwrap();
        assert_eq!(restored.params, params);
        let Origin::StateFile { values, differ, .. } = &restored.origin else {
            panic!("{:?}", restored.origin)
        };
        assert_eq!(*values, TABLE.len());
        assert_eq!(
            differ,
            &[(ParamId::Eta, 1.0, 1.75), (ParamId::Horizon, 10.0, 12.0)]
        );
        let described = restored.describe();
        assert!(described.contains("2 differ"), "{described}");
        assert!(
            described.contains("#   mpc.eta = 1.75  (state file, MPC_ETA; [mpc]: 1)"),
            "{described}"
        );
    }

    #[test]
    fn a_damaged_or_invalid_state_file_stops_the_start_naming_file_and_line() {
        let Fixture {
            file,
            config,
            shared,
            _dir,
        } = fixture("p.parm", false);
        shared.param_state.as_ref().unwrap().save(&shared).unwrap();
        let text = std::fs::read_to_string(&file).unwrap();
        let cut = &text[..text.len() / 2];
        std::fs::write(&file, cut).unwrap();
        let e = restore(&config).unwrap_err().to_string();
        assert!(e.starts_with("params.state_file: "), "{e}");
        assert!(e.contains(&file.display().to_string()), "{e}");
        assert!(e.contains("no end line"), "{e}");
        std::fs::write(&file, "MPC_ETA 1\n# end crc32 00000000\n").unwrap();
        let e = restore(&config).unwrap_err().to_string();
        assert!(e.contains("p.parm:2: end line"), "{e}");
        let bad = "MPC_ETA 1e9\n";
        let sealed = format!("{bad}# end crc32 {:08x}\n", crc32fast::hash(bad.as_bytes()));
        std::fs::write(&file, sealed).unwrap();
        let e = restore(&config).unwrap_err().to_string();
        assert!(
            e.contains("p.parm:1: MPC_ETA: 1000000000 is outside"),
            "{e}"
        );
    }

    #[test]
    fn a_failed_save_is_reported_and_leaves_no_version_saved() {
        let Fixture { _dir, shared, .. } = fixture("no-such-dir/p.parm", false);
        let state = shared.param_state.as_ref().unwrap();
        let e = state.save(&shared).unwrap_err();
        assert!(e.to_string().contains("no-such-dir"), "{e}");
        let report = state.report();
        assert_eq!((report.saved.version, report.saved.saves), (None, 0));
        assert!(report.saved.last_error.unwrap().contains("no-such-dir"));
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn persist_saves_a_burst_of_changes_once_or_twice_and_flush_the_rest() {
        let Fixture {
            config,
            shared,
            _dir,
            ..
        } = fixture("p.parm", true);
        let saver = tokio::spawn(persist(shared.clone()));
        let state = shared.param_state.as_ref().unwrap();
        // Two bursts: the first change of each is saved at once (or a period after the last
        // save), the rest of the burst with it or one period later.
        for (burst, versions) in [(1, 1..=50u32), (2, 51..=60)] {
            for i in versions.clone() {
                let eta = 1.0 + f64::from(i) / 100.0;
                shared.params.update(|p| p.set(ParamId::Eta, eta)).unwrap();
            }
            let deadline = Instant::now() + Duration::from_secs(10);
            while state.report().saved.version != Some(u64::from(*versions.end())) {
                assert!(Instant::now() < deadline, "{:?}", state.report());
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            let saves = state.report().saved.saves;
            assert!(saves <= 2 * burst, "burst {burst}: {saves} saves");
        }
        let saves = state.report().saved.saves;
        assert_eq!(restore(&config).unwrap().params.eta, 1.6);
        saver.abort();
        // A change the saver no longer sees is saved by the flush at shutdown.
        shared.params.update(|p| p.set(ParamId::Eta, 2.5)).unwrap();
        flush(&shared).await;
        assert_eq!(restore(&config).unwrap().params.eta, 2.5);
        assert_eq!(state.report().saved.saves, saves + 1);
        flush(&shared).await;
        assert_eq!(
            state.report().saved.saves,
            saves + 1,
            "nothing new: no save"
        );
    }
}
