//! Which categories of the graph serve a goal that names none of them, by meaning.
//!
//! "I want to play some sports" names no label of a house with a basketball in its
//! garage; a person still knows what serves it. The offline reasoner ranks the graph's
//! object categories by the cosine between the sentence embedding of the goal and that
//! of each category's text ([`category_text`]: the label in words, the affordances the
//! graph records for it, if any, and the kinds of room it stands in) — MiniLM standing in
//! for the paper's CLIP — and accepts by a calibrated rule ([`MeaningRule`]), never by
//! shared words:
//!
//! - the best eligible category (in the rooms and floors the goal names) must be close
//!   in absolute terms (`min_cosine`) and stand out from the house's categories (its
//!   z-score over all of them, `min_z`); otherwise nothing serves and the goal is not
//!   plannable;
//! - the eligible categories within `band` of it are accepted too (a chair, an armchair
//!   and a sofa all serve "somewhere to sit"), at most `max_categories`.
//!
//! The rule's constants were calibrated on the tuned split of the bench suite only (see
//! [`MeaningRule::CALIBRATED`]); the held-out split measures them.

use crate::graph::SceneGraph;
use crate::vocabulary::label_words;

/// The acceptance rule of a ranking.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeaningRule {
    /// Least cosine of the best category to the goal.
    pub min_cosine: f32,
    /// Least z-score of the best category among all the graph's categories: how many
    /// standard deviations its cosine lies above their mean.
    pub min_z: f32,
    /// Categories within this much cosine of the best are accepted with it.
    pub band: f32,
    /// Most categories accepted.
    pub max_categories: usize,
}

impl MeaningRule {
    /// The rule calibrated with all-MiniLM-L6-v2 on the tuned split of the bench suite
    /// (`serp-gcot bench --calibrate` prints the search): success on the label-only
    /// tasks that name no label, and refusal of the tasks nothing serves, weighed alike.
    pub const CALIBRATED: Self = Self {
        min_cosine: 0.22,
        min_z: 2.2,
        band: 0.0,
        max_categories: 3,
    };
}

impl MeaningRule {
    /// A rule that accepts nothing: for embedders without a calibration, whose cosines
    /// say nothing about meaning on this scale (the hashing embedder measures shared
    /// wording; its own calibration on the tuned split is best when it refuses all).
    pub const NONE: Self = Self {
        min_cosine: f32::INFINITY,
        min_z: f32::INFINITY,
        band: 0.0,
        max_categories: 0,
    };

    /// The rule calibrated for the embedder named `name` ([`TextEmbedder::name`]):
    /// [`MeaningRule::CALIBRATED`] for all-MiniLM-L6-v2, [`MeaningRule::NONE`] for
    /// any other.
    ///
    /// [`TextEmbedder::name`]: serp_embed::TextEmbedder::name
    pub fn for_embedder(name: &str) -> Self {
        if name.starts_with("all-MiniLM-L6-v2") {
            Self::CALIBRATED
        } else {
            Self::NONE
        }
    }
}

/// One category's place in a ranking.
#[derive(Debug, Clone, PartialEq)]
pub struct Ranked {
    /// The category (object tag).
    pub tag: String,
    /// Cosine of its text to the goal.
    pub cosine: f32,
    /// Its z-score among the graph's categories.
    pub z: f32,
    /// 1 for the closest category of the graph.
    pub rank: usize,
    /// How many categories were ranked.
    pub of: usize,
}

impl Ranked {
    /// The rule line a response shows for an element of this category.
    pub fn rule_text(&self) -> String {
        format!(
            "meaning: \"{}\" ranked {} of {}, cosine {:.2}, z {:.1}",
            label_words(&self.tag),
            self.rank,
            self.of,
            self.cosine,
            self.z
        )
    }
}

