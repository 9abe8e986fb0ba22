//! How thoughts are integrated for a batch of rows: the groups scheduled into waves, with the
//! index tensors precomputed once and reused for every forward pass on the same device.

use std::ops::Range;
use std::sync::Mutex;

use burn::tensor::{Device, Int, Tensor, TensorData};

use crate::channel::WaveTensors;
use crate::config::Method;
use crate::device::index_tensor;
use crate::grouping::Group;

pub(crate) mod relative;

/// A group list that cannot run through the channel.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlanError {
    #[error("group {group} is empty")]
    EmptyGroup { group: usize },
    #[error("group {group}: member {member} out of range 0..{n_rows}")]
    MemberOutOfRange {
        group: usize,
        member: usize,
        n_rows: usize,
    },
    #[error("group {group}: member {member} appears twice")]
    DuplicateMember { group: usize, member: usize },
    #[error("segment {segment} = {start}..{end} is not inside 0..{n_rows}")]
    BadSegment {
        segment: usize,
        start: usize,
        end: usize,
        n_rows: usize,
    },
    #[error("segment {segment} overlaps an earlier segment")]
    OverlappingSegments { segment: usize },
}

/// How `h̃` is made from `h` for a batch of rows. Row indices are global: a learner batch stacks
/// many joint steps, each step's groups offset by the step's first row.
#[derive(Debug, Clone)]
pub enum CommPlan {
    /// No communication: `h̃ = h` (DDPG, "ATOC w/o comm").
    None,
    /// ATOC: the ordered groups through the bi-LSTM with the paper's sequential semantics.
    Groups(GroupPlan),
    /// CommNet: `h̃_i` = mean of the other rows' thoughts in i's segment.
    Mean(MeanPlan),
    /// BiCNet: the bi-LSTM over each segment in index order.
    Sequence(GroupPlan),
}

impl CommPlan {
    pub fn none() -> Self {
        CommPlan::None
    }

    /// The plan `method` runs over `n_rows` rows: ATOC its `groups`, CommNet and BiCNet each of
    /// their whole `segments` (one per env or joint step), DDPG none. The one place where a method
    /// chooses its communication structure; actor and learner both ask here.
    pub fn for_method(
        method: Method,
        groups: &[Group],
        segments: Vec<Range<usize>>,
        n_rows: usize,
    ) -> Self {
        match method {
            Method::Atoc => CommPlan::groups(groups, n_rows),
            Method::CommNet => CommPlan::commnet(segments),
            Method::BiCNet => CommPlan::bicnet(segments, n_rows),
            Method::Ddpg => CommPlan::none(),
        }
    }

    /// The ATOC plan for `groups` over `n_rows` rows.
    ///
    /// # Panics
    /// On an invalid group list; `try_groups` returns the error instead.
    pub fn groups(groups: &[Group], n_rows: usize) -> Self {
        Self::try_groups(groups, n_rows).unwrap_or_else(|e| panic!("CommPlan::groups: {e}"))
    }

    pub fn try_groups(groups: &[Group], n_rows: usize) -> Result<Self, PlanError> {
        Ok(CommPlan::Groups(GroupPlan::new(groups, n_rows)?))
    }

    /// The CommNet plan: rows outside every segment (and single-row segments) keep `h̃ = h`.
    ///
    /// # Panics
    /// If segments overlap; `try_commnet` returns the error instead.
    pub fn commnet(segments: Vec<Range<usize>>) -> Self {
        Self::try_commnet(segments).unwrap_or_else(|e| panic!("CommPlan::commnet: {e}"))
    }

    pub fn try_commnet(segments: Vec<Range<usize>>) -> Result<Self, PlanError> {
        check_segments(&segments, usize::MAX)?;
        Ok(CommPlan::Mean(MeanPlan {
            segments,
            cache: DeviceCache::default(),
        }))
    }

    /// The BiCNet plan: each segment is one sequence in index order; `n_rows` is the batch size.
    ///
    /// # Panics
    /// If a segment is empty, overlaps another or ends past `n_rows`.
    pub fn bicnet(segments: Vec<Range<usize>>, n_rows: usize) -> Self {
        Self::try_bicnet(segments, n_rows).unwrap_or_else(|e| panic!("CommPlan::bicnet: {e}"))
    }

