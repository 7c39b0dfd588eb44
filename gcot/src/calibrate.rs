//! Calibration of the meaning rule ([`MeaningRule`]) on the bench suite.
//!
//! Every sub-task of the suite that the offline reasoner reads by meaning (it names no
//! category and asks for more than a room) is a case: the graph's categories ranked
//! against it, and the categories that truly serve it (the tags of its accepted group;
//! none for an unservable task). A rule gets a case right when it accepts only serving
//! categories, at least one — or, for an unservable task, none. The search tries a grid
//! of rules on one split (the tuned one) and reports each rule on both, so the held-out
//! figure measures a rule that never saw it.

use crate::decompose::decompose;
use crate::meaning::{MeaningRule, Ranked, accept};
use crate::offline::OfflineReasoner;
use crate::suite::{HouseTasks, Split, TaskKind};

/// One sub-task read by meaning.
#[derive(Debug, Clone)]
pub struct Case {
    /// Task id.
    pub task: String,
    /// Its split.
    pub split: Split,
    /// The graph's categories ranked against the sub-task, each marked eligible or not.
    pub ranking: Vec<(Ranked, bool)>,
    /// The tags that serve it; empty for an unservable task.
    pub serving: Vec<String>,
}

impl Case {
    /// Whether `rule` gets this case right.
    pub fn right(&self, rule: &MeaningRule) -> bool {
        let ranked: Vec<Ranked> = self.ranking.iter().map(|(r, _)| r.clone()).collect();
        let eligible = |tag: &str| self.ranking.iter().any(|(r, e)| *e && r.tag == tag);
        let accepted = accept(&ranked, eligible, rule);
        if self.serving.is_empty() {
            accepted.is_empty()
        } else {
            !accepted.is_empty() && accepted.iter().all(|r| self.serving.contains(&r.tag))
        }
    }
}

/// The cases of `suite`: its sub-tasks that `reasoner` reads by meaning, where a task's
/// sub-tasks pair one to one with its accepted groups (or the task is unservable).
pub fn cases(suite: &[HouseTasks], reasoner: &OfflineReasoner) -> Result<Vec<Case>, String> {
    let mut out = Vec::new();
    for house in suite {
        let graph = &house.graph;
        for task in &house.tasks {
            let parts = decompose(&task.instruction);
            let unservable = task.kind == TaskKind::Unservable;
            if !unservable && parts.len() != task.accepted.len() {
                continue;
            }
            for (j, part) in parts.iter().enumerate() {
                let (_, ranking) = reasoner
                    .understand(part, graph)
                    .map_err(|e| format!("{}: {e}", task.id))?;
                let Some(ranking) = ranking else { continue };
                let mut serving: Vec<String> = Vec::new();
                for id in task.accepted.get(j).into_iter().flatten() {
                    if let Some(node) = graph.node(id)
                        && !serving.contains(&node.tag)
                    {
                        serving.push(node.tag.clone());
                    }
                }
                out.push(Case {
                    task: task.id.clone(),
                    split: task.split,
                    ranking,
                    serving,
                });
            }
        }
    }
    Ok(out)
}

/// Cases of `split` that `rule` gets right, and how many there are.
pub fn score(cases: &[Case], split: Split, rule: &MeaningRule) -> (usize, usize) {
    let set: Vec<&Case> = cases.iter().filter(|c| c.split == split).collect();
    (set.iter().filter(|c| c.right(rule)).count(), set.len())
}

/// Every rule of the grid (cosine 0.20–0.50 by 0.02, z 1.0–4.0 by 0.2, band 0–0.08 by
/// 0.01, at most [`MeaningRule::CALIBRATED`]'s categories) with its score on `split`,
/// best first; ties keep the stricter rule (higher cosine, then z, then narrower band).
pub fn search(cases: &[Case], split: Split) -> Vec<(MeaningRule, usize)> {
    let mut scored = Vec::new();
    for c in 0..=15 {
        for z in 0..=15 {
            for b in 0..=8 {
                let rule = MeaningRule {
                    min_cosine: 0.50 - 0.02 * c as f32,
                    min_z: 4.0 - 0.2 * z as f32,
                    band: 0.01 * b as f32,
                    max_categories: MeaningRule::CALIBRATED.max_categories,
                };
                scored.push((rule, score(cases, split, &rule).0));
            }
        }
    }
    // Stable: the grid's order (strictest first) breaks ties.
    scored.sort_by_key(|s| std::cmp::Reverse(s.1));
    scored
}
