//! What the advisor asks: the system message (what each value does, the rules, the output
//! format), the user message (the situation, compact) and the JSON schema of the reply.

use crate::map::MapView;
use serde::Deserialize;
use serde_json::{Value, json};
use serp_core::ase::advisor::DRIFT_MAX;
use serp_core::ase::failure::Tick;
use serp_core::ase::{Advice, AdvisorContext, EpochRecord, Outcome, Tunables, WEIGHT_BOUNDS};
use serp_core::sensitivity::LossWeights;
use serp_llm::ReplySchema;
use std::fmt::Write;

/// Name of the reply schema.
pub const SCHEMA_NAME: &str = "ase_advice";

/// The numeric fields of the reply, in schema order, with what each means.
const FIELDS: [(&str, &str); 7] = [
    ("q_s", "new path-tracking weight q_s [1/m^2]"),
    ("p_v", "new speed-tracking weight p_v [s^2/m^2]"),
    ("eta", "new clearance reward eta [1/m]"),
    ("alpha", "new loss weight alpha (path tracking)"),
    ("beta", "new loss weight beta (speed tracking)"),
    ("gamma", "new loss weight gamma (clearance)"),
    ("omega", "new loss weight omega (terminal goal distance)"),
];

/// The reply as the model writes it (the schema's fields); d_max and d_min are not asked
/// for and stay as they are.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct AdviceReply {
    /// q_s [1/m²].
    pub q_s: f64,
    /// p_v [s²/m²].
    pub p_v: f64,
    /// η [1/m].
    pub eta: f64,
    /// α.
    pub alpha: f64,
    /// β.
    pub beta: f64,
    /// γ.
    pub gamma: f64,
    /// ω.
    pub omega: f64,
    /// Why, in one or two sentences.
    pub reason: String,
}

impl AdviceReply {
    /// The advice this reply gives in `ctx`: its P and weights, d_max and d_min of `ctx`.
    pub fn advice(&self, ctx: &AdvisorContext) -> Advice {
        Advice {
            params: Tunables {
                q_s: self.q_s,
                p_v: self.p_v,
                eta: self.eta,
                ..ctx.params
            },
            weights: LossWeights {
                alpha: self.alpha,
                beta: self.beta,
                gamma: self.gamma,
                omega: self.omega,
            },
            reason: self.reason.clone(),
        }
    }
}

/// The strict JSON schema of [`AdviceReply`]: every field required, nothing else allowed.
pub fn reply_schema() -> ReplySchema {
    let mut properties: serde_json::Map<String, Value> = FIELDS
        .iter()
        .map(|(name, what)| {
            (
                name.to_string(),
                json!({"type": "number", "description": what}),
            )
        })
        .collect();
    properties.insert(
        "reason".to_string(),
        json!({"type": "string", "description": "why, in one or two sentences"}),
    );
    let required: Vec<&str> = FIELDS.iter().map(|(n, _)| *n).chain(["reason"]).collect();
    ReplySchema {
        name: SCHEMA_NAME.to_string(),
        schema: json!({
            "type": "object",
            "properties": properties,
            "required": required,
            "additionalProperties": false,
        }),
    }
}

