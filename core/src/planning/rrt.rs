//! RRT* in one arm's joint space under the paper's objective: the cost of a segment is its joint
//! distance plus `lambda` times the distance its tool centre point moves (FK at both ends), which
//! stops paths that swing the base around for a small joint saving.
//!
//! The tree grows towards samples (the goal with probability `goal_bias`, extending greedily
//! while the way is free; before a first solution, half of them near the straight move, the rest
//! uniform within the joint limits, which in the xArm's ±2π joints are mostly far away), each
//! new node takes the cheapest collision-free parent among its k nearest (k = k_RRT* log n) and
//! then offers itself as a cheaper parent to them (rewiring). Once a solution exists, samples are
//! drawn from the informed set, the prolate hyperspheroid of joint-space points whose joint
//! distance to start plus to goal is below the best cost: the weighted cost is never below the
//! joint distance, so nothing better lies outside it. Edge checks are lazy: a neighbour's edge is
//! only checked when it would lower a cost. A straight start-goal segment that is free is
//! returned at once (no path costs less in joint distance); with
//! [`PlannerOptions::through_home`], so is a free two-segment path through the arm's home (the
//! rig's open space), for callers that want a quick path more than the best one.
//!
//! Hand-written: no Rust crate of the field offers RRT* with a custom metric, rewiring over an
//! exact segment checker and informed sampling (the `rrt` crate has RRT-Connect only).

use std::time::{Duration, Instant};

use nalgebra::{Point3, SVector};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;

use super::{ArmSpace, Endpoint, PlanningError};
use crate::robot::{DOF, Joints};

/// When the planner stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// Most iterations (samples drawn); with no time limit the result is fully deterministic.
    pub iterations: usize,
    /// Wall-clock limit once a solution exists (the improvement budget), checked every
    /// iteration.
    pub time: Option<Duration>,
    /// Wall-clock limit on the search for a first solution.
    pub give_up: Option<Duration>,
    /// Stop at the first solution instead of improving it.
    pub first_solution: bool,
}

/// RRT* settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerOptions {
    /// Weight of the tool-centre-point distance in the cost, rad per m (the paper: 1.0).
    pub lambda: f64,
    /// Longest edge, rad (joint-space norm).
    pub step: f64,
    /// Probability of sampling the goal.
    pub goal_bias: f64,
    /// Before a first solution, the share of samples drawn near the straight move: from the
    /// hyperspheroid of joint paths up to `detour` times the start-goal distance (the rest are
    /// uniform within the joint limits, so wide detours stay possible).
    pub local_bias: f64,
    /// The detour factor of those local samples.
    pub detour: f64,
    /// Scale of the rewiring neighbourhood: k = rewire_factor e (1 + 1/d) ln n.
    pub rewire_factor: f64,
    /// When the straight segment is blocked, take the two straight segments through the arm's
    /// home when both are free, before any search.
    pub through_home: bool,
    /// When to stop.
    pub budget: Budget,
    /// Seed of the sampler.
    pub seed: u64,
}

impl Default for PlannerOptions {
    fn default() -> Self {
        PlannerOptions {
            lambda: 1.0,
            step: 0.5,
            goal_bias: 0.1,
            local_bias: 0.5,
            detour: 2.0,
            rewire_factor: 1.0,
            through_home: false,
            budget: Budget {
                iterations: 2000,
                time: Some(Duration::from_millis(200)),
                give_up: Some(Duration::from_secs(2)),
                first_solution: false,
            },
            seed: 0x5eed,
        }
    }
}

