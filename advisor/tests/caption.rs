//! VlmCaptioner against the loopback server: a good reply is the caption, labelled with the
//! captioner's name, and the request carries the scan as a PNG; every failure gives the
//! describer's caption, labelled as the describer's.

mod client;
#[allow(dead_code)] // the IL situation is not used here, only its robot's footprint
mod common;

use base64::Engine;
use client::client;
use common::footprint;
use serde_json::json;
use serp_advisor::{MapView, VlmCaptionSettings, VlmCaptioner};
use serp_llm::OpenAiClient;
use serp_llm::loopback::{LoopbackServer, ScriptedResponse, refusal};
use serp_memory::{DESCRIBER, ScanScene, SceneCaptioner, SceneDescriber};
use std::time::Duration;

const NAME: &str = "vlm:qwen-vl-test";

/// Walls 1 m to the left and right from 2 m behind to 4 m ahead.
fn corridor() -> ScanScene {
    let wall = |y: f64| (0..=60).map(move |i| [-2.0 + 0.1 * f64::from(i), y]);
    ScanScene {
        points: wall(1.0).chain(wall(-1.0)).collect(),
        footprint_width: 0.6,
        speed: 0.5,
    }
}

/// A captioner of `server` (each HTTP attempt may take `timeout` [s]).
fn captioner(server: &LoopbackServer, timeout: f64) -> VlmCaptioner<OpenAiClient> {
    let settings = VlmCaptionSettings::new(NAME.into(), MapView::new(footprint()));
    let model = client(server, |s| s.request_timeout = timeout);
    VlmCaptioner::new(model, settings, SceneDescriber::default())
}

#[test]
fn a_good_reply_is_the_caption_and_the_scan_goes_as_a_png() {
    let text = "A straight corridor 2 m wide, clear ahead; the robot fits with 0.7 m each side.";
    let fenced = format!("```\n{text}\n```");
    let server = LoopbackServer::start(vec![ScriptedResponse::completion(&fenced)]).unwrap();
    let caption = captioner(&server, 2.0).caption(&corridor());
    assert_eq!(
        (caption.text.as_str(), caption.captioner.as_str()),
        (text, NAME)
    );
    let requests = server.requests();
    assert_eq!(requests[0].path, "/v1/chat/completions");
    let body = &requests[0].body;
    assert!(body.get("response_format").is_none(), "free text: {body}");
    let system = body["messages"][0]["content"].as_str().unwrap();
    assert!(system.contains("one paragraph of plain text"), "{system}");
    let parts = &body["messages"][1]["content"];
    let user = parts[0]["text"].as_str().unwrap();
    assert!(
        user.contains("0.60 m wide") && user.contains("0.50 m/s"),
        "{user}"
    );
    let url = parts[1]["image_url"]["url"].as_str().unwrap();
    let data = url
        .strip_prefix("data:image/png;base64,")
        .expect("a PNG data URL");
    let png = base64::engine::general_purpose::STANDARD
        .decode(data)
        .unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn every_failure_gives_the_describers_caption_labelled_so() {
    let error_500 = || ScriptedResponse::json(500, &json!({"error": {"message": "overloaded"}}));
    let cases = [
        ("http 500", vec![error_500(), error_500()], 2.0),
        (
            "timeout",
            vec![ScriptedResponse::completion("late").with_delay(Duration::from_millis(800)); 2],
            0.3,
        ),
        (
            "refusal",
            vec![ScriptedResponse::json(200, &refusal("I cannot help."))],
            2.0,
        ),
        ("empty", vec![ScriptedResponse::completion("  \n ")], 2.0),
        (
            "json",
            vec![ScriptedResponse::completion("{\"a\": 1}")],
            2.0,
        ),
    ];
    let scene = corridor();
    let expected = SceneDescriber::default().caption(&scene);
    assert_eq!(expected.captioner, DESCRIBER);
    for (name, script, timeout) in cases {
        let server = LoopbackServer::start(script).unwrap();
        let caption = captioner(&server, timeout).caption(&scene);
        assert_eq!(caption, expected, "{name}");
    }
}
