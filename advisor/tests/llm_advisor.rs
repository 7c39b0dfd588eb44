//! LlmAdvisor against the loopback server: good replies are used, wild ones clipped, bad ones
//! and failed calls fall back to the offline rules; inside core's epoch loop only IL epochs
//! ask the model.

mod client;
mod common;

use client::client;
use common::{Situation, footprint};
use serde_json::{Value, json};
use serp_advisor::prompt::SCHEMA_NAME;
use serp_advisor::{LlmAdvisor, LlmAdvisorSettings, MapView};
use serp_core::ase::{
    Advice, Advisor, Ase, AseSettings, Descent, EpochInput, EpochKind, Evaluation, OfflineAdvisor,
    Outcome, Status, Tunables, WEIGHT_BOUNDS,
};
use serp_core::sensitivity::LossWeights;
use serp_llm::loopback::{LoopbackServer, ScriptedResponse, cut_off, refusal};
use serp_llm::{OpenAiClient, OpenAiSettings, ResponseFormat, Usage};
use std::time::Duration;

/// A reply with these numbers.
fn reply(v: [f64; 7], reason: &str) -> String {
    json!({
        "q_s": v[0], "p_v": v[1], "eta": v[2],
        "alpha": v[3], "beta": v[4], "gamma": v[5], "omega": v[6],
        "reason": reason,
    })
    .to_string()
}

/// Advice for the wedged situation from a server playing `script`, and the server.
fn advise(
    script: Vec<ScriptedResponse>,
    settings: LlmAdvisorSettings,
    tweak: impl FnOnce(&mut OpenAiSettings),
) -> (Advice, LlmAdvisor<OpenAiClient>, LoopbackServer) {
    let server = LoopbackServer::start(script).unwrap();
    let advisor = LlmAdvisor::new(client(&server, tweak), settings);
    let situation = Situation::wedged();
    let advice = advisor.advise(&situation.context()).unwrap();
    (advice, advisor, server)
}

#[test]
fn a_good_reply_is_used_as_given() {
    let reason = "wedged at the gap: loosen tracking, reward clearance";
    let content = reply([0.7, 0.8, 14.0, 0.8, 0.9, 1.4, 1.0], reason);
    let (advice, advisor, server) = advise(
        vec![ScriptedResponse::completion(&content)],
        LlmAdvisorSettings::default(),
        |_| {},
    );
    let p = common::params();
    let expected = Tunables {
        q_s: 0.7,
        p_v: 0.8,
        eta: 14.0,
        ..p
    };
    assert_eq!(advice.params, expected, "d_max, d_min kept");
    let w = advice.weights;
    assert_eq!([w.alpha, w.beta, w.gamma, w.omega], [0.8, 0.9, 1.4, 1.0]);
    assert_eq!(advice.reason, reason);
    let call = advisor.last_call().unwrap();
    let usage = Usage {
        prompt_tokens: 120,
        completion_tokens: 40,
    };
    assert_eq!(
        (call.usage, call.format),
        (usage, Some(ResponseFormat::JsonSchema))
    );
    assert_eq!((call.fallback, call.image_bytes), (None, 0));
    let body = &server.requests()[0].body;
    let rf = &body["response_format"];
    assert_eq!(rf["type"], "json_schema");
    assert_eq!(rf["json_schema"]["name"], SCHEMA_NAME);
    let required = rf["json_schema"]["schema"]["required"].as_array().unwrap();
    for field in [
        "q_s", "p_v", "eta", "alpha", "beta", "gamma", "omega", "reason",
    ] {
        assert!(required.contains(&json!(field)), "{field}");
    }
    let user = body["messages"][1]["content"].as_str().expect("text only");
    for needle in [
        "Epoch k=5",
        "stationary",
        "clearance 0.35 m",
        "(4.9, 1.45)",
        "Current P: q_s=1 p_v=1 eta=10 (d_max=1 d_min=0.1)",
        "dL/deta=-0.5",
        "k=3 gradient after stationary",
        "loss 42.8; failed (stationary)",
        "factor 2 of its current value",
    ] {
        assert!(user.contains(needle), "{needle} not in\n{user}");
    }
    let system = body["messages"][0]["content"].as_str().unwrap();
    assert!(system.contains("eta [1/m]") && !system.contains("attached image"));
}