/// What is embedded for category `tag` of `graph`: its label in words, the affordances
/// the graph records for its objects, if any, and the kinds of room it stands in —
/// "sink; affords wash, fill in the kitchen or bathroom". The rooms help: a room says
/// what a category is for where its label alone is ambiguous to the model.
pub fn category_text(graph: &SceneGraph, tag: &str) -> String {
    let mut affordances: Vec<&str> = Vec::new();
    let mut rooms: Vec<String> = Vec::new();
    for object in graph.objects().filter(|o| o.tag == tag) {
        for a in &object.affordances {
            if !affordances.contains(&a.as_str()) {
                affordances.push(a);
            }
        }
        if let Ok(room) = graph.object_room(&object.id) {
            let room = label_words(&room.tag);
            if !rooms.contains(&room) {
                rooms.push(room);
            }
        }
    }
    let mut text = label_words(tag);
    if !affordances.is_empty() {
        text = format!("{text}; affords {}", affordances.join(", "));
    }
    if !rooms.is_empty() {
        text = format!("{text} in the {}", rooms.join(" or "));
    }
    text
}

/// The categories ranked by `cosines` (one per category, in any order), closest first,
/// each with its rank and z-score among all of them.
pub fn rank(cosines: Vec<(String, f32)>) -> Vec<Ranked> {
    let n = cosines.len();
    let mean = cosines.iter().map(|(_, c)| c).sum::<f32>() / n.max(1) as f32;
    let var = cosines.iter().map(|(_, c)| (c - mean).powi(2)).sum::<f32>() / n.max(1) as f32;
    let sd = var.sqrt().max(1e-6);
    let mut ranked: Vec<Ranked> = cosines
        .into_iter()
        .map(|(tag, cosine)| Ranked {
            tag,
            cosine,
            z: (cosine - mean) / sd,
            rank: 0,
            of: n,
        })
        .collect();
    // Stable: equal cosines keep the graph's order.
    ranked.sort_by(|a, b| b.cosine.total_cmp(&a.cosine));
    for (i, r) in ranked.iter_mut().enumerate() {
        r.rank = i + 1;
    }
    ranked
}

/// The categories of `ranked` that `rule` accepts among those `eligible` says may serve
/// (in the named rooms and floors); empty when the best eligible one is not close
/// enough or does not stand out.
pub fn accept(
    ranked: &[Ranked],
    eligible: impl Fn(&str) -> bool,
    rule: &MeaningRule,
) -> Vec<Ranked> {
    let mut candidates = ranked.iter().filter(|r| eligible(&r.tag));
    let Some(best) = candidates.next() else {
        return Vec::new();
    };
    if best.cosine < rule.min_cosine || best.z < rule.min_z {
        return Vec::new();
    }
    let mut accepted = vec![best.clone()];
    accepted.extend(
        candidates
            .take_while(|r| r.cosine >= best.cosine - rule.band)
            .take(rule.max_categories.saturating_sub(1))
            .cloned(),
    );
    accepted
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ranking() -> Vec<Ranked> {
        let mut cosines = vec![
            ("chair".to_owned(), 0.54),
            ("armchair".to_owned(), 0.52),
            ("sofa".to_owned(), 0.50),
        ];
        cosines.extend((0..20).map(|i| (format!("thing{i}"), 0.1 + 0.005 * i as f32)));
        rank(cosines)
    }

    #[test]
    fn ranks_and_z_scores_are_against_every_category() {
        let r = ranking();
        assert_eq!(r[0].tag, "chair");
        assert_eq!((r[0].rank, r[0].of), (1, 23));
        assert!(r[0].z > 2.5 && r[22].z < 0.0, "{r:?}");
        let mean: f32 = r.iter().map(|x| x.z).sum::<f32>() / 23.0;
        assert!(mean.abs() < 1e-4);
    }

    #[test]
    fn the_best_and_its_band_are_accepted_and_weak_bests_refused() {
        let rule = MeaningRule {
            min_cosine: 0.3,
            min_z: 2.0,
            band: 0.03,
            max_categories: 3,
        };
        let tags = |v: Vec<Ranked>| v.into_iter().map(|r| r.tag).collect::<Vec<_>>();
        assert_eq!(
            tags(accept(&ranking(), |_| true, &rule)),
            ["chair", "armchair"]
        );
        // Only the sofa may serve (the named room holds no chair): it is the best there.
        assert_eq!(tags(accept(&ranking(), |t| t == "sofa", &rule)), ["sofa"]);
        let strict = MeaningRule {
            min_cosine: 0.6,
            ..rule
        };
        assert!(accept(&ranking(), |_| true, &strict).is_empty());
        assert!(accept(&ranking(), |t| t.starts_with("thing"), &rule).is_empty());
    }
}
