//! What the watch page shows, without the transport: the latest frame of the watched actor, a
//! row per actor and one for the learner, and the learning curves, fed message by message and
//! turned into the JSON the page draws. Stale frames are refused here and counted.

use std::collections::BTreeMap;
use std::time::Instant;

use serde_json::{Value, json};

use atoc_proto::{ActorStatus, LearnerStatus, ViewFrame};

/// Points kept per curve; past it every second point is dropped (the curve stays whole, coarser).
const MAX_POINTS: usize = 2000;

/// Named series of `[x, y]` points.
type Series = BTreeMap<String, Vec<[f64; 2]>>;

/// One actor as its statuses describe it.
struct ActorRow {
    last: ActorStatus,
    seen: Instant,
    steps_per_s: f64,
    alive: bool,
}

/// The page's state.
#[derive(Default)]
pub struct Board {
    frame: Option<ViewFrame>,
    actors: BTreeMap<String, ActorRow>,
    learner: Option<LearnerStatus>,
    /// Per finished episode of the first team seen (as `atoc plot`): x = episodes so far.
    episodes: Series,
    /// Learner losses against updates.
    losses: Series,
    episodes_total: u64,
    first_team: Option<String>,
    /// Frames refused after decoding, by reason (decoding errors are counted by the queue).
    refused: BTreeMap<String, u64>,
    frames: u64,
}

impl Board {
    /// Takes a frame of the watched actor; refuses one that is not newer than the last frame of
    /// the same actor process (`stale`). A new incarnation is a restarted actor: taken.
    pub fn on_frame(&mut self, f: ViewFrame) -> Result<(), &'static str> {
        if let Some(last) = &self.frame
            && last.actor == f.actor
            && last.incarnation == f.incarnation
            && f.seq <= last.seq
        {
            *self.refused.entry("stale".into()).or_default() += 1;
            return Err("stale");
        }
        self.frames += 1;
        self.frame = Some(f);
        Ok(())
    }

    pub fn on_actor_status(&mut self, s: ActorStatus, now: Instant) {
        for ep in &s.finished {
            if self.first_team.get_or_insert_with(|| ep.team.clone()) != &ep.team {
                continue;
            }
            self.episodes_total += 1;
            let x = self.episodes_total as f64;
            push(&mut self.episodes, "return", x, ep.ret);
            push(&mut self.episodes, "comm_rate", x, ep.comm_rate);
            for (k, &y) in &ep.metrics {
                push(&mut self.episodes, k, x, y);
            }
        }
        let steps_per_s = self.actors.get(&s.actor).map_or(0.0, |row| {
            let dt = now.duration_since(row.seen).as_secs_f64();
            let ds = s.steps.saturating_sub(row.last.steps) as f64;
            if dt > 0.0 { ds / dt } else { row.steps_per_s }
        });
        let name = s.actor.clone();
        self.actors.insert(
            name,
            ActorRow {
                last: s,
                seen: now,
                steps_per_s,
                alive: true,
            },
        );
    }

    pub fn on_learner_status(&mut self, s: LearnerStatus) {
        let is_new_interval = self
            .learner
            .as_ref()
            .is_none_or(|l| l.losses != s.losses || l.updates > s.updates);
        if is_new_interval {
            for (k, &y) in &s.losses {
                push(&mut self.losses, k, s.updates as f64, y);
            }
        }
        self.learner = Some(s);
    }

    /// The actors whose liveliness tokens are visible now.
    pub fn set_alive(&mut self, alive: &[String]) {
        for (name, row) in &mut self.actors {
            row.alive = alive.contains(name);
        }
    }

    /// Frames accepted so far (the tests read it; the page gets it through `state`).
    #[cfg(test)]
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The frame, the tables and the watcher's own counts (small: sent on every change).
    /// `rejected` are the decoding failures the subscriptions counted, by reason.
    pub fn live_json(&self, watching: Option<&str>, rejected: &BTreeMap<String, u64>) -> Value {
        let now = Instant::now();
        let actors: Vec<Value> = self
            .actors
            .iter()
            .map(|(name, r)| {
                json!({
                    "actor": name,
                    "alive": r.alive,
                    "age_s": now.duration_since(r.seen).as_secs_f64(),
                    "steps": r.last.steps,
                    "steps_per_s": r.steps_per_s,
                    "episodes": r.last.episodes,
                    "recent_return": r.last.recent_return,
                    "version_in_use": r.last.version_in_use,
                    "waiting": r.last.waiting,
                    "view_frames": r.last.view_frames,
                })
            })
            .collect();
        let mut refused = rejected.clone();
        for (k, v) in &self.refused {
            *refused.entry(k.clone()).or_default() += v;
        }
        json!({
            "watching": watching,
            "frames": self.frames,
            "frame": self.frame.as_ref().map(frame_json),
            "actors": actors,
            "learner": self.learner,
            "refused": refused,
        })
    }

    /// Every curve (larger: sent about once a second).
    pub fn curves_json(&self) -> Value {
        json!({ "episodes": self.episodes, "learner": self.losses })
    }
}

fn push(s: &mut Series, k: &str, x: f64, y: f64) {
    if !y.is_finite() {
        return;
    }
    let points = s.entry(k.to_owned()).or_default();
    points.push([x, y]);
    if points.len() > MAX_POINTS {
        let kept: Vec<[f64; 2]> = points.iter().step_by(2).copied().collect();
        *points = kept;
    }
}