#[test]
fn values_beyond_the_bounds_and_the_step_cap_are_clipped() {
    let content = reply([500.0, -3.0, 1000.0, 50.0, 0.0, 1.0, 1.0], "go wild");
    let (advice, ..) = advise(
        vec![ScriptedResponse::completion(&content)],
        LlmAdvisorSettings::default(),
        |_| {},
    );
    let p = advice.params.to_array();
    let before = common::params().to_array();
    for (i, id) in Tunables::IDS.iter().enumerate() {
        let s = id.spec();
        assert!(
            s.min <= p[i] && p[i] <= s.max,
            "{} = {} outside the table",
            s.name,
            p[i]
        );
        assert!(
            p[i] <= 2.0 * before[i] && p[i] >= before[i] / 2.0,
            "{} = {}",
            s.name,
            p[i]
        );
    }
    assert_eq!((p[0], p[1], p[2]), (2.0, 0.5, 20.0));
    let w = advice.weights;
    assert_eq!([w.alpha, w.beta, w.gamma, w.omega], [2.0, 0.5, 1.0, 1.0]);
    assert!(w.beta >= WEIGHT_BOUNDS.0);
    assert!(advice.reason.starts_with("go wild"), "{}", advice.reason);
    assert!(
        advice
            .reason
            .contains("MPC_ETA 1000.0000 -> 100.0000 (Bounds)"),
        "{}",
        advice.reason
    );
    assert!(advice.reason.contains("(StepCap)"), "{}", advice.reason);
}

/// The offline advice for the wedged situation.
fn offline() -> Advice {
    OfflineAdvisor
        .advise(&Situation::wedged().context())
        .unwrap()
}

