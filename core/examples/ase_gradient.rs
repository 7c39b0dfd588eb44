//! One MPC tick from a scene's start pose and the exact gradient of the self-evolution loss
//! with respect to the tunable weights: what ASE's optimiser sees for one candidate P.
//!
//! ```text
//! cargo run --release -p serp-core --example ase_gradient -- SCENE.json \
//!     [--q_s X] [--p_v X] [--eta X] [--d_max X]
//! ```
//!
//! The flags override the scene's `params` (table bounds apply). The reference comes from the
//! path tracker at the start pose (deceleration 0.5·max_accel, as in the closed loop), the
//! obstacles from the closed-loop sensor (`max_points` sectors, 10 m). Prints
//! `{"loss":…, "grad":{"q_s":…, "p_v":…, "eta":…, "d_max":…}}` for α = β = γ = ω = 1.
//! Exit codes: 0 on success, 1 if the tick or the gradient fails, 2 for a bad command line,
//! an unreadable file or an invalid scene.

use serp_core::ase::episode;
use serp_core::closed_loop::Scenario;
use serp_core::kinematics::Control;
use serp_core::params::ParamId;
use serp_core::scene::{self, SceneError};
use serp_core::sensitivity::{LossGradient, LossWeights, Sensitivity};
use std::process::ExitCode;

const USAGE: &str = "usage: ase_gradient SCENE.json [--q_s X] [--p_v X] [--eta X] [--d_max X]";

/// The parameters that can be overridden, by flag.
const FLAGS: [(&str, ParamId); 4] = [
    ("--q_s", ParamId::QS),
    ("--p_v", ParamId::PV),
    ("--eta", ParamId::Eta),
    ("--d_max", ParamId::DMax),
];

/// The parsed command line.
#[derive(Debug)]
struct Args {
    scene: String,
    overrides: Vec<(&'static str, ParamId, f64)>,
}

fn main() -> ExitCode {
    let scenario = match parse_args(std::env::args().skip(1)).and_then(|a| load(&a)) {
        Ok(s) => s,
        Err(message) => {
            eprintln!("ase_gradient: {message}");
            return ExitCode::from(2);
        }
    };
    match gradient(&scenario) {
        Ok(g) => match serde_json::to_string(&g) {
            Ok(line) => {
                println!("{line}");
                ExitCode::SUCCESS
            }
            Err(e) => fail(&format!("cannot encode the result: {e}")),
        },
        Err(message) => fail(&message),
    }
}

fn fail(message: &str) -> ExitCode {
    eprintln!("ase_gradient: {message}");
    ExitCode::FAILURE
}

/// `SCENE.json` plus `--name value` pairs, in any order.
fn parse_args(mut args: impl Iterator<Item = String>) -> Result<Args, String> {
    let mut scene = None;
    let mut overrides = Vec::new();
    while let Some(arg) = args.next() {
        if !arg.starts_with("--") {
            if scene.replace(arg).is_some() {
                return Err(format!("more than one scene file given\n{USAGE}"));
            }
            continue;
        }
        let Some(&(flag, id)) = FLAGS.iter().find(|(f, _)| *f == arg) else {
            return Err(format!("unknown option `{arg}`\n{USAGE}"));
        };
        let text = args
            .next()
            .ok_or_else(|| format!("{flag}: needs a value\n{USAGE}"))?;
        let value = text
            .parse::<f64>()
            .map_err(|_| format!("{flag}: `{text}` is not a number"))?;
        overrides.push((flag, id, value));
    }
    let scene = scene.ok_or_else(|| USAGE.to_string())?;
    Ok(Args { scene, overrides })
}

/// Reads the scene and applies the overrides through the parameter table.
fn load(args: &Args) -> Result<Scenario, String> {
    let path = &args.scene;
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let mut scenario = scene::parse(&text).map_err(|e| format!("{path}: {e}"))?;
    for &(flag, id, value) in &args.overrides {
        scenario
            .params
            .set(id, value)
            .map_err(|e| SceneError::param(flag, &e).to_string())?;
    }
    Ok(scenario)
}

/// Solves one tick from the start pose and differentiates the loss at its plan.
fn gradient(s: &Scenario) -> Result<LossGradient, String> {
    let mpc = episode::solved_tick(s, s.start, Control::default()).map_err(|e| e.to_string())?;
    Sensitivity::new(&mpc)
        .gradient(&mpc, &LossWeights::default(), s.goal)
        .map_err(|e| format!("gradient: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(list: &[&str]) -> Result<Args, String> {
        parse_args(list.iter().map(|s| s.to_string()))
    }

    #[test]
    fn flags_parse_in_any_order() {
        let a = args(&["--eta", "3", "scene.json", "--q_s", "0.5"]).unwrap();
        assert_eq!(a.scene, "scene.json");
        assert_eq!(
            a.overrides,
            vec![("--eta", ParamId::Eta, 3.0), ("--q_s", ParamId::QS, 0.5)]
        );
    }

    #[test]
    fn bad_flags_are_explained() {
        assert!(
            args(&["s.json", "--rho", "1"])
                .unwrap_err()
                .contains("--rho")
        );
        assert!(
            args(&["s.json", "--eta"])
                .unwrap_err()
                .contains("--eta: needs a value")
        );
        let e = args(&["s.json", "--eta", "lots"]).unwrap_err();
        assert_eq!(e, "--eta: `lots` is not a number");
        assert!(args(&["--eta", "1"]).unwrap_err().starts_with("usage"));
        assert!(
            args(&["a.json", "b.json"])
                .unwrap_err()
                .contains("more than one")
        );
    }
}
