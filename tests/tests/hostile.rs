//! A hostile peer: a Zenoh session of this test that is no actor joins a running learner and
//! actor and publishes, class after class, well-formed messages meant to stop, stall or poison
//! them (docs/reliability.md lists the classes). After each: updates still advance, the learner's
//! weights stay finite, the actor still runs, and the learner counts the refusal under its reason.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use atoc_proto::zenoh::qos::CongestionControl;
use atoc_proto::{
    ActorStatus, DeltaQBatch, ExperienceBatch, Group, LearnerStatus, Message, MessageQueue, Step,
    Weights, keys,
};
use atoc_tests::{LONG, Proc, Run, Watch, read, serial};

/// A finite f32 far outside every bound (docs/protocol.md, "Value bounds").
const EXTREME: f32 = 3.4e38;

struct Peer<'a> {
    run: &'a Run,
    w: Watch,
    team: String,
    logs: Vec<&'a Proc>,
}

impl Peer<'_> {
    /// Puts `m` as it is (not validated: a hostile peer does not check what it sends), blocking
    /// on congestion as actors do.
    fn put<M: Message>(&self, key: &str, m: &M) {
        self.put_bytes(key, atoc_proto::encode(m));
    }

    fn put_bytes(&self, key: &str, bytes: Vec<u8>) {
        let s = &self.w.session;
        self.w.rt.block_on(async {
            s.put(key, bytes)
                .congestion_control(CongestionControl::Block)
                .await
                .unwrap()
        });
    }

    fn exp_key(&self, actor: &str) -> String {
        keys::experience(&self.run.name, &self.team, actor)
    }

    fn dq_key(&self, actor: &str) -> String {
        keys::dq(&self.run.name, &self.team, actor)
    }

    fn rejected(&mut self) -> BTreeMap<String, u64> {
        self.w.until(LONG, "a fresh status", &self.logs, |_| true);
        self.w.learner().rejected.clone()
    }

    /// After a class: updates advance by 10 within a minute, the learner's latest weights are
    /// finite, and every process still runs.
    fn still_trains(&mut self, class: &str) {
        let t = Instant::now();
        let u = self.w.learner().updates;
        self.w.until(
            Duration::from_secs(60),
            &format!("{class}: updates to advance"),
            &self.logs,
            |w| w.learner().updates >= u + 10,
        );
        let key = keys::weights(&self.run.name, &self.team);
        let latest: Option<Weights> = self
            .w
            .rt
            .block_on(atoc_proto::fetch_latest(
                &self.w.session,
                &key,
                Duration::from_secs(10),
            ))
            .unwrap();
        let latest = latest.expect("the learner serves its weights");
        assert!(
            latest
                .tensors
                .iter()
                .all(|t| t.data.iter().all(|v| v.is_finite() && v.abs() < 1e6)),
            "{class}: the learner's weights v{} are not finite and bounded",
            latest.version
        );
        for p in &self.logs {
            assert!(
                running(p.child.id()),
                "{class}: {} exited\n{}",
                p.name,
                p.log_tail()
            );
        }
        eprintln!(
            "{class}: updates {u} -> {} within {:?}",
            self.w.learner().updates,
            t.elapsed()
        );
    }
}

/// Whether process `pid` still runs (exists and is not a zombie waiting to be reaped).
fn running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
        s.rsplit(')')
            .next()
            .is_some_and(|rest| !rest.trim_start().starts_with('Z'))
    })
}

/// What the learner's status counts more now than in `before`, by reason.
fn added(before: &BTreeMap<String, u64>, now: &BTreeMap<String, u64>) -> BTreeMap<String, u64> {
    now.iter()
        .filter_map(|(k, v)| {
            let d = v - before.get(k).copied().unwrap_or(0);
            (d > 0).then(|| (k.clone(), d))
        })
        .collect()
}

/// A step's float field by its wire name.
fn float_field<'a>(s: &'a mut Step, name: &str) -> &'a mut Vec<f32> {
    match name {
        "obs" => &mut s.obs.data,
        "actions" => &mut s.actions.data,
        "rewards" => &mut s.rewards.data,
        "next_obs" => &mut s.next_obs.data,
        _ => panic!("no float field {name}"),
    }
}