    pub fn try_bicnet(segments: Vec<Range<usize>>, n_rows: usize) -> Result<Self, PlanError> {
        check_segments(&segments, n_rows)?;
        let groups: Vec<Group> = segments
            .into_iter()
            .filter(|s| !s.is_empty())
            .map(|s| Group::from_members(s.collect()))
            .collect();
        Ok(CommPlan::Sequence(GroupPlan::new(&groups, n_rows)?))
    }

    /// Whether this plan leaves every row's thought unchanged.
    pub fn is_none(&self) -> bool {
        match self {
            CommPlan::None => true,
            CommPlan::Groups(p) | CommPlan::Sequence(p) => p.waves.is_empty(),
            CommPlan::Mean(p) => p.segments.iter().all(|s| s.len() < 2),
        }
    }
}

fn check_segments(segments: &[Range<usize>], n_rows: usize) -> Result<(), PlanError> {
    let mut sorted: Vec<(usize, &Range<usize>)> = segments.iter().enumerate().collect();
    sorted.sort_by_key(|(_, s)| s.start);
    for (k, (i, s)) in sorted.iter().enumerate() {
        if s.start > s.end || s.end > n_rows {
            return Err(PlanError::BadSegment {
                segment: *i,
                start: s.start,
                end: s.end,
                n_rows,
            });
        }
        if k > 0 && sorted[k - 1].1.end > s.start {
            return Err(PlanError::OverlappingSegments {
                segment: (*i).max(sorted[k - 1].0),
            });
        }
    }
    Ok(())
}

/// Tensors built once per device: a plan is typically used on the plain device (target actor)
/// and the autodiff device (online actor) in the same update.
#[derive(Debug)]
struct DeviceCache<T> {
    entries: Mutex<Vec<(Device, T)>>,
}

// By hand: the derive would demand `T: Default`, which tensors are not.
impl<T> Default for DeviceCache<T> {
    fn default() -> Self {
        Self {
            entries: Mutex::new(Vec::new()),
        }
    }
}

/// More devices than this in one process is unusual; past it, tensors are rebuilt per call.
const CACHED_DEVICES: usize = 4;

impl<T: Clone> DeviceCache<T> {
    fn get_or_build(&self, device: &Device, build: impl FnOnce() -> T) -> T {
        let mut entries = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        // burn's `Device ==` ignores autodiff: tensors built on the autodiff device would turn a
        // plain computation that reads them into an autodiff one (and off the fused kernels).
        let same = |d: &Device| d == device && d.is_autodiff() == device.is_autodiff();
        if let Some((_, t)) = entries.iter().find(|(d, _)| same(d)) {
            return t.clone();
        }
        let t = build();
        if entries.len() < CACHED_DEVICES {
            entries.push((device.clone(), t.clone()));
        }
        t
    }
}

/// One wave of disjoint groups, as plain indices.
#[derive(Debug, Clone)]
pub(crate) struct Wave {
    /// Bank rows feeding `[direction][step][group]`.
    pub input: Vec<usize>,
    /// Rows of the wave's `[2 * steps * groups, H]` output holding each member's forward /
    /// backward state, in member order (the order its outputs are appended to the bank).
    pub fwd_out: Vec<usize>,
    pub bwd_out: Vec<usize>,
    pub steps: usize,
    pub groups: usize,
    /// The plan's groups in this wave, in wave order (indices into `GroupPlan::groups`).
    pub group_ids: Vec<usize>,
}

/// Groups scheduled into waves. The bank of thoughts starts as `h` (rows `0..n_rows`); each wave
/// appends its members' outputs, and every position reads the row's latest entry.
#[derive(Debug)]
pub struct GroupPlan {
    n_rows: usize,
    groups: Vec<Group>,
    /// Shared with every backward pass of the channel-bank op that ran this plan.
    waves: std::sync::Arc<[Wave]>,
    /// Bank row holding each row's final `h̃`.
    final_loc: Vec<usize>,
    /// Rows in no group, ascending.
    lone: Vec<usize>,
    /// `final_loc` when the lone rows' `h̃` are appended to the bank after the last wave.
    final_loc_lone: Vec<usize>,
    cache: DeviceCache<PlanTensors>,
    /// The relative channel's waves (built on first use: most nets never ask).
    relative: DeviceCache<relative::RelTensors>,
}

