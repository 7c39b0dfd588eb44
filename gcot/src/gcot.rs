//! GCOT, graph chain-of-thought replanning (Section IV-B of the SERP paper).
//!
//! ```text
//! instruction ──decompose──► sub-tasks I₁ … I_N
//!   for each unplanned Iⱼ:  Retrieve_Element (top-k by embedding, minus rejected)
//!                          → Element_Feature (each candidate's feature line)
//!                          → select (reasoner) → Element_Graph_Formation 𝒢̂ⱼ
//!                          → plan Iⱼ over 𝒢̂ⱼ (reasoner), check it against 𝒢
//!   not plannable → reject those elements, note why, resample with a larger k
//! merge the sub-task plans in order → one plan over 𝒢̂ = ∪ 𝒢̂ⱼ
//! ```
//!
//! Each sub-task is planned over its own part 𝒢̂ⱼ of the distilled graph, so a call sends
//! only the elements that sub-task needs; the merge is a concatenation checked once more
//! against the graph (routes between sub-tasks), which needs no model. The context the
//! reasoner sees grows with every failed attempt ("not plannable: …", feedback), as the
//! paper's "samples again with the accumulated context". Graph tokens are booked per
//! call: the candidates' feature lines of a selection, the rendered 𝒢̂ⱼ of a plan.

use std::collections::BTreeSet;

use serp_gcot_api::Selection;

use crate::decompose::{MAX_SUBTASKS, has_word};
use crate::features::element_line;
use crate::graph::SceneGraph;
use crate::plan::{Visits, assemble};
use crate::planner::{Account, Limits, PlanFailure, Planned, Scene, ask_plan, model_failure};
use crate::reason::{Candidate, PlanQuestion, Reasoner, SelectQuestion};
use crate::retrieve::ROOMS_AND_OBJECTS;
use crate::view::GraphView;

/// How many candidates a sub-task retrieves on its first attempt; each further attempt
/// retrieves this many more.
pub const DEFAULT_TOP_K: usize = 3;

/// One sub-task's progress through the iterations.
#[derive(Default)]
struct Subtask {
    text: String,
    /// Elements that failed an attempt; never offered again.
    rejected: BTreeSet<String>,
    /// The nodes to visit and the distilled graph they were planned over, once planned.
    planned: Option<(Vec<String>, GraphView)>,
    /// What the planning selection kept.
    selected: Vec<String>,
}

/// A GCOT request: plans `task` from room `start_room` over `scene`.
pub struct Gcot<'a> {
    /// The graph and its index.
    pub scene: Scene<'a>,
    /// Who answers the questions.
    pub reasoner: &'a dyn Reasoner,
    /// Iterations, time, robot width.
    pub limits: Limits,
    /// Candidates per sub-task on the first attempt.
    pub top_k: usize,
}

