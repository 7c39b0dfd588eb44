//! [`VlmCaptioner`]: scene captions for the parameter memory from a vision-language model.
//!
//! The scan is drawn in the robot frame ([`render_scan`]: points, the footprint at the
//! origin, the heading to the right, a 1 m grid) and sent with a short prompt asking for one
//! paragraph of the navigation-relevant geometry. The reply must be one paragraph of plain
//! text (code fences are stripped, whitespace folded) of at most
//! [`VlmCaptionSettings::max_chars`]. Anything else — the model unreachable, an HTTP error
//! after the retries, a timeout, a refusal, a reply cut off at `max_tokens`, an empty,
//! overlong or structured reply — falls back to the [`SceneDescriber`]'s caption, labelled as
//! the describer's (logged at warn), so it is embedded and compared with describer captions
//! only.

use crate::map::{MapView, render_scan};
use serp_llm::{ChatModel, ChatRequest};
use serp_memory::{Caption, ScanScene, SceneCaptioner, SceneDescriber};

/// The system prompt: what the image shows and what the caption must say.
const SYSTEM: &str = "You caption a mobile robot's surroundings for its navigation memory. \
The image is a top-down lidar scan: black dots are obstacle points, the green polygon at the \
centre is the robot, the red line its heading (to the right), grey grid lines are 1 m apart. \
Reply with one paragraph of plain text: the corridor width, the doors or gaps ahead and their \
widths against the robot's, how cluttered it is and what blocks the way, in metres. \
No lists, no markdown, no preamble.";

/// How the captioner asks.
#[derive(Clone, Debug, PartialEq)]
pub struct VlmCaptionSettings {
    /// The captioner's name in its captions, e.g. `vlm:<model>`: captions of different
    /// models are not compared.
    pub name: String,
    /// How the scan is drawn.
    pub view: MapView,
    /// Most tokens of the reply.
    pub max_tokens: u32,
    /// Sampling temperature (0: the same scene gets the same caption as far as the model
    /// allows).
    pub temperature: f64,
    /// Longest caption accepted [characters].
    pub max_chars: usize,
}

impl VlmCaptionSettings {
    /// Captions named `name` of scans drawn by `view`: 200 tokens, temperature 0, at most
    /// 1000 characters.
    pub fn new(name: String, view: MapView) -> Self {
        VlmCaptionSettings {
            name,
            view,
            max_tokens: 200,
            temperature: 0.0,
            max_chars: 1000,
        }
    }
}

/// The VLM captioner; see the module doc.
pub struct VlmCaptioner<M> {
    model: M,
    settings: VlmCaptionSettings,
    describer: SceneDescriber,
}

impl<M: ChatModel> VlmCaptioner<M> {
    /// A captioner asking `model` as `settings` say, falling back to `describer`.
    pub fn new(model: M, settings: VlmCaptionSettings, describer: SceneDescriber) -> Self {
        VlmCaptioner {
            model,
            settings,
            describer,
        }
    }

    /// The request for `scene`, or why the scan cannot be drawn.
    pub fn request(&self, scene: &ScanScene) -> Result<ChatRequest, String> {
        let png = render_scan(&scene.points, &self.settings.view).map_err(|e| e.to_string())?;
        Ok(ChatRequest {
            system: SYSTEM.into(),
            user: format!(
                "The robot is {:.2} m wide and drives at {:.2} m/s. Caption this scene.",
                scene.footprint_width, scene.speed
            ),
            image_png: Some(png),
            schema: None,
            max_tokens: self.settings.max_tokens,
            temperature: self.settings.temperature,
        })
    }

    /// The model's caption of `scene`, validated; or why there is none.
    fn ask(&self, scene: &ScanScene) -> Result<String, String> {
        let request = self.request(scene)?;
        let completion = self.model.complete(&request).map_err(|e| e.to_string())?;
        plain_paragraph(&completion.content, self.settings.max_chars)
    }
}

impl<M: ChatModel> SceneCaptioner for VlmCaptioner<M> {
    fn name(&self) -> &str {
        &self.settings.name
    }

    fn blocks(&self) -> bool {
        true
    }

    fn caption(&self, scene: &ScanScene) -> Caption {
        match self.ask(scene) {
            Ok(text) => Caption {
                text,
                captioner: self.settings.name.clone(),
            },
            Err(why) => {
                tracing::warn!(error = %why, "captioner: no VLM caption, using the describer's");
                self.describer.caption(scene)
            }
        }
    }
}

/// `content` as one paragraph of plain text: code fences stripped, whitespace folded to
/// single spaces; refused if empty, longer than `max_chars` characters, JSON-like or holding
/// control characters.
pub fn plain_paragraph(content: &str, max_chars: usize) -> Result<String, String> {
    let unfenced: Vec<&str> = content
        .lines()
        .filter(|l| !l.trim_start().starts_with("```"))
        .collect();
    let text = unfenced.join(" ");
    let words: Vec<&str> = text.split_whitespace().collect();
    let paragraph = words.join(" ");
    let chars = paragraph.chars().count();
    if chars == 0 {
        return Err("empty caption".into());
    }
    if chars > max_chars {
        return Err(format!(
            "caption of {chars} characters (at most {max_chars})"
        ));
    }
    if paragraph.starts_with(['{', '[']) || paragraph.chars().any(char::is_control) {
        return Err(format!("not plain text: {}", excerpt(&paragraph)));
    }
    Ok(paragraph)
}

/// The first 80 characters of `text`, for error messages.
fn excerpt(text: &str) -> String {
    text.chars().take(80).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_are_folded_into_one_plain_paragraph() {
        let fenced = "```text\nA corridor 2 m wide,\n\n  a door 0.9 m ahead.\n```";
        assert_eq!(
            plain_paragraph(fenced, 100).as_deref(),
            Ok("A corridor 2 m wide, a door 0.9 m ahead.")
        );
        assert!(plain_paragraph(" \n```\n```", 100).is_err(), "empty");
        assert!(plain_paragraph("word ".repeat(30).as_str(), 100).is_err());
        assert!(plain_paragraph("{\"caption\": \"x\"}", 100).is_err());
        assert!(plain_paragraph("bell\u{7}", 100).is_err());
    }
}