impl Clone for GroupPlan {
    fn clone(&self) -> Self {
        Self {
            n_rows: self.n_rows,
            groups: self.groups.clone(),
            waves: self.waves.clone(),
            final_loc: self.final_loc.clone(),
            lone: self.lone.clone(),
            final_loc_lone: self.final_loc_lone.clone(),
            cache: DeviceCache::default(),
            relative: DeviceCache::default(),
        }
    }
}

#[derive(Debug, Clone)]
pub(crate) struct PlanTensors {
    pub waves: Vec<WaveTensors>,
    pub final_loc: Tensor<1, Int>,
    /// Rows in no group (`None`: every row is in a group).
    pub lone_rows: Option<Tensor<1, Int>>,
    pub final_loc_lone: Tensor<1, Int>,
}

impl GroupPlan {
    fn new(groups: &[Group], n_rows: usize) -> Result<Self, PlanError> {
        validate_groups(groups, n_rows)?;
        let wave_of = schedule(groups, n_rows);
        let n_waves = wave_of.iter().map(|&w| w + 1).max().unwrap_or(0);
        let mut loc: Vec<usize> = (0..n_rows).collect();
        let mut bank_rows = n_rows;
        let mut waves = Vec::with_capacity(n_waves);
        for w in 0..n_waves {
            let group_ids: Vec<usize> = (0..groups.len()).filter(|&g| wave_of[g] == w).collect();
            let members: Vec<&Group> = group_ids.iter().map(|&g| &groups[g]).collect();
            let wave = build_wave(&members, &loc, group_ids);
            // Outputs land after the current bank in member order.
            for (k, &row) in members.iter().flat_map(|g| g.members.iter()).enumerate() {
                loc[row] = bank_rows + k;
            }
            bank_rows += wave.fwd_out.len();
            waves.push(wave);
        }
        let lone: Vec<usize> = (0..n_rows).filter(|&r| loc[r] == r).collect();
        let mut final_loc_lone = loc.clone();
        for (k, &r) in lone.iter().enumerate() {
            final_loc_lone[r] = bank_rows + k;
        }
        Ok(Self {
            n_rows,
            groups: groups.to_vec(),
            waves: waves.into(),
            final_loc: loc,
            lone,
            final_loc_lone,
            cache: DeviceCache::default(),
            relative: DeviceCache::default(),
        })
    }

    pub fn n_rows(&self) -> usize {
        self.n_rows
    }

    /// The groups in processing order.
    pub fn groups(&self) -> &[Group] {
        &self.groups
    }

    /// How many batched channel calls a forward pass makes.
    pub fn n_waves(&self) -> usize {
        self.waves.len()
    }

    /// The waves in order, as plain indices.
    pub(crate) fn waves(&self) -> &std::sync::Arc<[Wave]> {
        &self.waves
    }

    /// The index tensors on `device`, built on first use there.
    pub(crate) fn tensors(&self, device: &Device) -> PlanTensors {
        self.cache.get_or_build(device, || self.build(device))
    }

    fn build(&self, device: &Device) -> PlanTensors {
        let waves = self
            .waves
            .iter()
            .map(|w| WaveTensors {
                input: index_tensor(&w.input, device),
                fwd_out: index_tensor(&w.fwd_out, device),
                bwd_out: index_tensor(&w.bwd_out, device),
                steps: w.steps,
                groups: w.groups,
            })
            .collect();
        PlanTensors {
            waves,
            final_loc: index_tensor(&self.final_loc, device),
            lone_rows: (!self.lone.is_empty()).then(|| index_tensor(&self.lone, device)),
            final_loc_lone: index_tensor(&self.final_loc_lone, device),
        }
    }
}

fn validate_groups(groups: &[Group], n_rows: usize) -> Result<(), PlanError> {
    let mut stamp = vec![usize::MAX; n_rows];
    for (gi, g) in groups.iter().enumerate() {
        if g.members.is_empty() {
            return Err(PlanError::EmptyGroup { group: gi });
        }
        for &m in &g.members {
            if m >= n_rows {
                return Err(PlanError::MemberOutOfRange {
                    group: gi,
                    member: m,
                    n_rows,
                });
            }
            if stamp[m] == gi {
                return Err(PlanError::DuplicateMember {
                    group: gi,
                    member: m,
                });
            }
            stamp[m] = gi;
        }
    }
    Ok(())
}