/// One message of each kind the real actor sent, to shape the hostile ones after.
fn templates(w: &Watch, run: &Run, logs: &[&Proc]) -> (ExperienceBatch, DeltaQBatch) {
    let exp: MessageQueue<ExperienceBatch> =
        w.rt.block_on(MessageQueue::subscribe_latest(
            &w.session,
            &keys::experience_all(&run.name),
            4,
        ))
        .unwrap();
    let dq: MessageQueue<DeltaQBatch> =
        w.rt.block_on(MessageQueue::subscribe_latest(
            &w.session,
            &keys::dq_all(&run.name),
            4,
        ))
        .unwrap();
    let t = Instant::now();
    let (mut e, mut d) = (None, None);
    while e.is_none() || d.is_none() {
        assert!(
            t.elapsed() < LONG,
            "no experience or ΔQ batch seen\n{}",
            logs[0].log_tail()
        );
        e = e.or_else(|| exp.try_recv().map(|m| m.msg));
        d = d.or_else(|| dq.try_recv().map(|m| m.msg));
        std::thread::sleep(Duration::from_millis(20));
    }
    (e.unwrap(), d.unwrap())
}

#[test]
fn a_hostile_peer_cannot_stop_stall_or_poison_training() {
    let _g = serial();
    let run = Run::new("hostile", "");
    let learner = run.learner(&[]);
    let mut a0 = run.actor("a0");
    let mut w = Watch::new(&run);
    let logs = vec![&learner, &a0];
    w.until(LONG, "training", &logs, |w| {
        w.last_learner
            .as_ref()
            .is_some_and(|l| l.updates >= 20 && !l.warming_up)
            && !w.weights_seen.is_empty()
            && w.last_actor.contains_key("a0")
    });
    let team = w.team();
    let (exp, dq) = templates(&w, &run, &logs);
    let real_status = w.last_actor["a0"].clone();
    let real_learner_status = w.learner().clone();
    let mut p = Peer {
        run: &run,
        w,
        team,
        logs,
    };

    // 1. Experience under 1,100 actor names: the learner remembers a bounded number of senders.
    for i in 0..1100 {
        let mut b = exp.clone();
        b.actor = format!("m{i}");
        b.seq = 0;
        p.put(&p.exp_key(&b.actor), &b);
    }
    p.still_trains("1,100 actor names");
    let l = p.w.learner().clone();
    assert!(
        l.per_actor.len() <= 256,
        "senders remembered: {}",
        l.per_actor.len()
    );

    // 2. Extreme finite values in every float field of every message type.
    let before = p.rejected();
    for name in ["obs", "actions", "rewards", "next_obs"] {
        for sign in [1.0, -1.0] {
            let mut b = exp.clone();
            b.actor = format!("x-{name}");
            float_field(&mut b.steps[0], name)[0] = sign * EXTREME;
            p.put(&p.exp_key(&b.actor), &b);
        }
    }
    let mut d = dq.clone();
    d.actor = "x-thoughts".into();
    d.thoughts.data[0] = EXTREME;
    p.put(&p.dq_key(&d.actor), &d);
    let mut d = dq.clone();
    d.actor = "x-delta_q".into();
    d.delta_q.data[0] = -EXTREME;
    p.put(&p.dq_key(&d.actor), &d);
    p.w.until(
        Duration::from_secs(30),
        "10 extreme-value refusals",
        &p.logs,
        |w| {
            added(&before, &w.learner().rejected)
                .get("extreme_value")
                .is_some_and(|&n| n >= 10)
        },
    );
    // Status messages carry no training input: extreme values there are logged, not trained on.
    let mut s: ActorStatus = real_status.clone();
    s.actor = "x-status".into();
    s.recent_return = f64::from(EXTREME);
    for v in s.metrics.values_mut() {
        *v = -f64::from(EXTREME);
    }
    for e in &mut s.finished {
        e.ret = f64::from(EXTREME);
        e.comm_rate = f64::from(EXTREME);
    }
    p.put(&keys::actor_status(&run.name, "x-status"), &s);
    let mut ls: LearnerStatus = real_learner_status.clone();
    ls.updates_per_s = f64::from(EXTREME);
    ls.steps_per_s = -f64::from(EXTREME);
    p.put(&keys::learner_status(&run.name), &ls);
    // Weights from a non-learner with an extreme value: the actor refuses them by name.
    let mut fake = p.w.weights_seen.last().unwrap().clone();
    fake.version = 999_999_999;
    fake.tensors[0].data[0] = EXTREME;
    fake.checksum = Weights::compute_checksum(&fake.tensors);
    p.put(&keys::weights(&run.name, &p.team), &fake);
    p.still_trains("extreme finite values");
    assert!(
        read(&a0.log).contains("outside ±1000000"),
        "the actor says why it refused the weights\n{}",
        a0.log_tail()
    );
    p.w.until(LONG, "a0's next status", &p.logs, |w| {
        w.last_actor
            .get("a0")
            .is_some_and(|s| s.steps > real_status.steps)
    });
    assert_ne!(p.w.last_actor["a0"].version_in_use, 999_999_999);

    // 3. Oversized and malformed groups; 4. many empty steps, and more steps than allowed.
    let before = p.rejected();
    let n = exp.n_agents;
    let mut hostile: Vec<ExperienceBatch> = Vec::new();
    for members in [
        (0..n).chain([0]).collect::<Vec<u32>>(),
        (0..=n).collect(),
        (0..n).cycle().take(4 * n as usize).collect(),
    ] {
        let mut b = exp.clone();
        b.actor = "x-groups".into();
        b.steps[0].groups = vec![Group {
            initiator: 0,
            members,
        }];
        hostile.push(b);
    }
    for steps in [
        atoc_proto::MAX_STEPS_PER_BATCH,
        atoc_proto::MAX_STEPS_PER_BATCH + 1,
    ] {
        let mut b = exp.clone();
        b.actor = "x-empty".into();
        b.steps = vec![Step::default(); steps];
        hostile.push(b);
    }
    for b in &hostile {
        p.put(&p.exp_key(&b.actor), b);
    }
    p.w.until(
        Duration::from_secs(30),
        "5 refusals of bad groups and empty steps",
        &p.logs,
        |w| added(&before, &w.learner().rejected).values().sum::<u64>() >= 5,
    );
    eprintln!(
        "groups and empty steps refused as {:?}",
        added(&before, &p.w.learner().rejected)
    );
    p.still_trains("bad groups and empty steps");

    // 5. A payload over the protocol's size limit (refused by length, before any parsing).
    let before = p.rejected();
    let mut big = vec![0xc4u8; atoc_proto::limits::MAX_MESSAGE_BYTES + 1];
    big[0] = 0x80;
    let t = Instant::now();
    p.put_bytes(&p.exp_key("x-big"), big);
    p.w.until(
        Duration::from_secs(60),
        "the oversized payload to be refused as too_large",
        &p.logs,
        |w| {
            added(&before, &w.learner().rejected)
                .get("too_large")
                .is_some_and(|&n| n >= 1)
        },
    );
    eprintln!(
        "the oversized payload: refused as {:?} {:?} after the put",
        added(&before, &p.w.learner().rejected),
        t.elapsed()
    );
    p.still_trains("a payload over the size limit");

    drop(p);
    assert!(a0.child.try_wait().unwrap().is_none(), "a0 exited");
}

