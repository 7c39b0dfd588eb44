//! LlmAdvisor against a server nobody here wrote: llama.cpp's own HTTP server serving
//! gemma-3-270m (`scripts/llama-server`). A model that small advises poorly; what is checked
//! is that one IL advice request goes over the real wire with the strict reply schema and
//! ends either in the model's advice within the parameter bounds or in the offline rules'
//! advice with the reason said.

#[allow(dead_code)] // only the wedged situation is used here
mod common;
#[path = "../../llm/tests/support/llama.rs"]
mod llama;

use common::Situation;
use serp_advisor::{LlmAdvisor, LlmAdvisorSettings};
use serp_core::ase::advisor::validate_advice;
use serp_core::ase::{Advisor, OfflineAdvisor};
use serp_llm::{OpenAiClient, ResponseFormat};

#[test]
fn one_advice_request_is_used_within_the_bounds_or_falls_back_saying_why() {
    let Some(server) = llama::server() else {
        return;
    };
    let client = OpenAiClient::with_api_key(&server.settings(), None).unwrap();
    // A shorter prompt and reply than the defaults (1683 prompt tokens, 400 reply tokens:
    // 29 s on one thread here, the model writing its reason to the end): the wire is the same.
    let settings = LlmAdvisorSettings {
        max_tokens: 160,
        trajectory_points: 4,
        history_epochs: 2,
        ..LlmAdvisorSettings::default()
    };
    let advisor = LlmAdvisor::new(client, settings);
    let situation = Situation::wedged();
    let ctx = situation.context();
    let advice = advisor.advise(&ctx).unwrap();
    let call = advisor.last_call().unwrap();
    eprintln!("{call:?}\n{advice:?}");
    match &call.fallback {
        None => {
            assert_eq!(call.format, Some(ResponseFormat::JsonSchema));
            assert!(
                call.usage.prompt_tokens > 0 && call.usage.completion_tokens > 0,
                "{call:?}"
            );
            // Within every bound already: checking it again changes nothing.
            let again = validate_advice(&advice, &ctx).unwrap();
            assert!(again.adjustments.is_empty(), "{:?}", again.adjustments);
            assert_eq!(
                (again.advice.params, again.advice.weights),
                (advice.params, advice.weights)
            );
        }
        Some(why) => {
            assert!(!why.trim().is_empty(), "{call:?}");
            if why.contains("cut off at max_tokens") {
                assert_eq!(call.usage.completion_tokens, 160, "{call:?}");
                assert!(call.usage.prompt_tokens > 0, "{call:?}");
            }
            assert!(
                advice
                    .reason
                    .starts_with(&format!("offline fallback (llm: {why})")),
                "{}",
                advice.reason
            );
            let offline = OfflineAdvisor.advise(&ctx).unwrap();
            assert_eq!(
                (advice.params, advice.weights),
                (offline.params, offline.weights)
            );
        }
    }
}