#[test]
fn bad_replies_and_failed_calls_fall_back_to_the_offline_rules() {
    let good = reply([0.7, 0.8, 14.0, 0.8, 0.9, 1.4, 1.0], "fine");
    let mut missing: Value = serde_json::from_str(&good).unwrap();
    missing.as_object_mut().unwrap().remove("omega");
    let slow = || ScriptedResponse::completion(&good).with_delay(Duration::from_millis(2500));
    let error_500 = || ScriptedResponse::json(500, &json!({"error": {"message": "overloaded"}}));
    let cut_usage = Usage {
        prompt_tokens: 900,
        completion_tokens: 400,
    };
    let cases: Vec<(&str, Vec<ScriptedResponse>, &str)> = vec![
        (
            "NaN",
            vec![ScriptedResponse::completion(&good.replace("0.7", "NaN"))],
            "q_s",
        ),
        (
            "string",
            vec![ScriptedResponse::completion(
                &good.replace("14.0", "\"14\""),
            )],
            "eta",
        ),
        (
            "infinite",
            vec![ScriptedResponse::completion(&good.replace("14.0", "1e999"))],
            "eta",
        ),
        (
            "missing",
            vec![ScriptedResponse::completion(&missing.to_string())],
            "omega",
        ),
        (
            "malformed",
            vec![ScriptedResponse::completion(r#"{"q_s": 0.7, "p_v":"#)],
            "EOF",
        ),
        (
            "prose",
            vec![ScriptedResponse::completion("I would lower q_s.")],
            "lower q_s",
        ),
        (
            "refusal",
            vec![ScriptedResponse::json(200, &refusal("I cannot help."))],
            "refused",
        ),
        (
            "cut off",
            vec![ScriptedResponse::json(200, &cut_off(&good, cut_usage))],
            "cut off at max_tokens",
        ),
        (
            "http 500",
            vec![
                error_500(),
                error_500(),
                ScriptedResponse::completion(&good),
            ],
            "HTTP 500",
        ),
        (
            "timeout",
            vec![slow(), slow(), ScriptedResponse::completion(&good)],
            "timed out",
        ),
    ];
    let expected = offline();
    for (name, script, why) in cases {
        let (advice, advisor, _server) = advise(script, LlmAdvisorSettings::default(), |s| {
            s.request_timeout = 1.0
        });
        assert_eq!(
            (advice.params, advice.weights),
            (expected.params, expected.weights),
            "{name}"
        );
        assert!(
            advice.reason.starts_with("offline fallback (llm: "),
            "{name}: {}",
            advice.reason
        );
        assert!(
            advice.reason.ends_with(&expected.reason),
            "{name}: {}",
            advice.reason
        );
        let call = advisor.last_call().unwrap();
        let fallback = call.fallback.unwrap();
        assert!(fallback.contains(why), "{name}: {fallback}");
        if name == "cut off" {
            assert_eq!(call.usage, cut_usage, "a cut reply's tokens are recorded");
        }
    }
}

#[test]
fn vlm_mode_attaches_the_local_map() {
    let content = reply([0.7, 0.8, 14.0, 0.8, 0.9, 1.4, 1.0], "seen the map");
    let settings = LlmAdvisorSettings {
        vision: Some(MapView::new(footprint())),
        ..LlmAdvisorSettings::default()
    };
    let (advice, advisor, server) = advise(
        vec![ScriptedResponse::completion(&content)],
        settings,
        |_| {},
    );
    assert_eq!(advice.reason, "seen the map");
    assert!(advisor.last_call().unwrap().image_bytes > 100);
    let body = &server.requests()[0].body;
    let parts = &body["messages"][1]["content"];
    assert!(parts[0]["text"].as_str().unwrap().contains("Epoch k=5"));
    let url = parts[1]["image_url"]["url"].as_str().unwrap();
    // base64 of the PNG signature \x89PNG\r\n\x1a\n.
    assert!(
        url.starts_with("data:image/png;base64,iVBORw0KGgo"),
        "{}",
        &url[..40]
    );
    let system = body["messages"][0]["content"].as_str().unwrap();
    assert!(
        system.contains("attached image is the local map, 256 x 256 px"),
        "{system}"
    );
}

#[test]
fn ase_asks_the_model_at_il_epochs_only() {
    let reply = json!({
        "q_s": 0.6, "p_v": 0.7, "eta": 15.0,
        "alpha": 0.7, "beta": 0.8, "gamma": 1.5, "omega": 1.0,
        "reason": "wedged: loosen tracking, more clearance reward",
    });
    let server =
        LoopbackServer::start(vec![ScriptedResponse::completion(&reply.to_string())]).unwrap();
    let advisor = LlmAdvisor::new(client(&server, |_| {}), LlmAdvisorSettings::default());
    let settings = AseSettings {
        epochs: 4,
        il_every: 2,
        ..AseSettings::default()
    };
    let mut ase = Ase::new(common::params(), LossWeights::default(), settings).unwrap();
    let situation = Situation::wedged();
    let input = EpochInput {
        failure: &situation.failure,
        evaluation: Evaluation {
            at: situation.context().evaluation,
            // An AD step that lowers the tick's loss (with none, AD has stalled and IL
            // would run at once).
            descent: Descent {
                step: 0.4,
                trials: 1,
                ..Descent::kept(common::params(), situation.context().evaluation.loss)
            },
        },
    };
    let kinds: Vec<EpochKind> = (0..3)
        .map(|_| {
            let epoch = ase.next(&input, &advisor).unwrap();
            let status = ase.record(Outcome::Failed(situation.failure.kind)).unwrap();
            assert_eq!(status, Status::Failed);
            epoch.kind
        })
        .collect();
    assert_eq!(kinds, [EpochKind::Ad, EpochKind::Ad, EpochKind::Il]);
    assert_eq!(server.requests().len(), 1, "one IL epoch, one call");
    let il = &ase.history()[2];
    assert_eq!(
        (il.params.q_s, il.params.p_v, il.params.eta),
        (0.6, 0.7, 15.0)
    );
    assert_eq!((il.weights.gamma, il.weights.alpha), (1.5, 0.7));
    assert_eq!(il.reason, "wedged: loosen tracking, more clearance reward");
    let user = server.requests()[0].body["messages"][1]["content"].clone();
    assert!(
        user.as_str()
            .unwrap()
            .contains("k=1 gradient after stationary"),
        "{user}"
    );
}