/// A sender that ignores the pace: the learner takes its batches only up to the limiter's
/// allowance plus `overshoot_steps` and refuses the rest as `over_limit`, so the updates it owes
/// stay bounded and the real actor delivers again soon after the flood (before the learner
/// enforced the allowance it owed ~430,000 updates after such a flood and the actor starved).
#[test]
fn a_10_s_flood_of_valid_experience_neither_stops_training_nor_starves_the_actors() {
    let _g = serial();
    let run = Run::new("hostile-flood", "");
    let learner = run.learner(&[]);
    let mut a0 = run.actor("a0");
    let mut w = Watch::new(&run);
    let logs = vec![&learner, &a0];
    w.until(LONG, "training", &logs, |w| {
        w.last_learner
            .as_ref()
            .is_some_and(|l| l.updates >= 20 && !l.warming_up)
            && !w.weights_seen.is_empty()
    });
    let team = w.team();
    let (exp, _) = templates(&w, &run, &logs);
    let mut p = Peer {
        run: &run,
        w,
        team,
        logs,
    };
    // A 10 s flood of valid batches under one name: training goes on meanwhile and after.
    let t = Instant::now();
    let u = p.w.learner().updates;
    let mut sent = 0u64;
    let mut b = exp.clone();
    b.actor = "x-flood".into();
    while t.elapsed() < Duration::from_secs(10) {
        b.seq = sent;
        p.put(&p.exp_key("x-flood"), &b);
        sent += 1;
    }
    p.w.until(LONG, "a status after the flood", &p.logs, |_| true);
    eprintln!(
        "flood: {sent} batches in {:?}; updates {u} -> {} meanwhile",
        t.elapsed(),
        p.w.learner().updates
    );
    p.still_trains("a 10 s flood");
    let over =
        p.w.learner()
            .rejected
            .get("over_limit")
            .copied()
            .unwrap_or(0);
    assert!(
        over > sent / 2,
        "most of the {sent} flood batches refused as over_limit, got {over}"
    );
    let after = Instant::now();
    let a0_batches = p.w.learner().per_actor.get("a0").map_or(0, |c| c.batches);
    p.w.until(LONG, "a0 to deliver after the flood", &p.logs, |w| {
        w.learner()
            .per_actor
            .get("a0")
            .is_some_and(|c| c.batches > a0_batches)
    });
    eprintln!(
        "flood: {over} batches refused as over_limit; a0 delivered again {:?} after the flood",
        after.elapsed()
    );
    drop(p);
    assert!(a0.child.try_wait().unwrap().is_none(), "a0 exited");
}
