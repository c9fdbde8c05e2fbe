//! Lockstep planning (D9): many planners step together, and each round's edges of all
//! of them go to the evaluator in one batch.

use crate::cost::{EdgeEval, EdgeEvaluator, EdgeQuery};
use crate::error::{Error, Result};

/// The buffers of lockstep planning (D9): per round, every planner still proposing adds
/// its edges to one batch, the batch goes to the evaluator, and each planner takes back
/// its slice of the results. A planner that proposes nothing is done.
#[derive(Default)]
pub(crate) struct Batch {
    queries: Vec<EdgeQuery>,
    caps: Vec<f64>,
    results: Vec<EdgeEval>,
    ranges: Vec<(usize, usize, usize)>,
    active: Vec<bool>,
}

impl Batch {
    /// Steps `planners` until none proposes an edge.
    pub(crate) fn run<P>(
        &mut self,
        planners: &mut [P],
        eval: &dyn EdgeEvaluator,
        mut propose: impl FnMut(&mut P, &mut Vec<EdgeQuery>) -> bool,
        accept: impl FnMut(&mut P, &[EdgeEval]),
    ) -> Result<()> {
        self.run_capped(
            planners,
            eval,
            |p, q, caps| {
                let more = propose(p, q);
                caps.resize(q.len(), f64::INFINITY);
                more
            },
            accept,
        )
    }

    /// [`Batch::run`] where each proposed edge comes with a cost cap
    /// ([`EdgeEvaluator::evaluate_capped`]; `propose` pushes one cap per query).
    pub(crate) fn run_capped<P>(
        &mut self,
        planners: &mut [P],
        eval: &dyn EdgeEvaluator,
        mut propose: impl FnMut(&mut P, &mut Vec<EdgeQuery>, &mut Vec<f64>) -> bool,
        mut accept: impl FnMut(&mut P, &[EdgeEval]),
    ) -> Result<()> {
        self.active.clear();
        self.active.resize(planners.len(), true);
        loop {
            self.queries.clear();
            self.caps.clear();
            self.ranges.clear();
            for (i, p) in planners.iter_mut().enumerate() {
                if !self.active[i] {
                    continue;
                }
                let start = self.queries.len();
                if propose(p, &mut self.queries, &mut self.caps) {
                    self.ranges.push((i, start, self.queries.len()));
                } else {
                    self.active[i] = false;
                }
                if self.caps.len() != self.queries.len() {
                    return Err(Error::Input(format!(
                        "a planner proposed {} caps for {} edges",
                        self.caps.len(),
                        self.queries.len()
                    )));
                }
            }
            if self.ranges.is_empty() {
                return Ok(());
            }
            if self.caps.iter().all(|c| c.is_infinite()) {
                eval.evaluate(&self.queries, &mut self.results)?;
            } else {
                eval.evaluate_capped(&self.queries, &self.caps, &mut self.results)?;
            }
            if self.results.len() != self.queries.len() {
                return Err(Error::Input(format!(
                    "edge evaluator returned {} results for {} edges",
                    self.results.len(),
                    self.queries.len()
                )));
            }
            for &(i, a, b) in &self.ranges {
                accept(&mut planners[i], &self.results[a..b]);
            }
        }
    }
}