/// The system message; `map` describes the attached image when there is one.
pub fn system_prompt(map: Option<&MapView>) -> String {
    let mut text = String::from(
        "You are the self-evolution advisor of a car-like robot's local planner (SERP, \
         agentic self-evolution). The planner is a model-predictive controller that, over a \
         receding horizon h, minimises sum_h q_s*|s_h - s*_h|^2 + p_v*(v_h - v*)^2 - eta*d_h, \
         where s* is the reference path, v* the reference speed and d_h the clearance to the \
         nearest obstacle points, kept between d_min and d_max.\n\
         Planner parameters P:\n\
         - q_s [1/m^2]: path tracking. Higher sticks to the path; lower lets the robot leave \
         it to get around an obstruction.\n\
         - p_v [s^2/m^2]: speed tracking. Higher pushes the robot on at the reference speed; \
         lower lets it slow down near obstacles.\n\
         - eta [1/m]: reward per metre of clearance. Higher keeps the robot away from \
         obstacles; too high (with a large d_max) makes it stop short of narrow gaps.\n\
         - d_max, d_min [m]: the clearance band; you do not change them.\n\
         The gradient epochs between your calls descend the self-evolution loss \
         L = sum_h alpha*|s_h - s*_h|^2 + beta*(v_h - v*)^2 - gamma*|d_h| + omega*|s_T - s_goal|, \
         so the loss weights decide what those epochs improve: alpha path tracking, beta speed \
         tracking, gamma clearance, omega reaching the goal.\n\
         Your job: from the failure and the history of earlier epochs, choose new q_s, p_v, eta \
         and new alpha, beta, gamma, omega so that the next attempt succeeds. If the gradient \
         epochs have stalled, jump to a distant, untried point. Values act through their \
         ratios: think in factors. Each value may change at most by the step cap factor from \
         its current value and must stay within its bounds; larger changes are clipped.\n\
         Reply with one JSON object: q_s, p_v, eta, alpha, beta, gamma, omega (numbers) and \
         reason (one or two sentences).",
    );
    if let Some(view) = map {
        let _ = write!(
            text,
            "\nThe attached image is the local map, {px} x {px} px, centred on the robot, x to \
             the right, y up (world axes), {m:.3} m per pixel ({span:.1} m across), light grey grid lines every metre: black dots \
             are obstacle points, the blue line is the recent trajectory, the green polygon is \
             the robot's footprint and the red line its heading.",
            px = view.size_px,
            m = view.metres_per_px,
            span = view.span(),
        );
    }
    text
}

/// A number in at most 4 decimals, trailing zeros dropped (compact prompts).
fn num(x: f64) -> String {
    if x != 0.0 && x.abs() < 1e-3 {
        return format!("{x:.2e}");
    }
    let text = format!("{x:.4}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    if text == "-0" {
        "0".to_string()
    } else {
        text.to_string()
    }
}

fn params_text(p: &Tunables) -> String {
    format!(
        "q_s={} p_v={} eta={} (d_max={} d_min={})",
        num(p.q_s),
        num(p.p_v),
        num(p.eta),
        num(p.d_max),
        num(p.d_min)
    )
}

fn weights_text(w: &LossWeights) -> String {
    format!(
        "alpha={} beta={} gamma={} omega={}",
        num(w.alpha),
        num(w.beta),
        num(w.gamma),
        num(w.omega)
    )
}

/// Up to `n` ticks evenly spread over `ticks`, the last one always included.
fn subsample(ticks: &[Tick], n: usize) -> Vec<Tick> {
    if ticks.len() <= n {
        return ticks.to_vec();
    }
    let last = ticks.len() - 1;
    (0..n)
        .map(|i| ticks[last - (n - 1 - i) * last / (n - 1).max(1)])
        .collect()
}

fn outcome_text(r: &EpochRecord) -> String {
    match r.outcome {
        None => "running".to_string(),
        Some(Outcome::Verified) => "verified".to_string(),
        Some(Outcome::Failed(kind)) => format!("failed ({})", kind.name()),
    }
}

