//! GCOT with ModelReasoner against a server nobody here wrote: llama.cpp's own HTTP server
//! serving gemma-3-270m (`scripts/llama-server`). A model that small plans poorly; what is
//! checked is that a whole planning request over the home graph goes through every step on
//! the real wire and ends in a plan checked against the graph or a clear error, with the
//! server's token counts accounted.

mod common;
#[path = "../../llm/tests/support/llama.rs"]
mod llama;

use serp_embed::HashEmbedder;
use serp_gcot::{
    Encoding, Engine, EngineSettings, Limits, ModelReasoner, NodeKind, TokenCounter, load_json,
};
use serp_gcot_api::{ErrorCode, Method, PlanRequest, Pose};
use serp_llm::{ChatModel, ChatRequest, Completion, LlmError, OpenAiClient, Usage};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The client, remembering what each call came to: the server's usage, or the error.
struct Metered {
    client: OpenAiClient,
    calls: Mutex<Vec<Result<Usage, String>>>,
}

impl ChatModel for Metered {
    fn complete(&self, request: &ChatRequest) -> Result<Completion, LlmError> {
        let result = self.client.complete(request);
        let call = result
            .as_ref()
            .map(|c| c.usage)
            .map_err(LlmError::to_string);
        self.calls.lock().unwrap().push(call);
        result
    }
}

#[test]
fn a_gcot_request_over_the_home_graph_is_a_checked_plan_or_a_clear_error() {
    let Some(server) = llama::server() else {
        return;
    };
    let graph = load_json(&common::fixture("home.json")).unwrap();
    let model = Arc::new(Metered {
        client: OpenAiClient::with_api_key(&server.settings(), None).unwrap(),
        calls: Mutex::new(Vec::new()),
    });
    let embedder = Arc::new(HashEmbedder::default());
    // One iteration and a time limit keep the model calls few: each takes seconds here, and
    // the model likes to write up to its max_tokens. A call started in time is not cut short,
    // so the request takes up to one call longer than the limit.
    let settings = EngineSettings {
        limits: Limits {
            max_iterations: 1,
            timeout: Duration::from_secs(12),
            robot_width: Some(0.6),
        },
        ..EngineSettings::default()
    };
    let engine = Engine::new(
        graph.clone(),
        embedder,
        Arc::new(ModelReasoner::new(Arc::clone(&model), "gemma-3-270m")),
        TokenCounter::new(Encoding::O200kBase),
        settings,
    )
    .unwrap();
    let started = Instant::now();
    let result = engine.plan(PlanRequest {
        task: "Wash your hands in the bathroom sink.".to_owned(),
        pose: Some(Pose {
            position: [2.0, 2.0, 0.0],
            yaw: 0.0,
        }),
        feedback: vec![],
        session: None,
        method: Method::Gcot,
    });
    let took = started.elapsed();
    let calls = model.calls.lock().unwrap().clone();
    eprintln!("{} model calls in {took:?}: {calls:?}", calls.len());
    eprintln!("{result:#?}");
    assert!(!calls.is_empty(), "the model was asked");
    let served: Vec<Usage> = calls.iter().filter_map(|c| c.clone().ok()).collect();
    for usage in &served {
        assert!(
            usage.prompt_tokens > 0 && usage.completion_tokens > 0,
            "{usage:?}"
        );
    }
    match result {
        Ok(plan) => {
            assert!(!plan.plan.is_empty(), "{plan:?}");
            for step in &plan.plan {
                let kind = graph.kind(&step.id);
                assert!(
                    matches!(kind, Some(NodeKind::Room | NodeKind::Object)),
                    "{} is {kind:?}",
                    step.id
                );
            }
            // With one iteration a plan means every answer was valid (an invalid one leaves
            // its sub-task unplanned), so every call was booked: the response's tokens are
            // the sum of the server's counts, and nothing else.
            let t = &plan.tokens;
            assert_eq!(t.calls as usize, calls.len(), "{calls:?}");
            assert_eq!(
                t.prompt_tokens,
                served.iter().map(|u| u.prompt_tokens).sum::<u64>()
            );
            assert_eq!(
                t.completion_tokens,
                served.iter().map(|u| u.completion_tokens).sum::<u64>()
            );
        }
        Err(e) => {
            assert!(
                matches!(
                    e.code,
                    ErrorCode::NotPlannable | ErrorCode::ModelError | ErrorCode::Timeout
                ),
                "{e:?}"
            );
            assert!(!e.message.trim().is_empty(), "{e:?}");
        }
    }
}
