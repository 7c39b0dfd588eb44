//! Scene captioners: what turns a scan into the text the memory embeds.
//!
//! A [`SceneCaptioner`] always yields a [`Caption`], labelled with the captioner that wrote
//! it: a model-backed captioner that fails falls back to the [`SceneDescriber`] inside and
//! says so in [`Caption::captioner`], so its text is embedded and compared as a describer
//! caption, never against a model's.

use crate::describe::SceneDescriber;

/// [`SceneCaptioner::name`] of the [`SceneDescriber`]; also the captioner of entries written
/// before captions were labelled.
pub const DESCRIBER: &str = "describer";

/// What a captioner is shown: one scan around the robot.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScanScene {
    /// Obstacle points in the robot frame (x forward, y left) [m].
    pub points: Vec<[f64; 2]>,
    /// The robot's footprint width [m].
    pub footprint_width: f64,
    /// Forward speed [m/s].
    pub speed: f64,
}

/// A caption and who wrote it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Caption {
    /// The caption.
    pub text: String,
    /// [`SceneCaptioner::name`] of the captioner that wrote `text`.
    pub captioner: String,
}

impl Caption {
    /// `text` written by the [`SceneDescriber`].
    pub fn by_describer(text: String) -> Self {
        Caption {
            text,
            captioner: DESCRIBER.into(),
        }
    }
}

/// Turns a scan into a caption.
pub trait SceneCaptioner {
    /// Names the captioner in every [`Caption`] it writes itself.
    fn name(&self) -> &str;

    /// Whether a caption may take long (a model call, seconds): a real-time caller captions
    /// on another thread then.
    fn blocks(&self) -> bool {
        false
    }

    /// The caption of `scene`; a captioner that cannot write its own labels the fallback's.
    fn caption(&self, scene: &ScanScene) -> Caption;
}

impl SceneCaptioner for SceneDescriber {
    fn name(&self) -> &str {
        DESCRIBER
    }

    fn caption(&self, scene: &ScanScene) -> Caption {
        Caption::by_describer(self.describe(&scene.points, scene.footprint_width, scene.speed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_describer_labels_its_captions() {
        let d = SceneDescriber::default();
        let scene = ScanScene {
            points: vec![[1.0, 0.5]],
            footprint_width: 0.6,
            speed: 0.5,
        };
        let caption = d.caption(&scene);
        assert_eq!(caption.captioner, d.name());
        assert_eq!(caption.text, d.describe(&scene.points, 0.6, 0.5));
        assert!(!d.blocks());
    }
}
