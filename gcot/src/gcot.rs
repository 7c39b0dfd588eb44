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
            let mut chosen: Vec<(usize, Vec<String>)> = Vec::new();
            for (j, (s, vector)) in subtasks.iter_mut().zip(&vectors).enumerate() {
                if s.planned.is_none()
                    && let Some(selected) =
                        self.select(task, s, vector, k, &mut notes, &mut account)?
                {
                    chosen.push((j, selected));
                }
            }
            let together = chosen.len() > 1
                && self.plan_together(
                    task,
                    start_room,
                    &mut subtasks,
                    &chosen,
                    &mut notes,
                    &mut account,
                )?;
            if !together {
                for (j, selected) in chosen {
                    self.plan_alone(
                        task,
                        start_room,
                        &mut subtasks[j],
                        selected,
                        &mut notes,
                        &mut account,
                    )?;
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

    /// Sub-task `s`'s selection among its `k` best candidates not rejected yet, or
    /// `None` (with a note) when none fits.
    fn select(
        &self,
        task: &str,
        s: &mut Subtask,
        vector: &[f32],
        k: usize,
        notes: &mut Vec<String>,
        account: &mut Account,
    ) -> Result<Option<Vec<String>>, PlanFailure> {
        let graph = self.scene.graph;
        let candidates = self.candidates(s, vector, k)?;
        if candidates.is_empty() {
            notes.push(format!("{}: nothing left to retrieve", s.text));
            return Ok(None);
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
                return Ok(None);
            }
        };
        let offered = |id: &String| candidates.iter().any(|c| &c.id == id);
        if selected.is_empty() || !selected.iter().all(offered) {
            s.rejected.extend(candidates.iter().map(|c| c.id.clone()));
            let why = self.reasoner.unserved(&s.text, graph);
            let why = why.unwrap_or_else(|| "none of the selection fits".to_owned());
            notes.push(format!("{}: {why}", s.text));
            return Ok(None);
        }
        Ok(Some(selected))
    }

    /// Plans sub-task `s` alone over the part `selected` distils, and checks it.
    fn plan_alone(
        &self,
        task: &str,
        start_room: &str,
        s: &mut Subtask,
        selected: Vec<String>,
        notes: &mut Vec<String>,
        account: &mut Account,
    ) -> Result<(), PlanFailure> {
        let graph = self.scene.graph;
        let view = GraphView::subset(graph, &selected)
            .map_err(|e| PlanFailure::NotPlannable(e.to_string()))?;
        match self.plan_over(task, start_room, &s.text, &view, notes, account)? {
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

    /// Plans `goal` (one sub-task, or several joined by "; ") over `view` and checks the
    /// answer; `None` (with a note) when the view does not make a plan.
    fn plan_over(
        &self,
        task: &str,
        start_room: &str,
        goal: &str,
        view: &GraphView,
        notes: &mut Vec<String>,
        account: &mut Account,
    ) -> Result<Option<Vec<String>>, PlanFailure> {
        let graph = self.scene.graph;
        let question = PlanQuestion {
            task,
            goal,
            graph,
            view,
            start_room: Some(start_room),
            context: notes,
        };
        let Some(visit) = ask_plan(&self.scene, self.reasoner, &question, account)?
            .map_err(|why| notes.push(format!("{goal}: {why}")))
            .ok()
        else {
            return Ok(None);
        };
        let visits = [Visits {
            subtask: 0,
            ids: visit.clone(),
        }];
        match assemble(graph, start_room, &visits, self.limits.robot_width) {
            Ok(_) => Ok(Some(visit)),
            Err(why) => {
                notes.push(format!("{goal}: {why}"));
                Ok(None)
            }
        }
    }

    /// Plans the `chosen` sub-tasks (index, selection), in order, with one question over
    /// the union of the parts their selections distil — one view sent, not one per
    /// sub-task — and splits the answer back into them. `false` (nothing planned, a note)
    /// when there is no plan or it does not split into one part per sub-task, in order;
    /// each is then planned alone.
    fn plan_together(
        &self,
        task: &str,
        start_room: &str,
        subtasks: &mut [Subtask],
        chosen: &[(usize, Vec<String>)],
        notes: &mut Vec<String>,
        account: &mut Account,
    ) -> Result<bool, PlanFailure> {
        let graph = self.scene.graph;
        let union: BTreeSet<&String> = chosen.iter().flat_map(|(_, ids)| ids).collect();
        let view = GraphView::subset(graph, union)
            .map_err(|e| PlanFailure::NotPlannable(e.to_string()))?;
        let texts: Vec<&str> = chosen
            .iter()
            .map(|(j, _)| subtasks[*j].text.as_str())
            .collect();
        let goal = texts.join("; ");
        let Some(visit) = self.plan_over(task, start_room, &goal, &view, notes, account)? else {
            return Ok(false);
        };
        let Some(parts) = split_visits(&visit, chosen) else {
            notes.push(format!(
                "{goal}: the plan does not serve each sub-task in turn"
            ));
            return Ok(false);
        };
        for ((j, selected), ids) in chosen.iter().zip(parts) {
            let part = GraphView::subset(graph, selected)
                .map_err(|e| PlanFailure::NotPlannable(e.to_string()))?;
            subtasks[*j].planned = Some((ids, part));
            subtasks[*j].selected.clone_from(selected);
        }
        Ok(true)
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

/// `visit` split into one part per chosen sub-task, in order: each node goes to the first
/// sub-task from the current one on whose selection holds it (rooms on the way go with the
/// node they lead to), and the next node is looked for from the sub-task after it. `None`
/// when a sub-task gets nothing or rooms are left over at the end.
fn split_visits(visit: &[String], chosen: &[(usize, Vec<String>)]) -> Option<Vec<Vec<String>>> {
    let mut parts: Vec<Vec<String>> = vec![Vec::new(); chosen.len()];
    let mut next = 0;
    let mut on_the_way: Vec<String> = Vec::new();
    for id in visit {
        match (next..chosen.len()).find(|&k| chosen[k].1.contains(id)) {
            Some(k) => {
                parts[k].append(&mut on_the_way);
                parts[k].push(id.clone());
                next = k + 1;
            }
            None => on_the_way.push(id.clone()),
        }
    }
    (on_the_way.is_empty() && parts.iter().all(|p| !p.is_empty())).then_some(parts)
}

#[cfg(test)]
mod tests {
    use super::split_visits;

    fn ids(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn a_joint_plan_splits_into_its_sub_tasks_in_order() {
        let chosen = [(0, ids(&["kitchen"])), (2, ids(&["cup_1", "cup_2"]))];
        let parts = split_visits(&ids(&["kitchen", "kitchen", "cup_2"]), &chosen).unwrap();
        assert_eq!(parts, [ids(&["kitchen"]), ids(&["kitchen", "cup_2"])]);
        // The same node serving two sub-tasks is visited for each.
        let twice = [(0, ids(&["sink"])), (1, ids(&["sink"]))];
        assert_eq!(
            split_visits(&ids(&["bath", "sink", "sink"]), &twice).unwrap(),
            [ids(&["bath", "sink"]), ids(&["sink"])]
        );
        // Out of order, a sub-task left without a visit, rooms left at the end: no split.
        assert!(split_visits(&ids(&["cup_1", "kitchen"]), &chosen).is_none());
        assert!(split_visits(&ids(&["kitchen"]), &chosen).is_none());
        assert!(split_visits(&ids(&["kitchen", "cup_1", "hall"]), &chosen).is_none());
    }
}
