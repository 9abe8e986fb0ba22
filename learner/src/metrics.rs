//! `<run>/metrics.jsonl`: one JSON object per line, `"kind": "episode"` for each finished
//! actor-episode, `"kind": "delta_q"` for each ΔQ batch the attention unit trained on, and
//! `"kind": "interval"` for periodic learner statistics. Lines are flushed as
//! written so a crash loses at most the line being written.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::Path;

use serde::Serialize;

pub struct MetricsLog {
    out: BufWriter<File>,
}

/// One finished episode as an actor reported it.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeLine<'a> {
    pub kind: &'static str,
    pub time_s: f64,
    pub actor: &'a str,
    pub team: &'a str,
    pub episode: u64,
    pub policy_version: u64,
    pub episodes_total: u64,
    pub updates: u64,
    #[serde(rename = "return")]
    pub ret: f64,
    pub comm_rate: f64,
    pub metrics: &'a std::collections::BTreeMap<String, f64>,
}

/// One ΔQ batch (one actor-episode of initiators) as the attention unit saw it.
#[derive(Debug, Clone, Serialize)]
pub struct DeltaQLine<'a> {
    pub kind: &'static str,
    pub time_s: f64,
    pub updates: u64,
    pub actor: &'a str,
    pub team: &'a str,
    pub episode: u64,
    pub samples: usize,
    pub dq_mean: f64,
    pub dq_std: f64,
    /// Share of initiators whose group's ΔQ was > 0.
    pub dq_positive: f64,
    /// The attention's AUC for "ΔQ > 0" on this batch before training on it (`null`: one class).
    pub auc_before: Option<f64>,
    pub attention_loss: f64,
}

/// Learner statistics over the last interval.
#[derive(Debug, Clone, Serialize, Default)]
pub struct IntervalLine {
    pub kind: &'static str,
    pub time_s: f64,
    pub updates: u64,
    pub version: u64,
    pub env_steps: u64,
    pub episodes: u64,
    pub updates_per_s: f64,
    pub agent_steps_per_s: f64,
    pub buffer_fill: u64,
    /// `null` when the interval had no update (or, for attention, no ΔQ batch): no value, not 0.
    pub critic_loss: Option<f64>,
    pub actor_loss: Option<f64>,
    pub attention_loss: Option<f64>,
    pub q_mean: Option<f64>,
    pub policy_lag: f64,
    pub rejected: u64,
    /// Share of loop time spent outside updates (decode, replay, publishing).
    pub overhead_share: f64,
    /// Share of the interval's actor statuses (about one per actor and second) that said the
    /// actor was held back by the samples-per-insert limiter; `null` without statuses.
    pub actors_waiting: Option<f64>,
}

impl MetricsLog {
    /// Appends to an existing log (a resumed run continues its curve).
    pub fn open(path: &Path) -> std::io::Result<Self> {
        let f = OpenOptions::new().create(true).append(true).open(path)?;
        Ok(Self {
            out: BufWriter::new(f),
        })
    }

    /// Episode lines per team already in the log at `path` (none if it does not exist): where a
    /// resumed run's `episodes_total` carries on, so its curve continues instead of restarting.
    /// Lines that do not parse (a crash may have cut the last one) are skipped.
    pub fn episodes_logged(
        path: &Path,
    ) -> std::io::Result<std::collections::BTreeMap<String, u64>> {
        let mut seen = std::collections::BTreeMap::new();
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(seen),
            Err(e) => return Err(e),
        };
        for v in text
            .lines()
            .filter(|l| l.contains(r#""kind":"episode""#))
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        {
            if let Some(team) = v["team"].as_str() {
                *seen.entry(team.to_string()).or_default() += 1;
            }
        }
        Ok(seen)
    }

    pub fn write<T: Serialize>(&mut self, line: &T) -> std::io::Result<()> {
        serde_json::to_writer(&mut self.out, line)?;
        self.out.write_all(b"\n")?;
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_append_across_reopen_and_parse_back() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("metrics.jsonl");
        let m = std::collections::BTreeMap::from([("collisions".to_string(), 3.0)]);
        let ep = EpisodeLine {
            kind: "episode",
            time_s: 1.5,
            actor: "a0",
            team: "agents",
            episode: 4,
            policy_version: 2,
            episodes_total: 9,
            updates: 10,
            ret: -12.5,
            comm_rate: 0.25,
            metrics: &m,
        };
        MetricsLog::open(&p).unwrap().write(&ep).unwrap();
        let iv = IntervalLine {
            kind: "interval",
            updates: 10,
            ..Default::default()
        };
        MetricsLog::open(&p).unwrap().write(&iv).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0]["return"], -12.5);
        assert_eq!(lines[0]["metrics"]["collisions"], 3.0);
        assert_eq!(lines[1]["kind"], "interval");
        std::fs::write(&p, format!("{text}{{\"kind\":\"episode\",\"team\":\"ag")).unwrap();
        let seen = MetricsLog::episodes_logged(&p).unwrap();
        assert_eq!(
            seen,
            [("agents".to_string(), 1)].into(),
            "the cut line is skipped"
        );
        assert!(
            MetricsLog::episodes_logged(&dir.path().join("none"))
                .unwrap()
                .is_empty()
        );
    }
}
