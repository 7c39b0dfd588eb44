//! The SayPlan baseline (Rana et al., 2023) on the same graph, reasoner and token count
//! as GCOT.
//!
//! ```text
//! collapsed graph (floors, rooms, object counts)
//!   semantic search: the reasoner expands a room (shows its objects) or contracts one
//!   (hides them again), remembering what it explored, until it says done
//!   plan: the reasoner names the nodes to visit over the current view
//!   verify: the plan is checked against the graph (nodes exist, routes open);
//!   a failure goes into the memory and the search and plan run again (≤ 5 replans)
//! ```
//!
//! Every search step and plan sends the whole current view, which is why SayPlan spends
//! more graph tokens than GCOT's element-level distillation.

use crate::graph::NodeKind;
use crate::offline::expanded_note;
use crate::plan::{Visits, assemble};
use crate::planner::{Account, Limits, PlanFailure, Planned, Scene, ask_plan, model_failure};
use crate::reason::{Explore, ExploreQuestion, PlanQuestion, Reasoner};
use crate::view::GraphView;

/// Most replans after a failed verification (SayPlan's iterative replanning).
pub const MAX_REPLANS: u32 = 5;

/// A SayPlan request over `scene`.
pub struct SayPlan<'a> {
    /// The graph and its index (the index is not used: SayPlan searches by expanding).
    pub scene: Scene<'a>,
    /// Who answers the questions.
    pub reasoner: &'a dyn Reasoner,
    /// Time and robot width (`max_iterations` is not used: replans are bounded by
    /// [`MAX_REPLANS`]).
    pub limits: Limits,
}

impl SayPlan<'_> {
    /// Plans `task` from `start_room`; `context` starts the memory.
    pub fn plan(
        &self,
        task: &str,
        start_room: &str,
        context: &[String],
    ) -> Result<Planned, PlanFailure> {
        let graph = self.scene.graph;
        let mut account = Account::new(&self.scene, &self.limits);
        let mut view = GraphView::collapsed(graph);
        let mut memory = context.to_vec();
        // Each room can be expanded and contracted once, plus the final "done".
        let search_steps = 2 * graph.rooms().count() + 1;
        for replan in 0..=MAX_REPLANS {
            self.search(
                task,
                start_room,
                &mut view,
                &mut memory,
                search_steps,
                &mut account,
            )?;
            if let Some(visit) =
                self.plan_once(task, start_room, &view, &mut memory, &mut account)?
            {
                let goal = [Visits {
                    subtask: 0,
                    ids: visit,
                }];
                match assemble(graph, start_room, &goal, self.limits.robot_width) {
                    Ok(steps) => {
                        return Ok(Planned {
                            subtasks: vec![task.to_owned()],
                            steps,
                            view,
                            rgtr: account.rgtr,
                            usage: account.usage,
                            iterations: replan + 1,
                            selected: Vec::new(),
                        });
                    }
                    Err(why) => memory.push(format!("verification failed: {why}")),
                }
            }
        }
        let why = memory.last().cloned().unwrap_or_default();
        Err(PlanFailure::NotPlannable(format!(
            "{MAX_REPLANS} replans: {why}"
        )))
    }

    /// The semantic search: expand and contract rooms until the reasoner is done (or
    /// `steps` questions were asked).
    fn search(
        &self,
        task: &str,
        start_room: &str,
        view: &mut GraphView,
        memory: &mut Vec<String>,
        steps: usize,
        account: &mut Account,
    ) -> Result<(), PlanFailure> {
        let graph = self.scene.graph;
        for _ in 0..steps {
            account.check_time()?;
            let question = ExploreQuestion {
                task,
                graph,
                view,
                start_room: Some(start_room),
                memory,
            };
            let tokens = self.scene.counter.view_tokens(graph, view);
            let step = match self.reasoner.explore(&question) {
                Ok(answer) => account.book(tokens, answer),
                Err(e) => {
                    memory.push(model_failure(e)?);
                    continue;
                }
            };
            let room = match &step {
                Explore::Done => return Ok(()),
                Explore::Expand(room) | Explore::Contract(room) => room.clone(),
            };
            if graph.kind(&room) != Some(NodeKind::Room) {
                memory.push(format!("{room} is not a room"));
                continue;
            }
            let changed = match step {
                Explore::Expand(_) => view.expand(graph, &room).map(|()| expanded_note(&room)),
                _ => view
                    .contract(graph, &room)
                    .map(|()| format!("contracted {room}")),
            };
            memory.push(changed.map_err(|e| PlanFailure::NotPlannable(e.to_string()))?);
        }
        Ok(())
    }

    /// One plan over the view; `None` (with a memory line) when the reasoner finds none
    /// or names a node it was not shown.
    fn plan_once(
        &self,
        task: &str,
        start_room: &str,
        view: &GraphView,
        memory: &mut Vec<String>,
        account: &mut Account,
    ) -> Result<Option<Vec<String>>, PlanFailure> {
        let question = PlanQuestion {
            task,
            goal: task,
            graph: self.scene.graph,
            view,
            start_room: Some(start_room),
            context: memory,
        };
        Ok(ask_plan(&self.scene, self.reasoner, &question, account)?
            .map_err(|why| memory.push(format!("no plan: {why}")))
            .ok())
    }
}
