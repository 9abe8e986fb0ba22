//! The reproduction pipeline: `scripts/reproduce.sh` end to end on the small preset (train every
//! method, evaluate on the same games, write the table and the figure, skip finished runs when run
//! again), and every trained network committed under `results/` still loads and plays.

use std::path::{Path, PathBuf};
use std::process::Command;

use atoc_tests::{atoc_bin, read, repo, serial};

fn reproduce(scenario: &str, methods: &str, episodes: u32, out: &Path, docs: &Path) -> String {
    reproduce_with(scenario, methods, episodes, out, docs, &[])
}

fn reproduce_with(
    scenario: &str,
    methods: &str,
    episodes: u32,
    out: &Path,
    docs: &Path,
    extra: &[&str],
) -> String {
    let o = Command::new(repo().join("scripts/reproduce.sh"))
        .args([scenario, "--preset", "small", "--games", "2"])
        .args(extra)
        .args(["--episodes", &episodes.to_string()])
        .args(["--methods", methods])
        .arg("--out")
        .arg(out)
        .arg("--docs")
        .arg(docs)
        .arg("--atoc")
        .arg(atoc_bin())
        .current_dir(repo())
        .output()
        .expect("running scripts/reproduce.sh");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        o.status.success(),
        "reproduce.sh {scenario} failed:\n{text}"
    );
    text
}

/// The markdown table's data rows whose first cell is `row`.
fn table_row<'a>(md: &'a str, row: &str) -> Option<&'a str> {
    md.lines().find(|l| l.starts_with(&format!("| {row} |")))
}