impl Gcot<'_> {
    /// Plans `task` from `start_room`, with `context` (what earlier requests of the same
    /// session learnt) given to the reasoner from the start.
    pub fn plan(
        &self,
        task: &str,
        start_room: &str,
        context: &[String],
    ) -> Result<Planned, PlanFailure> {
        let mut account = Account::new(&self.scene, &self.limits);
        let texts = self.decompose(task, &mut account)?;
        let queries: Vec<String> = texts
            .iter()
            .map(|t| self.reasoner.retrieval_query(t, self.scene.graph))
            .collect();
        let vectors = self
            .scene
            .embedder
            .embed_batch(&queries.iter().map(String::as_str).collect::<Vec<_>>())
            .map_err(|e| PlanFailure::Model(format!("embedding the sub-tasks: {e}")))?;
        let mut subtasks: Vec<Subtask> = texts
            .iter()
            .map(|t| Subtask {
                text: t.clone(),
                ..Subtask::default()
            })
            .collect();
        let mut notes = context.to_vec();
        let mut iterations = 0;
        while iterations < self.limits.max_iterations
            && subtasks.iter().any(|s| s.planned.is_none())
        {
            iterations += 1;
            let k = self.top_k * iterations as usize;
            for (s, vector) in subtasks.iter_mut().zip(&vectors) {
                if s.planned.is_none() {
                    self.attempt(task, start_room, s, vector, k, &mut notes, &mut account)?;
                }
            }
        }
        if let Some(s) = subtasks.iter().find(|s| s.planned.is_none()) {
            let why = notes.last().cloned().unwrap_or_default();
            return Err(PlanFailure::NotPlannable(format!("{:?}: {why}", s.text)));
        }
        self.merge(texts, subtasks, start_room, account, iterations)
    }

    /// The sub-tasks of `task`, asking again (with the reason) after an invalid answer.
    /// No valid decomposition in every try is not plannable (422), like a plan answer that
    /// stays invalid: the instruction names no goal ("then"), and asking the same request
    /// again gets the same answer (the offline reasoner is deterministic, models answer at
    /// temperature 0), so it must not be the retryable model error.
    fn decompose(&self, task: &str, account: &mut Account) -> Result<Vec<String>, PlanFailure> {
        let mut why = String::new();
        for _ in 0..self.limits.max_iterations.max(1) {
            account.check_time()?;
            match self.reasoner.decompose(task) {
                Ok(answer) => {
                    let parts = account.book(0, answer);
                    why = if !(1..=MAX_SUBTASKS).contains(&parts.len()) {
                        format!("{} sub-tasks", parts.len())
                    } else if let Some(wordless) = parts.iter().find(|p| !has_word(p)) {
                        format!("sub-task {wordless:?} has no words")
                    } else {
                        return Ok(parts);
                    };
                }
                Err(e) => why = model_failure(e)?,
            }
        }
        Err(PlanFailure::NotPlannable(format!(
            "no valid decomposition of the instruction: {why}"
        )))
    }

    /// One attempt at sub-task `s`: retrieve, select, distil, plan, check.
    #[allow(clippy::too_many_arguments)]
    fn attempt(
        &self,
        task: &str,
        start_room: &str,
        s: &mut Subtask,
        vector: &[f32],
        k: usize,
        notes: &mut Vec<String>,
        account: &mut Account,
    ) -> Result<(), PlanFailure> {
        let graph = self.scene.graph;
        let candidates = self.candidates(s, vector, k)?;
        if candidates.is_empty() {
            notes.push(format!("{}: nothing left to retrieve", s.text));
            return Ok(());
        }
        account.check_time()?;
        let lines: String = candidates.iter().map(|c| format!("{}\n", c.text)).collect();
        let question = SelectQuestion {
            task,
            subtask: &s.text,
            candidates: &candidates,
            context: notes,
            graph,
        };
        let selected = match self.reasoner.select(&question) {
            Ok(answer) => account.book(self.scene.counter.count(&lines), answer),
            Err(e) => {
                notes.push(format!("{}: {}", s.text, model_failure(e)?));
                return Ok(());
            }
        };
        let offered = |id: &String| candidates.iter().any(|c| &c.id == id);
        if selected.is_empty() || !selected.iter().all(offered) {
            s.rejected.extend(candidates.iter().map(|c| c.id.clone()));
            let why = self.reasoner.unserved(&s.text, graph);
            let why = why.unwrap_or_else(|| "none of the selection fits".to_owned());
            notes.push(format!("{}: {why}", s.text));
            return Ok(());
        }
        let view = GraphView::subset(graph, &selected)
            .map_err(|e| PlanFailure::NotPlannable(e.to_string()))?;
        match self.plan_over(task, start_room, s, &view, notes, account)? {
            Some(visit) => {
                s.planned = Some((visit, view));
                s.selected = selected;
            }
            None => s.rejected.extend(selected),
        }
        Ok(())
    }

    /// The `k` best candidates for `s` not rejected yet, with their feature lines.
    fn candidates(
        &self,
        s: &Subtask,
        vector: &[f32],
        k: usize,
    ) -> Result<Vec<Candidate>, PlanFailure> {
        let hits = self
            .scene
            .index
            .retrieve_embedded(vector, k + s.rejected.len(), &ROOMS_AND_OBJECTS)
            .map_err(|e| PlanFailure::Model(format!("retrieval: {e}")))?;
        let graph = self.scene.graph;
        hits.into_iter()
            .filter(|h| !s.rejected.contains(&h.id))
            .take(k)
            .map(|h| {
                let text = element_line(graph, &h.id)
                    .map_err(|e| PlanFailure::NotPlannable(e.to_string()))?;
                Ok(Candidate {
                    id: h.id,
                    kind: h.kind,
                    text,
                    similarity: h.similarity,
                })
            })
            .collect()
    }

    /// Plans sub-task `s` over `view` and checks the answer; `None` (with a note) when
    /// the view does not make a plan.
    fn plan_over(
        &self,
        task: &str,
        start_room: &str,
        s: &Subtask,
        view: &GraphView,
        notes: &mut Vec<String>,
        account: &mut Account,
    ) -> Result<Option<Vec<String>>, PlanFailure> {
        let graph = self.scene.graph;
        let question = PlanQuestion {
            task,
            goal: &s.text,
            graph,
            view,
            start_room: Some(start_room),
            context: notes,
        };
        let Some(visit) = ask_plan(&self.scene, self.reasoner, &question, account)?
            .map_err(|why| notes.push(format!("{}: {why}", s.text)))
            .ok()
        else {
            return Ok(None);
        };
        let goal = [Visits {
            subtask: 0,
            ids: visit.clone(),
        }];
        match assemble(graph, start_room, &goal, self.limits.robot_width) {
            Ok(_) => Ok(Some(visit)),
            Err(why) => {
                notes.push(format!("{}: {why}", s.text));
                Ok(None)
            }
        }
    }

    /// Merges the sub-task plans in order into one plan over 𝒢̂ = ∪ 𝒢̂ⱼ.
    fn merge(
        &self,
        texts: Vec<String>,
        subtasks: Vec<Subtask>,
        start_room: &str,
        account: Account,
        iterations: u32,
    ) -> Result<Planned, PlanFailure> {
        let graph: &SceneGraph = self.scene.graph;
        let mut visits = Vec::new();
        let mut distilled: BTreeSet<String> = BTreeSet::new();
        let mut selected = Vec::new();
        for (j, s) in subtasks.into_iter().enumerate() {
            for id in s.selected {
                let rule = self.reasoner.selection_rule(&s.text, &id, graph);
                let rule = rule.unwrap_or_else(|| "model".to_owned());
                selected.push(Selection {
                    subtask: j,
                    id,
                    rule,
                });
            }
            if let Some((ids, view)) = s.planned {
                distilled.extend(view.ids().map(str::to_owned));
                visits.push(Visits { subtask: j, ids });
            }
        }
        let steps = assemble(graph, start_room, &visits, self.limits.robot_width)
            .map_err(|why| PlanFailure::NotPlannable(why.0))?;
        let view = GraphView::subset(graph, &distilled)
            .map_err(|e| PlanFailure::NotPlannable(e.to_string()))?;
        Ok(Planned {
            subtasks: texts,
            steps,
            view,
            rgtr: account.rgtr,
            usage: account.usage,
            iterations,
            selected,
        })
    }
}
