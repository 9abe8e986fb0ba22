//! `atoc eval`: test games with a checkpoint (or an untrained / random policy for comparison) and
//! the scenario's metrics as a table, mean ± std over the games. In a two-team scenario each team
//! may come from a checkpoint of its own (`--team prey=RUN`), so any trained predators meet any
//! trained prey.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use atoc_actor::TeamPolicy;
use atoc_actor::eval::{Baseline, MetricStats, paired_differences, play, play_baseline, summarise};
use atoc_actor::rollout::FinishedEpisode;
use atoc_model::ChannelInput;

use crate::{probes, threshold_sweep};
use atoc_cli::config::{ConfigArgs, RunConfig};
use atoc_cli::policies::{load_policies, load_team, resolve_checkpoint, run_config_of};

#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// A run directory (uses its newest checkpoint) or one checkpoint directory.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// One team's networks from another run or checkpoint, e.g. `--team prey=runs/pp-ddpg`
    /// (repeatable): each team plays with its own checkpoint's networks, method and sizes. Teams
    /// not named come from --checkpoint (without it, the first --team's run sets the scenario).
    #[arg(long = "team", value_name = "NAME=RUN", value_parser = parse_team_source)]
    pub teams: Vec<TeamSource>,
    /// Test games.
    #[arg(long, default_value_t = 30)]
    pub episodes: usize,
    /// Switch communication off at test time ("ATOC w/o comm").
    #[arg(long)]
    pub no_comm: bool,
    /// trained (the checkpoint), untrained (fresh networks), random (uniform actions), still
    /// (zero actions: the floor of every table) or scripted (a hand-written reference that reads
    /// the whole state: the ceiling of what the task allows in our physics).
    #[arg(long, value_enum, default_value_t = PolicyKind::Trained)]
    pub policy: PolicyKind,
    /// Play the same games with communication on and off and print each metric's paired
    /// difference (on − off) with its 95 % confidence interval.
    #[arg(long, conflicts_with_all = ["no_comm", "against"])]
    pub paired: bool,
    /// Play the same games with a second checkpoint and print the paired difference
    /// (--checkpoint − --against) with its 95 % confidence interval. --team swaps teams on
    /// --checkpoint's side only, so `--checkpoint B --team prey=A --against B` measures A's
    /// prey in B's prey's place.
    #[arg(long)]
    pub against: Option<PathBuf>,
    /// Also measure how much the trained policy uses what the channel brings, on the states
    /// of these games: how far its actions move when a group's message is swapped for another
    /// group's or cut, its gradient norms with respect to the message and to its own thought,
    /// and the messages' spread within groups (docs/results.md, "When communication is needed").
    #[arg(long)]
    pub channel_use: bool,
    /// Also measure where the trained critic points each agent: the cosine of ∂Q_i/∂a_i and of
    /// the action with the direction to the agent's nearest landmark (navigation; sighted and
    /// blind agents apart) or with the scripted ceiling's action (pushball, predator–prey's
    /// first team). An agent learns a move only if its critic's gradient points along it
    /// (docs/results.md, "When communication is needed").
    #[arg(long)]
    pub critic_aim: bool,
    /// Also measure who communicates (ATOC): for sighted and blind agents apart (navigation's
    /// relay and compass variants), the mean attention probability, the share of grouping steps
    /// at which each initiates (p >= the threshold), the share of steps spent in a group, and
    /// the share in a group with a sighted agent besides itself (what feeds a blind agent). With
    /// --threshold it shows which messages a higher threshold keeps.
    #[arg(long)]
    pub comm_by_role: bool,
    /// Also run the relay probe (navigation): fresh networks of the policy's sizes are trained
    /// on the states and groups of this policy's games (100 other games), through the channel
    /// and with it cut, to point every agent at its nearest landmark (supervised) and, for a
    /// local critic, to maximise the run's trained critic held fixed; scored on these games by
    /// cosine, sighted and blind agents apart. It says whether the networks and observations can
    /// carry what blind agents need at all, and whether the critic teaches it (minutes).
    #[arg(long)]
    pub relay_probe: bool,
    /// Games whose states the relay probe trains on (1..=10000).
    #[arg(long, default_value_t = 100)]
    pub probe_games: usize,
    /// The relay probe's Adam steps per network (1..=1000000).
    #[arg(long, default_value_t = 3000)]
    pub probe_steps: usize,
    /// The relay probe's fresh networks' channel input: `thoughts` (the paper's) or `relative`
    /// (each member's thought with its offset to the receiver); the policy's own by default.
    /// Tests a channel on the policy's states before any training run.
    #[arg(long, value_name = "INPUT", value_parser = parse_channel_input)]
    pub probe_channel: Option<ChannelInput>,
    /// The attention's threshold at test (ATOC: an agent initiates a group when p >= T), in
    /// [0, 1]; the run's own `[actor] threshold` by default. Sweeping it shows what each message
    /// buys: 0 makes every agent an initiator, 1 only those with p = 1. Applies to --against's
    /// run too.
    #[arg(long, value_name = "T")]
    pub threshold: Option<f32>,
    /// Also play the same games at each of these attention thresholds (ATOC), comma-separated
    /// in [0, 1], e.g. `0,0.25,0.5,0.75,1`: each one's comm rate and metrics, and their paired
    /// difference from the table's threshold (the run's own, or --threshold).
    #[arg(
        long,
        value_name = "T,T,...",
        value_delimiter = ',',
        conflicts_with = "no_comm"
    )]
    pub sweep_thresholds: Vec<f32>,
    /// Seed of the test worlds (the same seed gives the same games for every policy).
    #[arg(long, default_value_t = 1000)]
    pub eval_seed: u64,
    /// Also write the table as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Run config for untrained/random policies (with a checkpoint, its own config is used;
    /// --agents still applies, e.g. --agents 100 for the paper's transfer test).
    #[command(flatten)]
    pub config: ConfigArgs,
}

