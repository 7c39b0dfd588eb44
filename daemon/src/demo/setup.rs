//! The scenario and goal of a run, from the command line; the built-in corridor by default.

use super::{DemoError, Options};
use crate::regular_file::{self, TEXT_LIMIT};
use crate::state::Goal;
use serp_sim::scenario::Scenario;
use std::path::{Path, PathBuf};

/// The built-in scenario.
const BUILT_IN_SCENARIO: &str = include_str!("../../../sim-hil/scenarios/corridor.toml");
/// How the built-in scenario is named in messages and the report.
const BUILT_IN_FILE: &str = "sim-hil/scenarios/corridor.toml (built in)";
/// The built-in corridor's goal: past the door, short of the end wall [m].
const BUILT_IN_GOAL: Goal = Goal {
    x: 16.0,
    y: 0.0,
    yaw: None,
};

/// The scenario file at `path`: a regular file of at most [`TEXT_LIMIT`] bytes.
fn load_scenario(path: &Path) -> Result<Scenario, DemoError> {
    let file = path.display().to_string();
    let text = regular_file::read_to_string(path, TEXT_LIMIT)
        .map_err(|e| DemoError::Usage(format!("{file}: cannot read: {e}")))?;
    Scenario::from_toml(&text, &file).map_err(|e| DemoError::Usage(e.to_string()))
}

/// The scenario and goal of a run, resolved from the command line.
pub(crate) struct Setup {
    pub(crate) scenario: Scenario,
    /// The scenario file as named in messages and the report.
    pub(crate) file: String,
    /// The user's file; `None` for the built-in scenario.
    path: Option<PathBuf>,
    /// The goal to set; `None` with `--no-goal`.
    pub(crate) goal: Option<Goal>,
}

impl Setup {
    pub(super) fn resolve(options: &Options) -> Result<Setup, DemoError> {
        Setup::new(
            options.scenario.as_deref(),
            options.goal.as_deref(),
            options.no_goal,
        )
    }

    /// The scenario file `scenario` (default: the built-in corridor) and the goal `goal`
    /// (X Y [m] and optionally YAW [rad]; the corridor's by default; required with a file
    /// unless `no_goal`).
    pub(crate) fn new(
        scenario: Option<&Path>,
        goal: Option<&[f64]>,
        no_goal: bool,
    ) -> Result<Setup, DemoError> {
        let (scenario, path) = match scenario {
            None => (
                Scenario::from_toml(BUILT_IN_SCENARIO, BUILT_IN_FILE)
                    .map_err(|e| DemoError::Setup(e.to_string()))?,
                None,
            ),
            Some(p) => (load_scenario(p)?, Some(p.to_path_buf())),
        };
        let file = path
            .as_ref()
            .map_or(BUILT_IN_FILE.to_owned(), |p| p.display().to_string());
        let goal = match (goal, no_goal, &path) {
            (_, true, _) => None,
            (Some(&[x, y]), false, _) => Some(Goal { x, y, yaw: None }),
            (Some(&[x, y, yaw]), false, _) => Some(Goal {
                x,
                y,
                yaw: Some(yaw),
            }),
            (Some(other), false, _) => {
                return Err(DemoError::Usage(format!(
                    "--goal takes X Y [YAW], not {other:?}"
                )));
            }
            (None, false, None) => Some(BUILT_IN_GOAL),
            (None, false, Some(_)) => {
                return Err(DemoError::Usage(format!(
                    "{file}: a scenario file has no goal: give --goal X Y or --no-goal"
                )));
            }
        };
        Ok(Setup {
            scenario,
            file,
            path,
            goal,
        })
    }

    /// The scenario file to hand to serp-sim: the user's, or the built-in one written to `dir`.
    pub(super) fn sim_file(&self, dir: &Path) -> Result<PathBuf, DemoError> {
        if let Some(path) = &self.path {
            return Ok(path.clone());
        }
        let path = dir.join("corridor.toml");
        std::fs::write(&path, BUILT_IN_SCENARIO)
            .map_err(|e| DemoError::Setup(format!("{}: {e}", path.display())))?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::testing::{corridor, options};

    #[test]
    fn the_goal_comes_from_the_command_line_or_the_built_in_corridor() {
        assert_eq!(corridor(&[]).goal, Some(BUILT_IN_GOAL));
        assert_eq!(corridor(&["--no-goal"]).goal, None);
        let goal = corridor(&["--goal", "8", "-0.5"]).goal.unwrap();
        assert_eq!((goal.x, goal.y, goal.yaw), (8.0, -0.5, None));
        let goal = corridor(&["--goal", "8", "-0.5", "3.1"]).goal.unwrap();
        assert_eq!((goal.x, goal.y, goal.yaw), (8.0, -0.5, Some(3.1)));
        assert!(options(&["--goal", "1", "2", "3", "4"]).is_err());
        assert!(options(&["--goal", "8", "nan"]).is_err());
        assert!(options(&["--goal", "1", "2", "--no-goal"]).is_err());
        assert!(options(&["--timeout", "0"]).is_err());
        assert!(options(&["--gcs", "carrier-pigeon"]).is_err());

        let file = format!(
            "{}/../sim-hil/scenarios/two_rooms.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let no_goal = Setup::resolve(&options(&["--scenario", &file]).unwrap());
        let Err(e) = no_goal else {
            panic!("a scenario file needs --goal or --no-goal")
        };
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("two_rooms.toml") && e.to_string().contains("--goal"));
        let setup = corridor(&["--scenario", &file, "--goal", "8", "0"]);
        assert_eq!(setup.scenario.name, "two rooms");
    }

    #[test]
    fn a_missing_scenario_file_is_a_usage_error_naming_it() {
        let e = Setup::resolve(&options(&["--scenario", "/nowhere/x.toml"]).unwrap())
            .err()
            .unwrap();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("/nowhere/x.toml"), "{e}");
        let e = Setup::resolve(&options(&["--scenario", "/dev/zero"]).unwrap())
            .err()
            .unwrap();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("not a regular file"), "{e}");
    }
}