impl PlannerOptions {
    /// Refuses settings the search cannot run with (`plan` checks them first).
    pub fn check(&self) -> Result<(), PlanningError> {
        let unit = |p: f64| (0.0..=1.0).contains(&p);
        if !(self.lambda.is_finite() && self.lambda >= 0.0) {
            return Err(PlanningError::Options(
                "lambda must be a finite number >= 0",
            ));
        }
        if !(self.step.is_finite() && self.step > 0.0) {
            return Err(PlanningError::Options("step must be a finite number > 0"));
        }
        if !(unit(self.goal_bias) && unit(self.local_bias)) {
            return Err(PlanningError::Options(
                "goal and local biases must lie in 0..1",
            ));
        }
        if !(self.detour.is_finite() && self.detour >= 1.0) {
            return Err(PlanningError::Options(
                "detour must be a finite number >= 1",
            ));
        }
        if !(self.rewire_factor.is_finite() && self.rewire_factor > 0.0) {
            return Err(PlanningError::Options(
                "rewire_factor must be a finite number > 0",
            ));
        }
        Ok(())
    }
}

/// A planned path and how it was found.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Waypoints from start to goal; each segment between them is proven free.
    pub path: Vec<Joints>,
    /// Its cost under the planner's objective.
    pub cost: f64,
    /// Time to the first solution.
    pub first_solution: Duration,
    /// Cost of the first solution.
    pub first_cost: f64,
    /// Total planning time.
    pub elapsed: Duration,
    /// Iterations run.
    pub iterations: usize,
    /// Tree size at the end.
    pub nodes: usize,
}

struct Node {
    q: Joints,
    tool: Point3<f64>,
    parent: Option<usize>,
    children: Vec<usize>,
    cost: f64,
}

/// The tree and the objective.
struct Tree<'a> {
    space: &'a ArmSpace<'a>,
    lambda: f64,
    nodes: Vec<Node>,
}

impl Tree<'_> {
    fn edge_cost(&self, a: &Joints, ta: &Point3<f64>, b: &Joints, tb: &Point3<f64>) -> f64 {
        (a - b).norm() + self.lambda * (ta - tb).norm()
    }

    fn add(&mut self, q: Joints, parent: Option<usize>, cost: f64) -> usize {
        let tool = self.space.tool_position(&q);
        let index = self.nodes.len();
        self.nodes.push(Node {
            q,
            tool,
            parent,
            children: Vec::new(),
            cost,
        });
        if let Some(p) = parent {
            self.nodes[p].children.push(index);
        }
        index
    }

    fn nearest(&self, q: &Joints) -> usize {
        (0..self.nodes.len())
            .min_by(|&a, &b| {
                (self.nodes[a].q - q)
                    .norm_squared()
                    .total_cmp(&(self.nodes[b].q - q).norm_squared())
            })
            .expect("the tree holds the start")
    }

    /// The `k` nodes nearest `q`, nearest first.
    fn k_nearest(&self, q: &Joints, k: usize) -> Vec<usize> {
        let mut by_distance: Vec<(f64, usize)> = self
            .nodes
            .iter()
            .enumerate()
            .map(|(i, n)| ((n.q - q).norm_squared(), i))
            .collect();
        let k = k.min(by_distance.len());
        by_distance.select_nth_unstable_by(k.saturating_sub(1), |a, b| a.0.total_cmp(&b.0));
        by_distance.truncate(k);
        by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
        by_distance.into_iter().map(|(_, i)| i).collect()
    }

    /// Moves `child` under `parent`, shifting the cost of its whole subtree.
    fn reparent(&mut self, child: usize, parent: usize, cost: f64) {
        if let Some(old) = self.nodes[child].parent {
            self.nodes[old].children.retain(|&c| c != child);
        }
        self.nodes[child].parent = Some(parent);
        self.nodes[parent].children.push(child);
        let delta = cost - self.nodes[child].cost;
        let mut stack = vec![child];
        while let Some(n) = stack.pop() {
            self.nodes[n].cost += delta;
            stack.extend(self.nodes[n].children.iter().copied());
        }
    }

    /// Steers from the nearest node towards `sample` by at most `step`, links the new node to
    /// its cheapest collision-free neighbour and rewires the neighbours through it. `None` when
    /// the new configuration or every link to it is blocked.
    fn extend(&mut self, sample: &Joints, step: f64, k_rrt: f64) -> Option<usize> {
        let from = self.nodes[self.nearest(sample)].q;
        let towards = sample - from;
        let distance = towards.norm();
        if distance < 1e-9 {
            return None;
        }
        let q = if distance > step {
            from + towards * (step / distance)
        } else {
            *sample
        };
        if !self.space.is_free(&q) {
            return None;
        }
        let tool = self.space.tool_position(&q);
        // The cheapest collision-free parent among the k nearest, checked cheapest first.
        let n = self.nodes.len() as f64;
        let k = ((k_rrt * (n + 1.0).ln()).ceil() as usize).max(1);
        let neighbours = self.k_nearest(&q, k);
        let mut offers: Vec<(f64, usize)> = neighbours
            .iter()
            .map(|&i| {
                let node = &self.nodes[i];
                (
                    node.cost + self.edge_cost(&node.q, &node.tool, &q, &tool),
                    i,
                )
            })
            .collect();
        offers.sort_by(|a, b| a.0.total_cmp(&b.0));
        let &(cost, parent) = offers
            .iter()
            .find(|(_, i)| self.space.segment_free(&self.nodes[*i].q, &q))?;
        let new = self.add(q, Some(parent), cost);
        // Rewire: the new node as a cheaper parent of its neighbours.
        for &i in &neighbours {
            if i == parent {
                continue;
            }
            let node = &self.nodes[i];
            let through = cost + self.edge_cost(&q, &tool, &node.q, &node.tool);
            if through + 1e-12 < node.cost && self.space.segment_free(&q, &node.q) {
                self.reparent(i, new, through);
            }
        }
        Some(new)
    }

    fn path_to(&self, mut node: usize) -> Vec<Joints> {
        let mut path = vec![self.nodes[node].q];
        while let Some(p) = self.nodes[node].parent {
            path.push(self.nodes[p].q);
            node = p;
        }
        path.reverse();
        path
    }
}

