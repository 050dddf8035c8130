//! A multi-agent plan as LaCAM's search and the refinement both produce it: one
//! configuration (every agent's cell index) per time step, with its costs — sum of costs,
//! sum of loss (LaCAM*'s edge cost, Okumura IJCAI 2023) and makespan.

/// A plan: the configuration at every time step, flat (agents cells per step).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Plan {
    agents: usize,
    cells: Vec<u32>,
}

impl Plan {
    /// A plan from configurations (each `agents` long, concatenated).
    ///
    /// # Panics
    /// When `cells` is not a whole number of configurations.
    pub fn from_configs(agents: usize, cells: Vec<u32>) -> Self {
        assert!(agents == 0 || cells.len().is_multiple_of(agents));
        Self { agents, cells }
    }

    /// Number of time steps (configurations), start included.
    pub fn len(&self) -> usize {
        self.cells.len().checked_div(self.agents).unwrap_or(0)
    }

    /// True for a plan without configurations.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Number of agents.
    pub fn agents(&self) -> usize {
        self.agents
    }

    /// The configuration at step `t` (cell indices).
    pub fn config(&self, t: usize) -> &[u32] {
        &self.cells[t * self.agents..(t + 1) * self.agents]
    }

    /// Cell index of `agent` at step `t`, the last one after the plan ends.
    pub fn cell(&self, agent: usize, t: usize) -> u32 {
        let t = t.min(self.len().saturating_sub(1));
        self.cells[t * self.agents + agent]
    }

    /// Sum of costs: Σ over agents of the first step from which it stays on its goal.
    pub fn sum_of_costs(&self, goals: &[u32]) -> u64 {
        (0..self.agents)
            .map(|i| {
                (0..self.len())
                    .rposition(|t| self.cell(i, t) != goals[i])
                    .map_or(0, |t| t as u64 + 1)
            })
            .sum()
    }

    /// Sum of loss: Σ over steps and agents of moves and waits off the goal.
    pub fn sum_of_loss(&self, goals: &[u32]) -> u64 {
        (1..self.len())
            .map(|t| edge_cost(self.config(t - 1), self.config(t), goals))
            .sum()
    }

    /// Makespan: the number of steps.
    pub fn makespan(&self) -> usize {
        self.len().saturating_sub(1)
    }
}

/// LaCAM*'s edge cost: agents that are not waiting on their goal.
#[inline]
pub fn edge_cost(from: &[u32], to: &[u32], goals: &[u32]) -> u64 {
    from.iter()
        .zip(to)
        .zip(goals)
        .filter(|((a, b), g)| !(a == g && b == g))
        .count() as u64
}