/// `--team NAME=RUN`: where one team's networks come from.
#[derive(Debug, Clone, PartialEq)]
pub struct TeamSource {
    pub team: String,
    pub run: PathBuf,
}

fn parse_channel_input(s: &str) -> Result<ChannelInput, String> {
    match s {
        "thoughts" => Ok(ChannelInput::Thoughts),
        "relative" => Ok(ChannelInput::Relative),
        _ => Err(format!(
            "{s:?} is not a channel input: expected thoughts or relative"
        )),
    }
}

fn parse_team_source(s: &str) -> Result<TeamSource, String> {
    match s.split_once('=') {
        Some((team, run)) if !team.is_empty() && !run.is_empty() => Ok(TeamSource {
            team: team.to_string(),
            run: PathBuf::from(run),
        }),
        _ => Err(format!(
            "{s:?} is not NAME=RUN (a team of the scenario, e.g. prey=runs/pp-ddpg)"
        )),
    }
}

/// What plays the test games.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PolicyKind {
    Trained,
    Untrained,
    Random,
    Still,
    Scripted,
}

pub fn run(a: EvalArgs) -> Result<()> {
    anyhow::ensure!(
        (1..=10_000).contains(&a.episodes),
        "--episodes {} is invalid: must be in 1..=10000",
        a.episodes
    );
    let ckpt = a
        .checkpoint
        .as_deref()
        .or(a.teams.first().map(|t| t.run.as_path()))
        .map(resolve_checkpoint)
        .transpose()?;
    if a.policy == PolicyKind::Trained && ckpt.is_none() {
        bail!("--policy trained needs --checkpoint or --team");
    }
    if a.policy != PolicyKind::Trained && !a.teams.is_empty() {
        bail!(
            "--team loads trained networks: it does not go with --policy {:?}",
            a.policy
        );
    }
    let cfg = eval_config(&a, ckpt.as_deref())?;
    threshold_sweep::validate(&a, &cfg)?;
    let episodes = games(&a, &cfg, ckpt.as_deref(), &a.teams, !a.no_comm)?;
    let table = summarise(&episodes);
    print_table(&cfg, &a, ckpt.as_deref(), &table);
    let mut json = table_json(&table);
    let other = if a.paired {
        Some((
            "communication off",
            games(&a, &cfg, ckpt.as_deref(), &a.teams, false)?,
        ))
    } else if let Some(b) = &a.against {
        let b_ckpt = resolve_checkpoint(b)?;
        let b_cfg = eval_config(&a, Some(&b_ckpt))?;
        anyhow::ensure!(
            b_cfg.scenario.same_games(&cfg.scenario),
            "--against {}: its scenario differs from --checkpoint's in more than what the agents \
             observe, the games would not be the same",
            b.display()
        );
        Some((
            "--against",
            games(&a, &b_cfg, Some(&b_ckpt), &[], !a.no_comm)?,
        ))
    } else {
        None
    };
    if let Some((label, b)) = other {
        let diff = paired_differences(&episodes, &b);
        print_paired(label, &diff);
        json.insert("paired_difference".into(), paired_json(&diff));
    }
    if !a.sweep_thresholds.is_empty() {
        let sweep = threshold_sweep::sweep(&a, &cfg, ckpt.as_deref(), &episodes)?;
        json.insert("threshold_sweep".into(), sweep);
    }
    anyhow::ensure!(
        (1..=10_000).contains(&a.probe_games),
        "--probe-games {} is invalid: must be in 1..=10000",
        a.probe_games
    );
    anyhow::ensure!(
        (1..=1_000_000).contains(&a.probe_steps),
        "--probe-steps {} is invalid: must be in 1..=1000000",
        a.probe_steps
    );
    if a.channel_use || a.critic_aim || a.comm_by_role || a.relay_probe {
        let dir = ckpt
            .as_deref()
            .filter(|_| a.policy == PolicyKind::Trained)
            .context(
                "--channel-use, --critic-aim, --comm-by-role and --relay-probe measure a trained \
                 policy: they need --checkpoint",
            )?;
        // Gradients with respect to inputs need an autodiff device.
        let dev = atoc_model::cpu_device().autodiff();
        let policies = || team_policies(&a, &a.teams, &cfg, dir, &dev);
        if a.channel_use
            && let Some(u) = probes::channel_use(&a, &cfg, policies()?, &dev)?
        {
            json.insert("channel_use".into(), u);
        }
        if a.critic_aim {
            let aim = probes::critic_aim(&a, &cfg, policies()?, &dev)?;
            json.insert("critic_aim".into(), aim);
        }
        if a.comm_by_role {
            let roles = probes::comm_roles(&a, &cfg, policies()?, &dev)?;
            json.insert("comm_by_role".into(), roles);
        }
        if a.relay_probe {
            let probe = probes::relay_probe(&a, &cfg, &policies, &dev)?;
            json.insert("relay_probe".into(), probe);
        }
    }
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&json)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