/// Samples of the informed set: points whose joint distance to `start` plus to `goal` is below
/// a cost, uniform inside that hyperspheroid.
struct Informed {
    centre: Joints,
    /// Unit vector from start to goal.
    direction: Joints,
    /// Joint distance start to goal.
    minimum: f64,
}

impl Informed {
    fn new(start: &Joints, goal: &Joints) -> Informed {
        let d = goal - start;
        let minimum = d.norm();
        Informed {
            centre: (start + goal) / 2.0,
            direction: if minimum > 0.0 {
                d / minimum
            } else {
                Joints::zeros()
            },
            minimum,
        }
    }

    fn sample(&self, best: f64, rng: &mut Pcg64Mcg) -> Joints {
        // Uniform in the unit ball: a Gaussian direction, radius u^(1/d).
        let g: SVector<f64, DOF> = SVector::from_fn(|_, _| rng.sample(StandardNormal));
        let radius = rng.random::<f64>().powf(1.0 / DOF as f64);
        let ball = g.normalize() * radius;
        // Stretch the ball's first axis to the transverse semi-axis, the rest to the conjugate
        // one, then turn the first axis onto the start-goal direction (a Householder reflection,
        // which keeps the distribution uniform).
        let transverse = best / 2.0;
        let conjugate = (best * best - self.minimum * self.minimum).max(0.0).sqrt() / 2.0;
        let mut stretched = ball * conjugate;
        stretched[0] = ball[0] * transverse;
        let e1 = Joints::from_fn(|i, _| if i == 0 { 1.0 } else { 0.0 });
        let v = e1 - self.direction;
        let turned = if v.norm() < 1e-12 {
            stretched
        } else {
            let v = v.normalize();
            stretched - v * (2.0 * v.dot(&stretched))
        };
        self.centre + turned
    }
}