/// A group goes into the first wave after every earlier group it shares a row with, so a wave's
/// groups are disjoint and each row meets its groups in their original order.
fn schedule(groups: &[Group], n_rows: usize) -> Vec<usize> {
    let mut next_free = vec![0usize; n_rows];
    groups
        .iter()
        .map(|g| {
            let w = g.members.iter().map(|&m| next_free[m]).max().unwrap_or(0);
            for &m in &g.members {
                next_free[m] = w + 1;
            }
            w
        })
        .collect()
}

/// Padded, time-major index layout of one wave (see `Channel::run_wave`).
fn build_wave(groups: &[&Group], loc: &[usize], group_ids: Vec<usize>) -> Wave {
    let n_groups = groups.len();
    let steps = groups.iter().map(|g| g.len()).max().unwrap_or(0);
    // Padding reads bank row 0: its outputs come after every real step and are never read.
    let mut input = vec![0usize; 2 * steps * n_groups];
    let mut fwd_out = Vec::new();
    let mut bwd_out = Vec::new();
    let block = steps * n_groups;
    for (gi, g) in groups.iter().enumerate() {
        let n = g.len();
        for (p, &row) in g.members.iter().enumerate() {
            input[p * n_groups + gi] = loc[row];
            input[block + (n - 1 - p) * n_groups + gi] = loc[row];
            fwd_out.push(p * n_groups + gi);
            bwd_out.push(block + (n - 1 - p) * n_groups + gi);
        }
    }
    Wave {
        input,
        fwd_out,
        bwd_out,
        steps,
        groups: n_groups,
        group_ids,
    }
}

/// CommNet segments and their cached averaging tensors.
#[derive(Debug)]
pub struct MeanPlan {
    segments: Vec<Range<usize>>,
    cache: DeviceCache<(usize, MeanTensors)>,
}

impl Clone for MeanPlan {
    fn clone(&self) -> Self {
        Self {
            segments: self.segments.clone(),
            cache: DeviceCache::default(),
        }
    }
}

#[derive(Debug, Clone)]
pub(crate) struct MeanTensors {
    /// `[segments, rows]` one-hot membership: `sum = S · h`.
    pub membership: Tensor<2>,
    /// Segment of each row (0 where the row is outside every segment; its weight is then 0).
    pub segment_of: Tensor<1, Int>,
    /// `1/(n-1)` for rows of segments of n ≥ 2, else 0: `h̃ = (sum - h)·a + h·b`.
    pub a: Tensor<2>,
    /// 1 for rows that do not communicate, else 0.
    pub b: Tensor<2>,
}

impl MeanPlan {
    pub fn segments(&self) -> &[Range<usize>] {
        &self.segments
    }

    pub(crate) fn tensors(&self, n_rows: usize, device: &Device) -> MeanTensors {
        let (n, t) = self
            .cache
            .get_or_build(device, || (n_rows, self.build(n_rows, device)));
        // A CommNet plan serves batches of one size; another size is valid, just not cached.
        if n == n_rows {
            t
        } else {
            self.build(n_rows, device)
        }
    }

    fn build(&self, n_rows: usize, device: &Device) -> MeanTensors {
        let n_seg = self.segments.len().max(1);
        let mut membership = vec![0f32; n_seg * n_rows];
        let mut segment_of = vec![0usize; n_rows];
        let mut a = vec![0f32; n_rows];
        let mut b = vec![1f32; n_rows];
        for (si, s) in self.segments.iter().enumerate() {
            assert!(
                s.end <= n_rows,
                "CommNet segment {si} = {}..{} past the batch's {n_rows} rows",
                s.start,
                s.end
            );
            for r in s.clone() {
                membership[si * n_rows + r] = 1.0;
                segment_of[r] = si;
                if s.len() >= 2 {
                    a[r] = 1.0 / (s.len() - 1) as f32;
                    b[r] = 0.0;
                }
            }
        }
        let col = |v: Vec<f32>| Tensor::from_data(TensorData::new(v, [n_rows, 1]), device);
        MeanTensors {
            membership: Tensor::from_data(TensorData::new(membership, [n_seg, n_rows]), device),
            segment_of: index_tensor(&segment_of, device),
            a: col(a),
            b: col(b),
        }
    }
}