/// The checkpoint's own run config (or the command line's, without one), with `--agents` and
/// `--threshold` applied.
fn eval_config(a: &EvalArgs, ckpt: Option<&Path>) -> Result<RunConfig> {
    let mut cfg = match ckpt {
        Some(dir) => run_config_of(dir)?,
        None => a.config.resolve()?,
    };
    if let Some(n) = a.config.agents {
        cfg.scenario = cfg.scenario.with_agents(n);
        cfg.scenario.validate()?;
    }
    if let Some(t) = a.threshold {
        anyhow::ensure!(
            (0.0..=1.0).contains(&t),
            "--threshold {t} is invalid: must be in [0, 1]"
        );
        cfg.actor.threshold = t;
    }
    Ok(cfg)
}

/// The test games of `a.policy`, the same worlds (`--eval-seed`) whatever plays them; a trained
/// policy's teams come from `ckpt` except those that `teams` names.
pub(crate) fn games(
    a: &EvalArgs,
    cfg: &RunConfig,
    ckpt: Option<&Path>,
    teams: &[TeamSource],
    comm: bool,
) -> Result<Vec<FinishedEpisode>> {
    let dev = atoc_model::cpu_device();
    match a.policy {
        PolicyKind::Random => {
            play_baseline(&cfg.scenario, Baseline::Random, a.episodes, a.eval_seed)
        }
        PolicyKind::Still => {
            play_baseline(&cfg.scenario, Baseline::StayStill, a.episodes, a.eval_seed)
        }
        PolicyKind::Scripted => {
            play_baseline(&cfg.scenario, Baseline::Scripted, a.episodes, a.eval_seed)
        }
        PolicyKind::Trained | PolicyKind::Untrained => {
            let policies = match ckpt.filter(|_| a.policy == PolicyKind::Trained) {
                Some(dir) => team_policies(a, teams, cfg, dir, &dev)?,
                None => load_policies(cfg, None, &dev)?,
            };
            play(
                &cfg.scenario,
                policies,
                comm,
                cfg.actor.clone(),
                a.episodes,
                a.eval_seed,
                dev,
            )
        }
    }
}

