//! Communication groups (docs/architecture.md "Grouping", rules 1–2): a pure, deterministic function of the
//! attention probabilities and the observable fields.

use std::cmp::Ordering;

/// One communication group: `members[0]` is the initiator, then its collaborators by distance.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Group {
    pub initiator: usize,
    pub members: Vec<usize>,
}

impl Group {
    /// A group from its ordered members; the first one is the initiator.
    ///
    /// # Panics
    /// If `members` is empty.
    pub fn from_members(members: Vec<usize>) -> Self {
        let initiator = *members.first().expect("a group has at least its initiator");
        Self { initiator, members }
    }

    pub fn len(&self) -> usize {
        self.members.len()
    }

    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }
}

/// What an initiator's candidate is, in the order the paper prefers them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Class {
    Unselected,
    SelectedByOther,
    OtherInitiator,
}

/// Initiators in processing order: decreasing probability, ties (and NaN) by index.
fn initiator_order(probs: &[f32], initiators: &[bool]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..initiators.len()).filter(|&i| initiators[i]).collect();
    order.sort_by(|&a, &b| {
        let (pa, pb) = (probs[a], probs[b]);
        pb.partial_cmp(&pa)
            .unwrap_or(Ordering::Equal)
            .then(a.cmp(&b))
    });
    order
}

/// Forms the ordered groups.
///
/// `fields[i]` lists the same-team agents in agent i's observable field with their distances
/// (nearest first is expected; the order is re-established by distance, then index, so any order
/// gives the same groups). `initiators[i]` says whether i initiates (the caller decides:
/// `p >= threshold`, or Bernoulli sampling in training). Each initiator takes up to `m`
/// collaborators: first agents nobody selected yet, then agents selected by earlier initiators,
/// then other initiators, nearest first in each class. An initiator with nobody to pick forms no
/// group (a group of one communicates with nobody). Entries naming the agent itself, an index
/// `>= n`, a repeated agent or a non-finite distance are ignored.
///
/// # Panics
/// If `probs`, `initiators` and `fields` differ in length.
pub fn form_groups(
    probs: &[f32],
    initiators: &[bool],
    fields: &[Vec<(usize, f32)>],
    m: usize,
) -> Vec<Group> {
    let n = probs.len();
    assert_eq!(initiators.len(), n, "initiators: one flag per agent ({n})");
    assert_eq!(
        fields.len(),
        n,
        "fields: one observable field per agent ({n})"
    );
    let mut selected = vec![false; n];
    let mut groups = Vec::new();
    for i in initiator_order(probs, initiators) {
        let collaborators = pick_collaborators(i, &fields[i], initiators, &selected, m);
        if collaborators.is_empty() {
            continue;
        }
        for &j in &collaborators {
            selected[j] = true;
        }
        let mut members = Vec::with_capacity(collaborators.len() + 1);
        members.push(i);
        members.extend(collaborators);
        groups.push(Group {
            initiator: i,
            members,
        });
    }
    groups
}

/// Up to `m` collaborators of `i`, best class first, nearest first; returned by distance.
fn pick_collaborators(
    i: usize,
    field: &[(usize, f32)],
    initiators: &[bool],
    selected: &[bool],
    m: usize,
) -> Vec<usize> {
    let n = initiators.len();
    let mut seen = vec![false; n];
    let mut candidates: Vec<(Class, f32, usize)> = Vec::with_capacity(field.len());
    for &(j, d) in field {
        if j >= n || j == i || seen[j] || !d.is_finite() {
            continue;
        }
        seen[j] = true;
        let class = if initiators[j] {
            Class::OtherInitiator
        } else if selected[j] {
            Class::SelectedByOther
        } else {
            Class::Unselected
        };
        candidates.push((class, d, j));
    }
    let by_distance =
        |a: &(Class, f32, usize), b: &(Class, f32, usize)| a.1.total_cmp(&b.1).then(a.2.cmp(&b.2));
    candidates.sort_by(|a, b| a.0.cmp(&b.0).then_with(|| by_distance(a, b)));
    candidates.truncate(m);
    // The group lists collaborators by distance, whatever class brought them in.
    candidates.sort_by(by_distance);
    candidates.into_iter().map(|(_, _, j)| j).collect()
}

/// `form_groups` with the evaluation rule: agents with `p >= threshold` initiate.
pub fn groups_threshold(
    probs: &[f32],
    fields: &[Vec<(usize, f32)>],
    m: usize,
    threshold: f32,
) -> Vec<Group> {
    let initiators: Vec<bool> = probs.iter().map(|&p| p >= threshold).collect();
    form_groups(probs, &initiators, fields, m)
}

/// The paper's N×N matrix `C`, row-major: `C[i*n + j]` is true when agents i and j share a
/// group. The diagonal says whether the agent communicates at all.
///
/// # Panics
/// If a member index is `>= n`.
pub fn comm_matrix(groups: &[Group], n: usize) -> Vec<bool> {
    let mut c = vec![false; n * n];
    for g in groups {
        for &a in &g.members {
            assert!(a < n, "group member {a} out of range 0..{n}");
            for &b in &g.members {
                c[a * n + b] = true;
            }
        }
    }
    c
}

/// Rows that are in at least one group (the "agents with communication" of the update rule).
pub fn communicating(groups: &[Group], n: usize) -> Vec<bool> {
    let mut out = vec![false; n];
    for g in groups {
        for &a in &g.members {
            if a < n {
                out[a] = true;
            }
        }
    }
    out
}
