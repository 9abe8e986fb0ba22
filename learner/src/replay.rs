//! Replay of whole joint steps: every agent of one env step, kept together with its groups so the
//! learner can rebuild the communication structure (the paper's `C`) at update time.

use rand::Rng;

use atoc_model::Group;

/// One env step of one team: `(O, A, R, O', C)` plus the end-of-episode flags.
#[derive(Debug, Clone)]
pub struct JointStep {
    pub obs: Box<[f32]>,
    pub actions: Box<[f32]>,
    pub rewards: Box<[f32]>,
    pub next_obs: Box<[f32]>,
    /// Only a true terminal state stops bootstrapping; a time-limit cut (truncation) does not.
    pub terminal: bool,
    pub groups: Vec<Group>,
    /// `[n_agents × K]` neighbour slots for the neighbours critic (`n_agents`: empty); empty
    /// for the local critic.
    pub neighbours: Box<[u32]>,
}

/// Ring buffer of joint steps; capacity counts joint steps, as the paper's replay counts its joint
/// `(O, A, R, O', C)` tuples (10^5 by default: ≈ 1.4 GB at N = 50, see docs/performance.md).
pub struct Replay {
    n_agents: usize,
    capacity_steps: usize,
    steps: Vec<JointStep>,
    next: usize,
    inserted: u64,
}

impl Replay {
    /// Room for `capacity_steps` joint steps (at least one).
    pub fn new(n_agents: usize, capacity_steps: usize) -> Self {
        let capacity_steps = capacity_steps.max(1);
        Self {
            n_agents,
            capacity_steps,
            steps: Vec::new(),
            next: 0,
            inserted: 0,
        }
    }

    pub fn n_agents(&self) -> usize {
        self.n_agents
    }

    pub fn push(&mut self, step: JointStep) {
        if self.steps.len() < self.capacity_steps {
            self.steps.push(step);
        } else {
            self.steps[self.next] = step;
        }
        self.next = (self.next + 1) % self.capacity_steps;
        self.inserted += 1;
    }

    /// Joint steps held now.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// Agent transitions held now and the most it can hold.
    pub fn fill(&self) -> (u64, u64) {
        (
            (self.steps.len() * self.n_agents) as u64,
            (self.capacity_steps * self.n_agents) as u64,
        )
    }

    /// Joint steps ever inserted.
    pub fn inserted(&self) -> u64 {
        self.inserted
    }

    /// Samples joint steps uniformly (with replacement) until they hold at least `min_rows` agent
    /// samples. Empty when the buffer is empty.
    pub fn sample(&self, rng: &mut impl Rng, min_rows: usize) -> Vec<&JointStep> {
        if self.steps.is_empty() {
            return Vec::new();
        }
        let n = min_rows.div_ceil(self.n_agents.max(1)).max(1);
        (0..n)
            .map(|_| &self.steps[rng.random_range(0..self.steps.len())])
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    fn step(tag: f32, n: usize) -> JointStep {
        JointStep {
            obs: vec![tag; n].into(),
            actions: vec![tag; n * 2].into(),
            rewards: vec![tag; n].into(),
            next_obs: vec![tag; n].into(),
            terminal: false,
            groups: vec![],
            neighbours: Box::new([]),
        }
    }

    #[test]
    fn capacity_counts_joint_steps_and_overwrites_oldest() {
        let mut r = Replay::new(10, 3);
        for t in 0..5 {
            r.push(step(t as f32, 10));
        }
        assert_eq!(r.len(), 3);
        assert_eq!(r.fill(), (30, 30));
        assert_eq!(r.inserted(), 5);
        let mut tags: Vec<f32> = r.steps.iter().map(|s| s.obs[0]).collect();
        tags.sort_by(f32::total_cmp);
        assert_eq!(tags, vec![2.0, 3.0, 4.0]);
    }

    #[test]
    fn sample_holds_at_least_the_requested_rows() {
        let mut r = Replay::new(50, 100_000);
        for t in 0..100 {
            r.push(step(t as f32, 50));
        }
        let mut rng = StdRng::seed_from_u64(7);
        let b = r.sample(&mut rng, 2560);
        assert_eq!(b.len(), 52); // 52 * 50 = 2600 >= 2560 > 51 * 50
        let distinct: std::collections::BTreeSet<u32> = b.iter().map(|s| s.obs[0] as u32).collect();
        assert!(
            distinct.len() > 30,
            "uniform sampling should spread over the buffer"
        );
        assert!(Replay::new(5, 2).sample(&mut rng, 10).is_empty());
    }
}