/// Each metric's `{"mean", "std"}`, as `--json` writes the table.
pub(crate) fn table_json(
    table: &std::collections::BTreeMap<String, MetricStats>,
) -> serde_json::Map<String, serde_json::Value> {
    table
        .iter()
        .map(|(k, s)| (k.clone(), serde_json::json!({"mean": s.mean, "std": s.std})))
        .collect()
}

/// Each metric's paired difference as `{"mean", "ci95"}`.
pub(crate) fn paired_json(
    diff: &std::collections::BTreeMap<String, (f64, f64)>,
) -> serde_json::Value {
    diff.iter()
        .map(|(k, (m, h))| (k.clone(), serde_json::json!({"mean": m, "ci95": h})))
        .collect::<serde_json::Map<_, _>>()
        .into()
}

fn print_paired(label: &str, diff: &std::collections::BTreeMap<String, (f64, f64)>) {
    println!("paired difference over the same games (this − {label}), mean ± 95 % CI half-width");
    println!("{:<22} {:>12} {:>10}", "metric", "difference", "± ci95");
    for (k, (m, h)) in diff {
        let verdict = if (m - h) > 0.0 || (m + h) < 0.0 {
            "excludes 0"
        } else {
            ""
        };
        println!("{k:<22} {m:>12.4} {h:>10.4}  {verdict}");
    }
}

/// Each team from its `--team` checkpoint (in `sources`), the others from `dir`; a `--team` whose
/// run is of another scenario, or lacks the team, or sizes it otherwise, is refused naming both.
fn team_policies(
    a: &EvalArgs,
    sources: &[TeamSource],
    cfg: &RunConfig,
    dir: &Path,
    dev: &burn::tensor::Device,
) -> Result<Vec<TeamPolicy>> {
    let teams = cfg.teams()?;
    let names: Vec<&str> = teams.iter().map(|t| t.name.as_str()).collect();
    if let Some(bad) = sources.iter().find(|s| !names.contains(&s.team.as_str())) {
        bail!(
            "--team {}={}: scenario {} has no team {:?}; its teams: {}",
            bad.team,
            bad.run.display(),
            cfg.scenario.name(),
            bad.team,
            names.join(", ")
        );
    }
    teams
        .iter()
        .enumerate()
        .map(
            |(i, t)| match sources.iter().rev().find(|s| s.team == t.name) {
                None => load_team(cfg, i, Some(dir), dev),
                Some(s) => {
                    let other_dir = resolve_checkpoint(&s.run)?;
                    let other = eval_config(a, Some(&other_dir))?;
                    check_team_fits(cfg, dir, &other, &other_dir, t)?;
                    let j = other.teams()?.iter().position(|o| o.name == t.name);
                    load_team(&other, j.expect("checked"), Some(&other_dir), dev)
                }
            },
        )
        .collect()
}

