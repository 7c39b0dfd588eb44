//! [`LlmAdvisor`]: ASE's IL advisor over a chat model.
//!
//! Each call builds the prompt ([`crate::prompt`]), attaches the local map PNG in VLM mode
//! ([`crate::map`]), asks the model for the reply schema and turns the reply into
//! [`Advice`], with d_max and d_min kept from the context. The advice is passed through
//! [`validate_advice`] (every clipped value is logged and named in the reason). Anything that
//! goes wrong — the model unreachable, an HTTP error after the retries, a refusal, a reply
//! cut off at `max_tokens`, an unparsable or incomplete reply, a non-finite value — falls
//! back to the [`OfflineAdvisor`], logged at warn and said in the reason, so ASE always gets
//! advice.

use crate::map::{MapView, render_local_map};
use crate::prompt::{AdviceReply, reply_schema, system_prompt, user_prompt};
use serp_core::ase::advisor::validate_advice;
use serp_core::ase::{Advice, Advisor, AdvisorContext, AdvisorError, OfflineAdvisor};
use serp_llm::{ChatModel, ChatRequest, LlmError, ResponseFormat, Usage, parse_json_reply};
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

/// How the advisor asks.
#[derive(Clone, Debug, PartialEq)]
pub struct LlmAdvisorSettings {
    /// Most tokens of the reply.
    pub max_tokens: u32,
    /// Sampling temperature.
    pub temperature: f64,
    /// Most trajectory ticks in the prompt (evenly subsampled, the last one included).
    pub trajectory_points: usize,
    /// Most earlier epochs in the prompt (the latest ones).
    pub history_epochs: usize,
    /// VLM mode: attach the local map drawn this way; `None` sends text only.
    pub vision: Option<MapView>,
}

impl Default for LlmAdvisorSettings {
    fn default() -> Self {
        LlmAdvisorSettings {
            max_tokens: 400,
            temperature: 0.2,
            trajectory_points: 12,
            history_epochs: 10,
            vision: None,
        }
    }
}

/// What the last call to the model cost and how it ended, for the daemon's reports.
#[derive(Clone, Debug, PartialEq)]
pub struct CallRecord {
    /// Wall time of the model call, retries included.
    pub latency: Duration,
    /// Tokens used, a reply cut off at `max_tokens` included (zero when no reply came).
    pub usage: Usage,
    /// The response format of the reply; `None` when no reply came.
    pub format: Option<ResponseFormat>,
    /// Bytes of the attached map PNG (0 in text mode).
    pub image_bytes: usize,
    /// Why the offline advisor answered instead; `None` when the model's advice was used.
    pub fallback: Option<String>,
}

/// The LLM/VLM advisor; see the module doc.
pub struct LlmAdvisor<M> {
    model: M,
    settings: LlmAdvisorSettings,
    last: Mutex<Option<CallRecord>>,
}

impl<M: ChatModel> LlmAdvisor<M> {
    /// An advisor asking `model` as `settings` say.
    pub fn new(model: M, settings: LlmAdvisorSettings) -> Self {
        LlmAdvisor {
            model,
            settings,
            last: Mutex::new(None),
        }
    }

    /// The settings in force.
    pub fn settings(&self) -> &LlmAdvisorSettings {
        &self.settings
    }

    /// The last call's record; `None` before the first call.
    pub fn last_call(&self) -> Option<CallRecord> {
        self.last
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// The request for `ctx`. A map that cannot be drawn is logged and left out.
    pub fn request(&self, ctx: &AdvisorContext) -> ChatRequest {
        let s = &self.settings;
        let image_png = s.vision.as_ref().and_then(|view| {
            render_local_map(ctx, view)
                .inspect_err(|e| tracing::warn!(error = %e, "advisor: sending no map"))
                .ok()
        });
        ChatRequest {
            system: system_prompt(s.vision.as_ref().filter(|_| image_png.is_some())),
            user: user_prompt(ctx, s.trajectory_points, s.history_epochs),
            image_png,
            schema: Some(reply_schema()),
            max_tokens: s.max_tokens,
            temperature: s.temperature,
        }
    }

    /// Asks the model; the validated advice, or why there is none.
    fn ask(
        &self,
        ctx: &AdvisorContext,
        request: &ChatRequest,
        record: &mut CallRecord,
    ) -> Result<Advice, String> {
        let start = Instant::now();
        let completion = self.model.complete(request);
        record.latency = start.elapsed();
        let completion = completion.map_err(|e| {
            if let LlmError::Truncated { usage, .. } = &e {
                record.usage = *usage;
            }
            e.to_string()
        })?;
        (record.usage, record.format) = (completion.usage, Some(completion.format));
        let reply: AdviceReply =
            parse_json_reply(&completion.content).map_err(|e| e.to_string())?;
        let validated = validate_advice(&reply.advice(ctx), ctx).map_err(|e| e.to_string())?;
        for a in &validated.adjustments {
            tracing::info!(
                name = a.name,
                given = a.given,
                used = a.used,
                limit = ?a.limit,
                "advisor: advised value clipped"
            );
        }
        Ok(Advice {
            reason: validated.describe(),
            ..validated.advice
        })
    }
}

impl<M: ChatModel> Advisor for LlmAdvisor<M> {
    fn advise(&self, ctx: &AdvisorContext) -> Result<Advice, AdvisorError> {
        let request = self.request(ctx);
        let mut record = CallRecord {
            latency: Duration::ZERO,
            usage: Usage::default(),
            format: None,
            image_bytes: request.image_png.as_ref().map_or(0, Vec::len),
            fallback: None,
        };
        let result = self.ask(ctx, &request, &mut record);
        let advice = match result {
            Ok(advice) => Ok(advice),
            Err(why) => {
                tracing::warn!(
                    error = %why,
                    "advisor: the model gave no usable advice, using the offline rules"
                );
                record.fallback = Some(why.clone());
                OfflineAdvisor.advise(ctx).map(|offline| Advice {
                    reason: format!("offline fallback (llm: {why}): {}", offline.reason),
                    ..offline
                })
            }
        };
        *self.last.lock().unwrap_or_else(PoisonError::into_inner) = Some(record);
        advice
    }
}