/// The frame with its float arrays as plain lists, for the page.
fn frame_json(f: &ViewFrame) -> Value {
    let teams: Vec<Value> = f
        .teams
        .iter()
        .map(|t| {
            json!({
                "name": t.name,
                "radius": t.radius,
                "positions": t.positions.data.chunks_exact(2).collect::<Vec<_>>(),
                "attention": t.attention.data,
                "groups": t.groups,
            })
        })
        .collect();
    json!({
        "actor": f.actor,
        "incarnation": f.incarnation,
        "seq": f.seq,
        "scenario": f.scenario,
        "env": f.env,
        "episode": f.episode,
        "step": f.step,
        "policy_version": f.policy_version,
        "arena": f.arena,
        "teams": teams,
        "landmarks": f.landmarks.data.chunks_exact(3).collect::<Vec<_>>(),
        "ball": f.ball.data.chunks_exact(3).collect::<Vec<_>>(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use atoc_proto::{EpisodeReport, F32Array, Group, SCHEMA, ViewTeam};

    fn frame(incarnation: u64, seq: u64) -> ViewFrame {
        ViewFrame {
            schema: SCHEMA,
            actor: "a0".into(),
            incarnation,
            seq,
            scenario: "navigation".into(),
            env: 0,
            episode: 3,
            step: 7,
            policy_version: 12,
            arena: 1.0,
            teams: vec![ViewTeam {
                name: "agents".into(),
                radius: 0.05,
                positions: F32Array::matrix(2, 2, vec![0.0, 0.5, -0.5, 0.25]).unwrap(),
                attention: F32Array::vector(vec![0.9, 0.1]),
                groups: vec![Group {
                    initiator: 0,
                    members: vec![0, 1],
                }],
            }],
            landmarks: F32Array::matrix(1, 3, vec![0.1, 0.2, 0.05]).unwrap(),
            ball: F32Array::zeros(vec![0, 3]),
        }
    }

    #[test]
    fn a_frame_not_newer_than_the_last_of_its_incarnation_is_refused_as_stale() {
        let mut b = Board::default();
        assert!(b.on_frame(frame(1, 5)).is_ok());
        assert_eq!(b.on_frame(frame(1, 5)), Err("stale"));
        assert_eq!(b.on_frame(frame(1, 4)), Err("stale"));
        assert!(b.on_frame(frame(1, 6)).is_ok());
        // A restarted actor counts from 0 again under a new incarnation.
        assert!(b.on_frame(frame(2, 0)).is_ok());
        assert_eq!(b.frames(), 3);
        let live = b.live_json(Some("a0"), &BTreeMap::from([("malformed".into(), 2)]));
        assert_eq!(live["refused"], json!({"malformed": 2, "stale": 2}));
        assert_eq!(
            live["frame"]["teams"][0]["positions"],
            json!([[0.0, 0.5], [-0.5, 0.25]])
        );
        assert_eq!(
            live["frame"]["teams"][0]["groups"][0]["members"],
            json!([0, 1])
        );
    }

    #[test]
    fn episode_reports_and_new_losses_grow_the_curves() {
        let mut b = Board::default();
        let report = |team: &str, ret: f64| EpisodeReport {
            team: team.into(),
            env: 0,
            episode: 0,
            policy_version: 0,
            ret,
            comm_rate: 0.5,
            metrics: BTreeMap::from([("collisions".into(), 2.0)]),
        };
        let status = |steps: u64, finished: Vec<EpisodeReport>| ActorStatus {
            schema: SCHEMA,
            actor: "a0".into(),
            steps,
            episodes: 0,
            recent_return: 0.0,
            metrics: BTreeMap::new(),
            version_in_use: 0,
            waiting: false,
            finished,
            view_frames: 0,
        };
        let t0 = Instant::now();
        b.on_actor_status(status(0, vec![report("agents", -3.0)]), t0);
        // Only the first team seen makes the episode curves, as in `atoc plot`.
        b.on_actor_status(
            status(100, vec![report("prey", 9.0), report("agents", -2.0)]),
            t0 + std::time::Duration::from_secs(2),
        );
        let c = b.curves_json();
        assert_eq!(c["episodes"]["return"], json!([[1.0, -3.0], [2.0, -2.0]]));
        assert_eq!(c["episodes"]["collisions"].as_array().unwrap().len(), 2);
        let live = b.live_json(None, &BTreeMap::new());
        assert_eq!(live["actors"][0]["steps_per_s"], json!(50.0));

        let mut l = crate::watch::board::tests::learner();
        b.on_learner_status(l.clone());
        b.on_learner_status(l.clone()); // the same interval again: no new point
        l.updates += 10;
        l.losses.insert("critic_loss".into(), 0.5);
        b.on_learner_status(l);
        assert_eq!(
            b.curves_json()["learner"]["critic_loss"],
            json!([[100.0, 0.25], [110.0, 0.5]])
        );
    }

    fn learner() -> LearnerStatus {
        LearnerStatus {
            schema: SCHEMA,
            version: 1,
            updates: 100,
            buffer_fill: 10,
            buffer_capacity: 100,
            per_actor: BTreeMap::new(),
            updates_per_s: 1.0,
            steps_per_s: 1.0,
            rejected: BTreeMap::new(),
            allowed_steps: 0,
            env_steps: 0,
            episodes: 0,
            warming_up: false,
            seq_gaps: 0,
            attention_updates: 0,
            losses: BTreeMap::from([("critic_loss".into(), 0.25)]),
        }
    }
}