/// `other` (from `other_dir`) can stand in for team `t` of `cfg` (from `dir`): same scenario, and
/// the team sees and acts in the same dimensions.
fn check_team_fits(
    cfg: &RunConfig,
    dir: &Path,
    other: &RunConfig,
    other_dir: &Path,
    t: &atoc_learner::TeamSpec,
) -> Result<()> {
    if other.scenario != cfg.scenario {
        bail!(
            "--team {}={}: its scenario ({} {}) differs from {}'s ({} {}): the games would not be the same",
            t.name,
            other_dir.display(),
            other.scenario.name(),
            agents(other),
            dir.display(),
            cfg.scenario.name(),
            agents(cfg)
        );
    }
    let theirs = other.teams()?.into_iter().find(|o| o.name == t.name);
    let dims = |m: &atoc_model::ModelConfig| (m.obs_dim, m.act_dim);
    match theirs {
        Some(o) if o.n_agents == t.n_agents && dims(&o.model) == dims(&t.model) => Ok(()),
        Some(o) => bail!(
            "--team {}={}: its team has {} agents with obs {} act {}, {} plays {} with obs {} act {}",
            t.name,
            other_dir.display(),
            o.n_agents,
            o.model.obs_dim,
            o.model.act_dim,
            dir.display(),
            t.n_agents,
            t.model.obs_dim,
            t.model.act_dim
        ),
        None => bail!(
            "--team {}={}: that run has no team {:?}",
            t.name,
            other_dir.display(),
            t.name
        ),
    }
}

fn print_table(
    cfg: &RunConfig,
    a: &EvalArgs,
    ckpt: Option<&Path>,
    table: &std::collections::BTreeMap<String, MetricStats>,
) {
    let what = match (a.policy, ckpt) {
        (PolicyKind::Trained, Some(c)) => format!("{} from {}", cfg.method, c.display()),
        (p, _) => format!("{} policy", format!("{p:?}").to_lowercase()),
    };
    let what = a.teams.iter().fold(what, |w, s| {
        format!("{w}; team {} from {}", s.team, s.run.display())
    });
    let comm = if a.no_comm {
        " (communication off)"
    } else {
        ""
    };
    println!(
        "{} test games of {} ({} agents), {what}{comm}, seed {}",
        a.episodes,
        cfg.scenario.name(),
        agents(cfg),
        a.eval_seed
    );
    println!("{:<22} {:>12} {:>10}", "metric", "mean", "std");
    for (k, s) in table {
        println!("{k:<22} {:>12.4} {:>10.4}", s.mean, s.std);
    }
}

