//! The grid step rules of the reference DCC environment (thesis §2.3), without its agent-0
//! swap bug: moves out of the map or into an obstacle revert; swapping pairs revert; then
//! vertex conflicts are resolved until none remain — if every contender moves, the lowest
//! index wins, if the cell is held by an agent that stays (or was reverted) every mover into
//! it reverts — and reversions cascade. Following into a vacated cell and rotations of three
//! or more agents are allowed.
//!
//! A mover's fate is decided only at its target cell, and an occupant can only change from
//! moving to reverted, so the fixpoint is unique and this worklist implementation gives the
//! same result as the reference's scan-and-restart loop in O(agents) per tick.

use panofleet_engine::prelude::{Action, Cell, GridMap, RewardTable};

const NONE: u32 = u32::MAX;

/// Reusable buffers of the resolver (no allocation per tick once warmed up).
#[derive(Default, Debug, Clone)]
pub struct MoveScratch {
    /// Cell → agent standing there at the tick's start.
    occupant: Vec<u32>,
    /// Cell → first mover targeting it (linked through `next_mover`).
    first_mover: Vec<u32>,
    next_mover: Vec<u32>,
    moving: Vec<bool>,
    touched: Vec<u32>,
    worklist: Vec<u32>,
    queued: Vec<bool>,
}

/// Result of one step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepResult {
    /// Cell of each agent after the step.
    pub next: Vec<Cell>,
    /// Reward of each agent.
    pub rewards: Vec<f32>,
    /// Whether each agent's move was reverted.
    pub reverted: Vec<bool>,
    /// Whether every agent stands on its goal after the step.
    pub all_on_goal: bool,
}