/// The user message: the situation at the failing tick, the last `history` epochs and at
/// most `trajectory` ticks of the recent trajectory.
pub fn user_prompt(ctx: &AdvisorContext, trajectory: usize, history: usize) -> String {
    let f = ctx.failure;
    let c = &f.context;
    let pose = c.tick.pose;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "Epoch k={} (advice epoch). Failure: {}.",
        ctx.epoch,
        f.summary()
    );
    let _ = writeln!(
        t,
        "Pose x={} m, y={} m, heading={} rad; clearance {} m; time since goal start {} s.",
        num(pose.x),
        num(pose.y),
        num(pose.theta),
        num(c.clearance),
        num(c.goal_elapsed)
    );
    let points: Vec<String> = c
        .nearest
        .iter()
        .map(|[x, y]| format!("({}, {})", num(*x), num(*y)))
        .collect();
    let _ = writeln!(
        t,
        "Nearest obstacle points, world [m]: {}.",
        points.join(" ")
    );
    let _ = writeln!(
        t,
        "Recent trajectory (t s: x m, y m, heading rad, speed m/s; command v m/s, steer):"
    );
    let start = c.trajectory.first().map_or(0.0, |k| k.time);
    for k in subsample(&c.trajectory, trajectory) {
        let _ = writeln!(
            t,
            "  {}: {}, {}, {}, {}; {}, {}",
            num(k.time - start),
            num(k.pose.x),
            num(k.pose.y),
            num(k.pose.theta),
            num(k.speed),
            num(k.command.v),
            num(k.command.steer)
        );
    }
    let _ = writeln!(t, "Current P: {}.", params_text(&ctx.params));
    let _ = writeln!(t, "Initial P(0): {}.", params_text(&ctx.initial));
    let _ = writeln!(t, "Loss weights: {}.", weights_text(&ctx.weights));
    let g = &ctx.evaluation.grad;
    let _ = writeln!(
        t,
        "Loss L={} at the failing tick; gradient dL/dq_s={} dL/dp_v={} dL/deta={} dL/dd_max={}.",
        num(ctx.evaluation.loss),
        num(g.q_s),
        num(g.p_v),
        num(g.eta),
        num(g.d_max)
    );
    let skipped = ctx.history.len().saturating_sub(history);
    let _ = writeln!(t, "Earlier epochs ({} not shown), oldest first:", skipped);
    for r in &ctx.history[skipped..] {
        let kind = match r.kind {
            serp_core::ase::EpochKind::Ad => "gradient",
            serp_core::ase::EpochKind::Il => "advice",
        };
        let _ = writeln!(
            t,
            "  k={} {kind} after {}: {}; {}; loss {}; {}",
            r.k,
            r.failure.name(),
            params_text(&r.params),
            weights_text(&r.weights),
            num(r.loss),
            outcome_text(r)
        );
    }
    let bounds: Vec<String> = Tunables::IDS[..Tunables::AD_COUNT]
        .iter()
        .zip(["q_s", "p_v", "eta"])
        .map(|(id, name)| format!("{name} [{}, {}]", num(id.spec().min), num(id.spec().max)))
        .collect();
    let _ = write!(
        t,
        "Bounds: {}; loss weights [{}, {}]. Step cap: each value within a factor {} of its \
         current value, and q_s, p_v, eta within a factor {} of P(0).",
        bounds.join(", "),
        num(WEIGHT_BOUNDS.0),
        num(WEIGHT_BOUNDS.1),
        num(ctx.step_max),
        num(DRIFT_MAX)
    );
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_compact() {
        assert_eq!(num(1.0), "1");
        assert_eq!(num(0.30000000000000004), "0.3");
        assert_eq!(num(-0.00001), "-1.00e-5");
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(12.34567), "12.3457");
    }

    #[test]
    fn subsampling_keeps_the_ends_and_the_count() {
        let ticks: Vec<Tick> = (0..100)
            .map(|i| Tick {
                time: i as f64,
                ..Tick::default()
            })
            .collect();
        let few = subsample(&ticks, 5);
        let times: Vec<f64> = few.iter().map(|t| t.time).collect();
        assert_eq!(times, [0.0, 25.0, 50.0, 75.0, 99.0]);
        assert_eq!(subsample(&ticks[..3], 5).len(), 3);
        assert_eq!(subsample(&ticks, 1)[0].time, 99.0);
    }

    #[test]
    fn the_schema_requires_every_field() {
        let s = reply_schema().schema;
        assert_eq!(s["required"].as_array().unwrap().len(), 8);
        assert_eq!(s["properties"]["eta"]["type"], "number");
        assert_eq!(s["additionalProperties"], false);
    }
}