fn agents(cfg: &RunConfig) -> usize {
    cfg.teams()
        .map(|t| t.iter().map(|t| t.n_agents).sum())
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use atoc_actor::world::ScenarioConfig;
    use atoc_learner::TeamTrainer;
    use atoc_learner::checkpoint::{self, CheckpointState};
    use atoc_model::Method;

    use super::*;

    /// A small predator–prey run config whose networks are trained by `method`.
    fn config(method: Method, predators: usize) -> RunConfig {
        let mut scenario = ScenarioConfig::predator_prey(predators, 2);
        if let ScenarioConfig::PredatorPrey(c) = &mut scenario {
            c.episode_len = 6;
        }
        let mut c = RunConfig {
            method,
            scenario,
            ..RunConfig::default()
        };
        c.net.thought_dim = 8;
        c.net.encoder_hidden = 8;
        c.net.policy_hidden = [8, 8];
        c.net.critic_hidden = [8, 8];
        c.net.attention_hidden = 4;
        c.net.lstm_hidden = 4;
        c
    }

    /// A checkpoint of `cfg`'s fresh networks in `<dir>/checkpoints/`, as the learner writes one.
    fn write_run(dir: &Path, cfg: &RunConfig) {
        let dev = atoc_model::cpu_device();
        let teams = cfg.teams().unwrap();
        let trainers: Vec<TeamTrainer> = teams
            .iter()
            .enumerate()
            .map(|(i, t)| {
                TeamTrainer::new(
                    &t.name,
                    cfg.method,
                    t.model.clone(),
                    cfg.learner.hyper.clone(),
                    atoc_model::team_seed(cfg.seed + 7, i),
                    &dev,
                )
            })
            .collect();
        let state = CheckpointState {
            updates: 1,
            version: 1,
            env_steps: 0,
            episodes: 0,
            warmup_end: None,
            method: cfg.method.as_str().into(),
            teams: teams.iter().map(|t| t.name.clone()).collect(),
            config: serde_json::to_value(cfg).unwrap(),
        };
        checkpoint::write(&dir.join("checkpoints"), &state, &trainers).unwrap();
    }

    fn args(checkpoint: &Path, teams: &[(&str, &Path)], json: &Path) -> EvalArgs {
        EvalArgs {
            checkpoint: Some(checkpoint.to_path_buf()),
            teams: teams
                .iter()
                .map(|(t, p)| TeamSource {
                    team: t.to_string(),
                    run: p.to_path_buf(),
                })
                .collect(),
            episodes: 2,
            no_comm: false,
            policy: PolicyKind::Trained,
            paired: true,
            against: None,
            channel_use: false,
            critic_aim: false,
            comm_by_role: false,
            sweep_thresholds: Vec::new(),
            relay_probe: false,
            probe_games: 100,
            probe_steps: 3000,
            probe_channel: None,
            threshold: None,
            eval_seed: 5,
            json: Some(json.to_path_buf()),
            config: ConfigArgs::default(),
        }
    }

    #[test]
    fn predators_and_prey_of_different_methods_meet_and_misfits_are_refused_naming_both() {
        let tmp = tempfile::tempdir().unwrap();
        let (atoc, ddpg) = (tmp.path().join("atoc"), tmp.path().join("ddpg"));
        write_run(&atoc, &config(Method::Atoc, 4));
        write_run(&ddpg, &config(Method::Ddpg, 4));
        let json = tmp.path().join("table.json");
        run(args(&atoc, &[("prey", &ddpg)], &json)).unwrap();
        let table: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let mean = table["return"]["mean"].as_f64().unwrap();
        assert!(mean.is_finite(), "{table}");
        assert!(table["paired_difference"]["return"]["ci95"].is_number());

        let dev = atoc_model::cpu_device();
        let a = args(&atoc, &[("prey", &ddpg)], &json);
        let cfg = eval_config(&a, Some(&resolve_checkpoint(&atoc).unwrap())).unwrap();
        let ps = team_policies(
            &a,
            &a.teams,
            &cfg,
            &resolve_checkpoint(&atoc).unwrap(),
            &dev,
        )
        .unwrap();
        let methods: Vec<Method> = ps.iter().map(|p| p.method).collect();
        assert_eq!(
            methods,
            [Method::Atoc, Method::Ddpg],
            "each team keeps its own method"
        );

        let nav = tmp.path().join("nav");
        write_run(
            &nav,
            &RunConfig {
                scenario: ScenarioConfig::navigation(3, 3),
                ..config(Method::Ddpg, 4)
            },
        );
        let big = tmp.path().join("big");
        write_run(&big, &config(Method::Ddpg, 6));
        for (team, other, says) in [
            ("prey", &nav, "navigation"),
            ("prey", &big, "differs"),
            ("wolves", &ddpg, "no team \"wolves\""),
        ] {
            let e = run(args(&atoc, &[(team, other)], &json)).unwrap_err();
            let e = format!("{e:#}");
            assert!(
                e.contains(&other.display().to_string()) && e.contains(says),
                "names the misfit: {e}"
            );
            if team == "prey" {
                assert!(
                    e.contains(&atoc.display().to_string()),
                    "and the base run: {e}"
                );
            }
        }
    }

    /// `--against` pairs runs that observe differently (full view against a view radius) on the
    /// same games, and refuses a run whose games differ (another agent count), naming it.
    #[test]
    fn against_pairs_runs_that_see_differently_but_not_other_games() {
        let tmp = tempfile::tempdir().unwrap();
        let nav = |n: usize, r: Option<f32>| RunConfig {
            scenario: ScenarioConfig::Navigation(atoc_actor::world::NavigationConfig {
                n_agents: n,
                n_landmarks: n,
                episode_len: 6,
                view_radius: r,
                ..Default::default()
            }),
            ..config(Method::Ddpg, 4)
        };
        let (full, near, more) = (
            tmp.path().join("full"),
            tmp.path().join("near"),
            tmp.path().join("more"),
        );
        write_run(&full, &nav(3, None));
        write_run(&near, &nav(3, Some(0.3)));
        write_run(&more, &nav(4, None));
        let json = tmp.path().join("t.json");
        let against = |other: &Path| {
            let mut a = args(&full, &[], &json);
            a.paired = false;
            a.against = Some(other.to_path_buf());
            run(a)
        };
        against(&near).unwrap();
        let t: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert!(
            t["paired_difference"]["occupied_pct"]["ci95"].is_number(),
            "{t}"
        );
        let e = format!("{:#}", against(&more).unwrap_err());
        assert!(
            e.contains(&more.display().to_string()) && e.contains("games would not be the same"),
            "{e}"
        );
    }

    /// `--checkpoint B --team prey=A --against B`: the swap is on the first side only, so the
    /// paired difference is A's prey in B's game minus B's own game.
    #[test]
    fn against_plays_its_own_teams_while_team_swaps_the_first_side() {
        let tmp = tempfile::tempdir().unwrap();
        let (atoc, ddpg) = (tmp.path().join("atoc"), tmp.path().join("ddpg"));
        write_run(&atoc, &config(Method::Atoc, 4));
        write_run(&ddpg, &config(Method::Ddpg, 4));
        let mean_of = |teams: &[(&str, &Path)], against: Option<&Path>| {
            let json = tmp.path().join("t.json");
            let mut a = args(&ddpg, teams, &json);
            a.paired = false;
            a.against = against.map(Path::to_path_buf);
            run(a).unwrap();
            let t: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
            t
        };
        let swapped = mean_of(&[("prey", &atoc)], None)["prey_score"]["mean"].as_f64();
        let own = mean_of(&[], None)["prey_score"]["mean"].as_f64();
        let (swapped, own) = (swapped.unwrap(), own.unwrap());
        assert_ne!(swapped, own, "ATOC's prey play differently from DDPG's");
        let paired = mean_of(&[("prey", &atoc)], Some(&ddpg));
        let d = paired["paired_difference"]["prey_score"]["mean"]
            .as_f64()
            .unwrap();
        assert!(
            (d - (swapped - own)).abs() < 1e-6,
            "{d} vs {swapped} − {own}"
        );
    }

    /// `--threshold` replaces the run's own at test: 0 makes every agent initiate, 1 none (an
    /// untrained attention's p is below 1); outside [0, 1] it is refused, naming the value.
    #[test]
    fn threshold_sets_who_initiates_at_test_and_is_checked() {
        let tmp = tempfile::tempdir().unwrap();
        let (atoc, json) = (tmp.path().join("atoc"), tmp.path().join("t.json"));
        write_run(&atoc, &config(Method::Atoc, 4));
        let comm_rate = |t: f32| {
            let mut a = args(&atoc, &[], &json);
            (a.paired, a.threshold) = (false, Some(t));
            run(a).unwrap();
            let t: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
            t["comm_rate"]["mean"].as_f64().unwrap()
        };
        let (all, none) = (comm_rate(0.0), comm_rate(1.0));
        assert!(
            all > 0.5 && none == 0.0,
            "comm rate {all} at 0, {none} at 1"
        );
        let mut a = args(&atoc, &[], &json);
        a.threshold = Some(1.5);
        let e = format!("{:#}", run(a).unwrap_err());
        assert!(e.contains("--threshold 1.5") && e.contains("[0, 1]"), "{e}");
    }

    /// `--relay-probe` writes every probe's cosines into the JSON, needs navigation (naming it)
    /// and refuses a budget outside its range, naming the value.
    #[test]
    fn relay_probe_is_written_needs_navigation_and_checks_its_budget() {
        let tmp = tempfile::tempdir().unwrap();
        let (run_dir, json) = (tmp.path().join("nav"), tmp.path().join("p.json"));
        let mut cfg = config(Method::Atoc, 4);
        let mut nav = ScenarioConfig::navigation(4, 4);
        if let ScenarioConfig::Navigation(c) = &mut nav {
            (c.episode_len, c.blind_agents) = (6, 2);
        }
        cfg.scenario = nav;
        write_run(&run_dir, &cfg);
        let probe_args = |dir: &Path| {
            let mut a = args(dir, &[], &json);
            (a.paired, a.relay_probe, a.probe_games, a.probe_steps) = (false, true, 2, 3);
            a
        };
        let mut relative = probe_args(&run_dir);
        relative.probe_channel = Some(ChannelInput::Relative);
        run(relative).unwrap();
        let t: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let p = &t["relay_probe"];
        assert_eq!(
            (&p["steps"], &p["channel_input"]),
            (&3.into(), &"relative".into()),
            "{p}"
        );
        for teacher in ["supervised", "critic"] {
            for part in ["channel", "cut"] {
                let blind = &p[teacher][part]["held_out"]["blind"];
                assert!(blind["cos"].as_f64().unwrap().is_finite(), "{p}");
            }
        }
        let mut a = probe_args(&run_dir);
        a.probe_steps = 0;
        let e = format!("{:#}", run(a).unwrap_err());
        assert!(e.contains("--probe-steps 0") && e.contains("1..="), "{e}");
        let pp = tmp.path().join("pp");
        write_run(&pp, &config(Method::Atoc, 4));
        let e = format!("{:#}", run(probe_args(&pp)).unwrap_err());
        assert!(e.contains("navigation"), "{e}");
    }

    /// `--critic-aim` outside navigation aims at the scripted move (predators: the chase) and
    /// writes the saturated share beside the cosines.
    #[test]
    fn critic_aim_on_predator_prey_aims_at_the_scripted_chase() {
        let tmp = tempfile::tempdir().unwrap();
        let (run_dir, json) = (tmp.path().join("pp"), tmp.path().join("aim.json"));
        write_run(&run_dir, &config(Method::Ddpg, 3));
        let mut a = args(&run_dir, &[], &json);
        (a.paired, a.critic_aim) = (false, true);
        run(a).unwrap();
        let t: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let aim = &t["critic_aim"];
        assert_eq!(aim["towards"], "the scripted action", "{aim}");
        // 2 games of 6 steps, 3 predators (the first team), none blind.
        assert_eq!(aim["sighted"]["rows"], 2 * 6 * 3, "{aim}");
        assert_eq!(aim["blind"]["rows"], 0, "{aim}");
        let saturated = aim["sighted"]["saturated"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&saturated), "{aim}");
        assert!(
            aim["sighted"]["grad_cos"].as_f64().unwrap().abs() <= 1.0,
            "{aim}"
        );
    }

    /// `--sweep-thresholds` plays each threshold: at 0 every agent initiates (comm rate 1 in
    /// these groups of 4 with unlimited view), at the table's own threshold the difference is 0
    /// exactly (the same games and decisions); bad thresholds and methods are refused by name.
    #[test]
    fn threshold_sweep_plays_each_threshold_against_the_tables() {
        let tmp = tempfile::tempdir().unwrap();
        let (run_dir, json) = (tmp.path().join("pp"), tmp.path().join("sweep.json"));
        write_run(&run_dir, &config(Method::Atoc, 4));
        let mut a = args(&run_dir, &[], &json);
        (a.paired, a.threshold, a.sweep_thresholds) = (false, Some(0.5), vec![0.0, 0.5, 1.0]);
        run(a).unwrap();
        let t: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let s = &t["threshold_sweep"];
        assert_eq!(s["0"]["comm_rate"]["mean"], 1.0, "{s}");
        let own = &s["0.5"]["paired_difference_from_own"]["return"];
        assert_eq!(
            (own["mean"].as_f64(), own["ci95"].as_f64()),
            (Some(0.0), Some(0.0)),
            "{s}"
        );
        assert_eq!(s["0.5"]["return"], t["return"], "{s}");
        assert!(s["1"]["comm_rate"]["mean"].as_f64().unwrap() <= 1.0, "{s}");

        let mut a = args(&run_dir, &[], &json);
        (a.paired, a.sweep_thresholds) = (false, vec![0.5, 1.5]);
        let e = format!("{:#}", run(a).unwrap_err());
        assert!(e.contains("1.5") && e.contains("[0, 1]"), "{e}");
        let ddpg = tmp.path().join("ddpg");
        write_run(&ddpg, &config(Method::Ddpg, 4));
        let mut a = args(&ddpg, &[], &json);
        (a.paired, a.sweep_thresholds) = (false, vec![0.5]);
        let e = format!("{:#}", run(a).unwrap_err());
        assert!(e.contains("ddpg") && e.contains("ATOC"), "{e}");
    }
}