/// Plans a path for the space's arm from `start` to `goal`.
pub fn plan(
    space: &ArmSpace,
    start: &Joints,
    goal: &Joints,
    options: &PlannerOptions,
) -> Result<Plan, PlanningError> {
    let began = Instant::now();
    options.check()?;
    space.check_endpoint(start, Endpoint::Start)?;
    space.check_endpoint(goal, Endpoint::Goal)?;
    let mut tree = Tree {
        space,
        lambda: options.lambda,
        nodes: Vec::new(),
    };
    tree.add(*start, None, 0.0);
    let goal_tool = space.tool_position(goal);
    let direct_cost = tree.edge_cost(start, &tree.nodes[0].tool, goal, &goal_tool);
    let straight = |path: Vec<Joints>, cost: f64| {
        let elapsed = began.elapsed();
        Ok(Plan {
            path,
            cost,
            first_solution: elapsed,
            first_cost: cost,
            elapsed,
            iterations: 0,
            nodes: 1,
        })
    };
    if space.segment_free(start, goal) {
        return straight(vec![*start, *goal], direct_cost);
    }
    let home = space.arm().home;
    if options.through_home
        && space.is_free(&home)
        && space.segment_free(start, &home)
        && space.segment_free(&home, goal)
    {
        let home_tool = space.tool_position(&home);
        let cost = tree.edge_cost(start, &tree.nodes[0].tool, &home, &home_tool)
            + tree.edge_cost(&home, &home_tool, goal, &goal_tool);
        return straight(vec![*start, home, *goal], cost);
    }
    let model = &space.arm().model;
    let (lower, upper) = (model.lower_limits(), model.upper_limits());
    let mut rng = Pcg64Mcg::seed_from_u64(options.seed);
    let informed = Informed::new(start, goal);
    let k_rrt = options.rewire_factor * std::f64::consts::E * (1.0 + 1.0 / DOF as f64);
    let mut goal_nodes: Vec<usize> = Vec::new();
    let mut first: Option<(Duration, f64)> = None;
    let best_cost = |tree: &Tree, goal_nodes: &[usize]| {
        goal_nodes
            .iter()
            .map(|&g| (g, tree.nodes[g].cost))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let mut iterations = 0;
    while iterations < options.budget.iterations {
        let limit = if first.is_some() {
            options.budget.time
        } else {
            options.budget.give_up
        };
        if limit.is_some_and(|t| began.elapsed() >= t) {
            break;
        }
        iterations += 1;
        let best = best_cost(&tree, &goal_nodes).map(|(_, c)| c);
        let sample = if rng.random::<f64>() < options.goal_bias {
            *goal
        } else {
            match best {
                Some(c) => informed.sample(c, &mut rng),
                None if rng.random::<f64>() < options.local_bias => {
                    informed.sample(informed.minimum * options.detour, &mut rng)
                }
                None => Joints::from_fn(|i, _| rng.random_range(lower[i]..=upper[i])),
            }
        };
        if !model.within_limits(&sample) {
            continue;
        }
        // On a goal sample, keep extending towards the goal while the way is free (connect).
        let greedy = sample == *goal;
        let mut target = sample;
        while let Some(new) = tree.extend(&target, options.step, k_rrt) {
            let (q, tool, cost) = {
                let n = &tree.nodes[new];
                (n.q, n.tool, n.cost)
            };
            if (goal - q).norm() <= options.step && space.segment_free(&q, goal) {
                let to_goal = cost + tree.edge_cost(&q, &tool, goal, &goal_tool);
                let best = best_cost(&tree, &goal_nodes).map(|(_, c)| c);
                if best.is_none_or(|b| to_goal < b) {
                    goal_nodes.push(tree.add(*goal, Some(new), to_goal));
                }
                if first.is_none() {
                    first = Some((began.elapsed(), to_goal));
                }
                break;
            }
            if !greedy {
                break;
            }
            target = *goal;
        }
        if first.is_some() && options.budget.first_solution {
            break;
        }
    }
    let nodes = tree.nodes.len();
    let (goal_node, cost) =
        best_cost(&tree, &goal_nodes).ok_or(PlanningError::NoPath { iterations, nodes })?;
    let (first_solution, first_cost) = first.expect("a goal node implies a first solution");
    Ok(Plan {
        path: tree.path_to(goal_node),
        cost,
        first_solution,
        first_cost,
        elapsed: began.elapsed(),
        iterations,
        nodes,
    })
}