/// Applies one joint action under the reference rules.
pub fn resolve_moves(
    map: &GridMap,
    positions: &[Cell],
    goals: &[Cell],
    actions: &[Action],
    rewards: &RewardTable,
    scratch: &mut MoveScratch,
    out: &mut StepResult,
) {
    let n = positions.len();
    assert_eq!(goals.len(), n, "one goal per agent");
    assert_eq!(actions.len(), n, "one action per agent");
    let cells = map.len();
    let s = scratch;
    if s.occupant.len() != cells {
        s.occupant = vec![NONE; cells];
        s.first_mover = vec![NONE; cells];
        s.queued = vec![false; cells];
    }
    s.next_mover.clear();
    s.next_mover.resize(n, NONE);
    s.moving.clear();
    s.moving.resize(n, false);
    s.touched.clear();
    s.worklist.clear();
    out.next.clear();
    out.next.extend_from_slice(positions);
    out.rewards.clear();
    out.rewards.resize(n, 0.0);
    out.reverted.clear();
    out.reverted.resize(n, false);

    for (i, p) in positions.iter().enumerate() {
        let c = map.index(*p);
        s.occupant[c] = i as u32;
        s.touched.push(c as u32);
    }

    // Stays, and moves out of the map or into obstacles.
    for i in 0..n {
        let a = actions[i];
        if a == Action::Stay {
            out.rewards[i] = if positions[i] == goals[i] {
                rewards.stay_on_goal
            } else {
                rewards.stay_off_goal
            };
            continue;
        }
        let target = positions[i].step(a);
        if !map.is_free(target) {
            out.rewards[i] = rewards.collision;
            out.reverted[i] = true;
            continue;
        }
        out.rewards[i] = rewards.step;
        out.next[i] = target;
        s.moving[i] = true;
    }

    // Swaps: i moves onto j's cell while j moves onto i's.
    for i in 0..n {
        if !s.moving[i] {
            continue;
        }
        let j = s.occupant[map.index(out.next[i])];
        if j != NONE
            && j as usize != i
            && s.moving[j as usize]
            && out.next[j as usize] == positions[i]
        {
            for k in [i, j as usize] {
                s.moving[k] = false;
                out.next[k] = positions[k];
                out.rewards[k] = rewards.collision;
                out.reverted[k] = true;
            }
        }
    }

    // Movers by target cell, in index order (pushed in reverse so the list is ascending).
    for i in (0..n).rev() {
        if s.moving[i] {
            let c = map.index(out.next[i]);
            if s.first_mover[c] == NONE {
                s.touched.push(c as u32);
            }
            s.next_mover[i] = s.first_mover[c];
            s.first_mover[c] = i as u32;
        }
    }

    // Cells with a conflict: a held cell whose occupant does not move, or two or more movers.
    for i in 0..n {
        if s.moving[i] {
            let c = map.index(out.next[i]);
            if !s.queued[c] {
                let occ = s.occupant[c];
                let held = occ != NONE && !s.moving[occ as usize];
                let several = s.next_mover[s.first_mover[c] as usize] != NONE;
                if held || several {
                    s.queued[c] = true;
                    s.worklist.push(c as u32);
                }
            }
        }
    }

    while let Some(c) = s.worklist.pop() {
        let c = c as usize;
        s.queued[c] = false;
        let occ = s.occupant[c];
        let held = occ != NONE && !s.moving[occ as usize];
        // Live movers into c, ascending.
        let mut m = s.first_mover[c];
        let mut winner_kept = held; // when held, nobody is kept
        while m != NONE {
            let mi = m as usize;
            let next = s.next_mover[mi];
            if s.moving[mi] {
                if !winner_kept {
                    winner_kept = true; // lowest-index live mover wins
                } else {
                    s.moving[mi] = false;
                    out.next[mi] = positions[mi];
                    out.rewards[mi] = rewards.collision;
                    out.reverted[mi] = true;
                    // mi is back home: a conflict for anyone moving into its cell.
                    let home = map.index(positions[mi]);
                    if s.first_mover[home] != NONE && !s.queued[home] {
                        s.queued[home] = true;
                        s.worklist.push(home as u32);
                    }
                }
            }
            m = next;
        }
    }

    out.all_on_goal = out.next.iter().zip(goals).all(|(a, b)| a == b);
    if out.all_on_goal {
        out.rewards.fill(rewards.finish);
    }

    for &c in &s.touched {
        s.occupant[c as usize] = NONE;
        s.first_mover[c as usize] = NONE;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(map: &[&str], pos: &[(i32, i32)], goals: &[(i32, i32)], acts: &[Action]) -> StepResult {
        let rows: Vec<String> = map.iter().map(|s| s.to_string()).collect();
        let map = panofleet_engine::map::parse_ascii_rows(
            &rows,
            &panofleet_engine::map::Origin::Code,
            1,
            1,
        )
        .unwrap();
        let p: Vec<Cell> = pos.iter().map(|&(r, c)| Cell::new(r, c)).collect();
        let g: Vec<Cell> = goals.iter().map(|&(r, c)| Cell::new(r, c)).collect();
        let mut out = StepResult::default();
        resolve_moves(
            &map,
            &p,
            &g,
            acts,
            &RewardTable::default(),
            &mut MoveScratch::default(),
            &mut out,
        );
        out
    }

    use Action::*;

    #[test]
    fn agent_waits_when_cell_taken_by_a_staying_agent() {
        let r = run(
            &["..."],
            &[(0, 0), (0, 1)],
            &[(0, 2), (0, 1)],
            &[Right, Stay],
        );
        assert_eq!(r.next, vec![Cell::new(0, 0), Cell::new(0, 1)]);
        assert!(r.reverted[0] && !r.reverted[1]);
        assert_eq!(r.rewards[0], -5.0);
        assert_eq!(r.rewards[1], 0.0);
    }

    #[test]
    fn following_into_a_vacated_cell_is_allowed() {
        let r = run(
            &["...."],
            &[(0, 0), (0, 1)],
            &[(0, 3), (0, 2)],
            &[Right, Right],
        );
        assert_eq!(r.next, vec![Cell::new(0, 1), Cell::new(0, 2)]);
    }

    #[test]
    fn swaps_revert_both_including_agent_zero() {
        let r = run(
            &["..."],
            &[(0, 0), (0, 1)],
            &[(0, 1), (0, 0)],
            &[Right, Left],
        );
        assert_eq!(r.next, vec![Cell::new(0, 0), Cell::new(0, 1)]);
        assert!(r.reverted[0] && r.reverted[1]);
    }

    #[test]
    fn lowest_index_wins_a_vertex_conflict() {
        let r = run(
            &["...", "..."],
            &[(0, 0), (0, 2)],
            &[(1, 0), (1, 2)],
            &[Right, Left],
        );
        assert_eq!(r.next, vec![Cell::new(0, 1), Cell::new(0, 2)]);
        assert!(r.reverted[1]);
    }

    #[test]
    fn reversions_cascade_along_a_chain() {
        // 0 → 1 → 2 → wall: 2 bumps the wall, so 1 and then 0 revert.
        let r = run(
            &["...@"],
            &[(0, 0), (0, 1), (0, 2)],
            &[(0, 2), (0, 1), (0, 0)],
            &[Right, Right, Right],
        );
        assert_eq!(
            r.next,
            vec![Cell::new(0, 0), Cell::new(0, 1), Cell::new(0, 2)]
        );
        assert!(r.reverted.iter().all(|x| *x));
    }

    #[test]
    fn rotation_of_four_is_allowed() {
        let r = run(
            &["..", ".."],
            &[(0, 0), (0, 1), (1, 1), (1, 0)],
            &[(0, 1), (1, 1), (1, 0), (0, 0)],
            &[Right, Down, Left, Up],
        );
        assert_eq!(
            r.next,
            vec![
                Cell::new(0, 1),
                Cell::new(1, 1),
                Cell::new(1, 0),
                Cell::new(0, 0)
            ]
        );
        assert!(r.all_on_goal);
        assert!(r.rewards.iter().all(|x| *x == 3.0));
    }

    #[test]
    fn winner_reverts_when_the_occupant_is_stopped_later() {
        // 0 and 1 contend for (1,1): 0 wins, so 1 stays on (0,1); 2 and 3, which contended
        // for (0,1), then both revert (2 had won it while 1 was still moving away).
        let r = run(
            &["...", "..."],
            &[(1, 0), (0, 1), (0, 0), (0, 2)],
            &[(1, 2), (1, 1), (0, 1), (1, 0)],
            &[Right, Down, Right, Left],
        );
        assert_eq!(
            r.next,
            vec![
                Cell::new(1, 1),
                Cell::new(0, 1),
                Cell::new(0, 0),
                Cell::new(0, 2)
            ]
        );
        assert_eq!(r.reverted, vec![false, true, true, true]);
    }
}