#[test]
fn reproduce_sh_trains_evaluates_and_tabulates_navigation_then_skips_finished_runs() {
    let _g = serial();
    let tmp = tempfile::tempdir().unwrap();
    let (out, docs) = (tmp.path().join("runs"), tmp.path().join("docs"));
    // 24 episodes: three rounds of the 2 actors' 4 envs each, so the early rounds' episode reports
    // reach the metrics (for the figure) and the later ones train after the 8-episode warm-up.
    let results = tmp.path().join("results");
    let text = reproduce_with(
        "navigation",
        "atoc ddpg commnet bicnet",
        24,
        &out,
        &docs,
        &["--results", results.to_str().unwrap()],
    );
    for m in ["atoc", "ddpg", "commnet", "bicnet"] {
        assert!(
            text.contains(&format!("navigation/{m}: saved to")),
            "{m}'s row is saved as soon as its run finishes:\n{text}"
        );
        for f in [
            "agents.safetensors",
            "state.json",
            "metrics.jsonl",
            "eval.json",
        ] {
            assert!(results.join(m).join(f).is_file(), "results/{m}/{f}");
        }
    }
    let md = read(&docs.join("navigation.md"));
    for row in [
        "ATOC",
        "ATOC w/o comm (same network)",
        "DDPG",
        "CommNet",
        "BiCNet",
        "random",
        "stay still",
    ] {
        let line = table_row(&md, row).unwrap_or_else(|| panic!("no row {row} in:\n{md}"));
        assert!(!line.contains("NaN") && !line.contains("inf"), "{line}");
    }
    for pair in [
        "ATOC − ATOC w/o comm",
        "ATOC − DDPG",
        "ATOC − CommNet",
        "ATOC − BiCNet",
    ] {
        assert!(
            table_row(&md, pair).is_some(),
            "no paired row {pair} in:\n{md}"
        );
    }
    assert!(md.contains("Transfer to N = L = 20"), "{md}");
    let png = std::fs::read(docs.join("navigation-curves.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let json: serde_json::Value =
        serde_json::from_str(&read(&docs.join("navigation.json"))).unwrap();
    let reward = json["rows"]["ATOC"]["mean_reward"]["mean"]
        .as_f64()
        .unwrap();
    assert!(reward.is_finite() && reward < 0.0, "{reward}");

    let again = reproduce("navigation", "atoc ddpg", 24, &out, &docs);
    assert!(
        again.matches("finished (").count() == 2 && !again.contains("training 24 episodes"),
        "finished runs are not trained again:\n{again}"
    );
}

#[test]
fn reproduce_sh_cross_tabulates_predators_against_prey() {
    let _g = serial();
    let tmp = tempfile::tempdir().unwrap();
    let (out, docs) = (tmp.path().join("runs"), tmp.path().join("docs"));
    // The smoke budget: 2 episodes (the runs stop inside warm-up).
    reproduce("predator_prey", "atoc ddpg", 2, &out, &docs);
    let md = read(&docs.join("predator_prey.md"));
    let cross = md
        .split("## Cross-comparison")
        .nth(1)
        .unwrap_or_else(|| panic!("no cross table in:\n{md}"));
    for row in ["ATOC", "DDPG"] {
        let line = table_row(cross, row).unwrap_or_else(|| panic!("no row {row} in:\n{md}"));
        assert_eq!(
            line.matches('±').count(),
            2,
            "a cell per prey method: {line}"
        );
    }
    let json: serde_json::Value =
        serde_json::from_str(&read(&docs.join("predator_prey.json"))).unwrap();
    for cell in ["atoc-atoc", "atoc-ddpg", "ddpg-atoc", "ddpg-ddpg"] {
        let s = json["cross_predator_score"][cell]["mean"].as_f64();
        assert!(s.is_some_and(f64::is_finite), "{cell}: {json}");
    }
    paired_row_is_finite(&md, &json);
}

/// The paired table's DDPG row: both claims, each a finite difference with its interval.
fn paired_row_is_finite(md: &str, json: &serde_json::Value) {
    let paired = md
        .split("## Paired differences")
        .nth(1)
        .unwrap_or_else(|| panic!("no paired table in:\n{md}"));
    let line = table_row(paired, "DDPG").unwrap_or_else(|| panic!("no DDPG row in:\n{md}"));
    assert_eq!(line.matches('±').count(), 2, "{line}");
    for cell in ["atoc-predators-vs-ddpg", "atoc-prey-vs-ddpg"] {
        let d = &json["paired_predator_score"][cell];
        for k in ["mean", "ci95"] {
            assert!(
                d[k].as_f64().is_some_and(f64::is_finite),
                "{cell}.{k}: {json}"
            );
        }
    }
}

/// `--from-results` rebuilds a table from the committed networks alone, training nothing.
#[test]
fn reproduce_sh_tabulates_committed_networks_without_run_directories() {
    let _g = serial();
    let tmp = tempfile::tempdir().unwrap();
    let (out, docs) = (tmp.path().join("runs"), tmp.path().join("docs"));
    let committed = repo().join("results/small/predator_prey");
    let text = reproduce_with(
        "predator_prey",
        "atoc ddpg",
        400,
        &out,
        &docs,
        &["--from-results", committed.to_str().unwrap()],
    );
    assert!(!text.contains("training"), "nothing trains:\n{text}");
    assert!(!out.join("predator_prey/atoc").exists(), "no run directory");
    let md = read(&docs.join("predator_prey.md"));
    assert!(md.contains("--from-results"), "{md}");
    assert!(
        !md.contains("Not finished"),
        "the committed runs hold 400 episodes:\n{md}"
    );
    let built = built_commit();
    assert!(
        md.contains(&format!("binary of commit {built}")),
        "the table names the commit of the binary that evaluated ({built}):\n{md}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&read(&docs.join("predator_prey.json"))).unwrap();
    paired_row_is_finite(&md, &json);
}

/// The commit `atoc --version` names ("atoc 0.1.0 (commit abc1234)"), checked to look like one.
fn built_commit() -> String {
    let o = Command::new(atoc_bin()).arg("--version").output().unwrap();
    let version = String::from_utf8_lossy(&o.stdout).trim().to_string();
    let commit = version
        .strip_suffix(')')
        .and_then(|v| v.rsplit_once("(commit "))
        .map(|(_, c)| c.to_string())
        .unwrap_or_else(|| panic!("no commit in `atoc --version`: {version}"));
    assert!(
        commit.len() >= 7 && commit.chars().all(|c| c.is_ascii_hexdigit()),
        "a checkout's build names its commit: {version}"
    );
    commit
}

/// Every committed network under results/ (a directory with a checkpoint's `state.json`).
fn committed_rows() -> Vec<PathBuf> {
    fn walk(dir: &Path, rows: &mut Vec<PathBuf>) {
        if dir.join("state.json").is_file() {
            rows.push(dir.to_path_buf());
            return;
        }
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, rows);
            }
        }
    }
    let mut rows = Vec::new();
    walk(&repo().join("results"), &mut rows);
    rows.sort();
    rows
}

#[test]
fn every_committed_result_loads_and_plays_finite_test_games() {
    let rows = committed_rows();
    assert!(!rows.is_empty(), "results/ holds trained networks");
    let tmp = tempfile::tempdir().unwrap();
    for row in rows {
        let json = tmp.path().join("eval.json");
        let o = Command::new(atoc_bin())
            .args(["eval", "--episodes", "2", "--checkpoint"])
            .arg(&row)
            .arg("--json")
            .arg(&json)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "atoc eval --checkpoint {}: {}",
            row.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        let t: serde_json::Value = serde_json::from_str(&read(&json)).unwrap();
        let metrics = t.as_object().unwrap();
        assert!(metrics.contains_key("return"), "{}: {t}", row.display());
        for (k, v) in metrics {
            let mean = v["mean"].as_f64();
            assert!(
                mean.is_some_and(f64::is_finite),
                "{}: {k} = {v}",
                row.display()
            );
        }
    }
}
