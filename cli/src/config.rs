//! The run configuration: one TOML file can hold everything; command-line flags override it;
//! presets give the paper's settings per scenario and a small one that learns in minutes.
//! Everything is validated before any process starts.

use std::path::{Path, PathBuf};
use std::sync::LazyLock;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use atoc_actor::ActorSettings;
use atoc_actor::world::ScenarioConfig;
use atoc_learner::{LearnerSettings, TeamSpec};
use atoc_model::{ChannelInput, CriticKind, LoneRule, Method, ModelConfig};

/// Network sizes shared by every team (the scenario fixes observation and action sizes).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct NetSizes {
    pub thought_dim: usize,
    pub encoder_hidden: usize,
    pub policy_hidden: [usize; 2],
    pub critic_hidden: [usize; 2],
    pub attention_hidden: usize,
    pub lstm_hidden: usize,
    /// `h̃` of agents in no group: `channel` (a group of one) or `identity` (`h̃ = h`).
    pub lone: LoneRule,
    /// `local` (the paper's `Q(o_i, a_i)`) or `neighbours` (also the nearest observed teammates'
    /// observations and actions).
    pub critic: CriticKind,
    /// Neighbour slots of the `neighbours` critic.
    pub critic_neighbours: usize,
    /// What the channel reads per group member: `thoughts` (the paper's) or `relative` (each
    /// member's thought with its position relative to the receiver; one sequence per receiver).
    pub channel_input: ChannelInput,
}

impl Default for NetSizes {
    fn default() -> Self {
        let m = ModelConfig::new(1, 1);
        Self {
            thought_dim: m.thought_dim,
            encoder_hidden: m.encoder_hidden,
            policy_hidden: m.policy_hidden,
            critic_hidden: m.critic_hidden,
            attention_hidden: m.attention_hidden,
            lstm_hidden: m.lstm_hidden,
            lone: m.lone,
            critic: m.critic,
            critic_neighbours: m.critic_neighbours,
            channel_input: m.channel_input,
        }
    }
}

impl NetSizes {
    /// The networks for a team of the world's `spec` (its observation and action sizes).
    pub fn model(&self, spec: &atoc_actor::world::TeamSpec) -> ModelConfig {
        ModelConfig {
            obs_dim: spec.obs_dim,
            act_dim: spec.act_dim,
            critic_only_dims: spec.critic_only_dims,
            thought_dim: self.thought_dim,
            encoder_hidden: self.encoder_hidden,
            policy_hidden: self.policy_hidden,
            critic_hidden: self.critic_hidden,
            attention_hidden: self.attention_hidden,
            lstm_hidden: self.lstm_hidden,
            lone: self.lone,
            critic: self.critic,
            critic_neighbours: self.critic_neighbours,
            channel_input: self.channel_input,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Run name: the `<run>` segment of every Zenoh key (`[A-Za-z0-9_-]{1,64}`).
    pub run: String,
    /// Where metrics, checkpoints and logs go; default `runs/<run>`.
    pub run_dir: Option<PathBuf>,
    /// `atoc`, `ddpg`, `commnet` or `bicnet`.
    pub method: Method,
    /// Master seed: network initialisation, and each actor's envs and noise (derived per actor).
    pub seed: u64,
    /// Actor processes `atoc train` starts.
    pub actors: usize,
    pub scenario: ScenarioConfig,
    pub net: NetSizes,
    pub actor: ActorSettings,
    pub learner: LearnerSettings,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            run: "atoc".into(),
            run_dir: None,
            method: Method::Atoc,
            seed: 1,
            actors: 2,
            scenario: ScenarioConfig::default(),
            net: NetSizes::default(),
            actor: ActorSettings::default(),
            learner: LearnerSettings::default(),
        }
    }
}

/// A `--preset`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// The paper's settings (for `--scenario`; default navigation N=50, L=50).
    Paper,
    /// Navigation with 10 agents and 10 landmarks and a smaller batch: learns in minutes.
    Small,
}

impl RunConfig {
    /// The run config of a preset (see `Preset`).
    pub fn preset(p: Preset) -> Self {
        match p {
            Preset::Paper => Self::default(),
            Preset::Small => Self::small(),
        }
    }

    fn small() -> Self {
        let mut c = Self {
            run: "small".into(),
            scenario: ScenarioConfig::navigation(10, 10),
            ..Self::default()
        };
        c.actor.envs = 4;
        c.learner.batch_rows = 512;
        c.learner.warmup_episodes = 8;
        c.learner.replay_capacity = 20_000;
        c.learner.updates_per_step = 0.5;
        c.learner.hyper.tau = 0.01;
        c.learner.checkpoint_every_s = 60.0;
        c
    }

    pub fn from_toml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading config {}", path.display()))?;
        toml::from_str(&text).with_context(|| format!("config {} is invalid", path.display()))
    }

    pub fn to_toml(&self) -> Result<String> {
        Ok(toml::to_string_pretty(self)?)
    }

    pub fn run_dir(&self) -> PathBuf {
        self.run_dir
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(&self.run))
    }

    /// Refuses the config with the first bad field named.
    pub fn validate(&self) -> Result<()> {
        atoc_proto::validate_name("run", &self.run)?;
        if !(1..=64).contains(&self.actors) {
            bail!("actors = {} is invalid: must be in 1..=64", self.actors);
        }
        self.scenario.validate()?;
        self.actor.validate()?;
        self.learner.validate()?;
        for t in self.teams()? {
            t.model
                .validate()
                .with_context(|| format!("net sizes for team {}", t.name))?;
        }
        Ok(())
    }

    /// Team specs and network configs, as the world declares them (no world is built).
    pub fn teams(&self) -> Result<Vec<TeamSpec>> {
        Ok(self
            .scenario
            .team_specs()?
            .iter()
            .map(|t| TeamSpec {
                name: t.name.clone(),
                n_agents: t.n_agents,
                model: self.net.model(t),
                max_group: self.actor.max_collaborators + 1,
            })
            .collect())
    }
}

/// Flags shared by the commands that read a run config.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ConfigArgs {
    /// TOML run config (see `atoc print-config` for every field and its default).
    #[arg(long, short = 'c')]
    pub config: Option<PathBuf>,
    /// Start from a preset.
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
    /// Scenario with the paper's settings.
    #[arg(long)]
    pub scenario: Option<ScenarioName>,
    /// Number of agents (navigation: also the number of landmarks; predator_prey: predators).
    #[arg(long)]
    pub agents: Option<usize>,
    /// Sight range (navigation, predator_prey): agents and landmarks farther than this are not
    /// observed (their slot is zeroed and a 0/1 seen flag per slot is appended: navigation's
    /// observation grows 32 -> 39, predator_prey's 40 -> 50) and cannot be chosen as
    /// collaborators. `unlimited` (the default): the k nearest at any distance.
    #[arg(long, value_name = "R|unlimited", value_parser = parse_view_radius)]
    pub view_radius: Option<ViewRadius>,
    /// The method every team trains with.
    #[arg(long)]
    pub method: Option<MethodName>,
    /// Run name (Zenoh key segment).
    #[arg(long)]
    pub run: Option<String>,
    /// Run directory (default `runs/<run>`).
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// Master seed: network initialisation, and each actor's envs and noise (derived per actor).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Envs stepped together by each actor.
    #[arg(long)]
    pub envs_per_actor: Option<usize>,
    /// Stop after this many learner updates (0 = no limit).
    #[arg(long)]
    pub max_updates: Option<u64>,
    /// Stop after this many collected episodes (0 = no limit).
    #[arg(long)]
    pub max_episodes: Option<u64>,
    /// Stop after this many minutes (0 = no limit).
    #[arg(long)]
    pub max_minutes: Option<f64>,
}

impl ConfigArgs {
    /// Preset or file, then flags; validated.
    pub fn resolve(&self) -> Result<RunConfig> {
        let mut c = match (&self.config, &self.preset) {
            (Some(_), Some(_)) => bail!("give --config or --preset, not both"),
            (Some(f), None) => RunConfig::from_toml_file(f)?,
            (None, Some(p)) => RunConfig::preset(*p),
            (None, None) => RunConfig::default(),
        };
        if let Some(s) = self.scenario {
            c.scenario = ScenarioConfig::by_name(s.0)?;
        }
        if let Some(n) = self.agents {
            c.scenario = c.scenario.with_agents(n);
        }
        if let Some(ViewRadius(r)) = self.view_radius {
            c.scenario = c.scenario.with_view_radius(r)?;
        }
        if let Some(m) = self.method {
            c.method = m.0;
        }
        if let Some(r) = &self.run {
            c.run = r.clone();
        }
        if let Some(d) = &self.run_dir {
            c.run_dir = Some(d.clone());
        }
        if let Some(s) = self.seed {
            c.seed = s;
        }
        if let Some(e) = self.envs_per_actor {
            c.actor.envs = e;
        }
        if let Some(u) = self.max_updates {
            c.learner.max_updates = u;
        }
        if let Some(e) = self.max_episodes {
            c.learner.max_episodes = e;
        }
        if let Some(m) = self.max_minutes {
            c.learner.max_minutes = m;
        }
        c.validate()?;
        Ok(c)
    }
}

/// A `--view-radius` value: a radius, or `None` for unlimited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewRadius(pub Option<f32>);

fn parse_view_radius(s: &str) -> Result<ViewRadius, String> {
    atoc_actor::world::view::parse_radius(s)
        .map(ViewRadius)
        .map_err(|e| e.to_string())
}

/// A `--scenario` value: a name from `ScenarioConfig::NAMES` (the TOML `scenario = ...` names),
/// which `--help` lists. Taken from the world rather than spelled out again here, so a new
/// scenario needs no change in the cli.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScenarioName(&'static str);

impl clap::ValueEnum for ScenarioName {
    fn value_variants<'a>() -> &'a [Self] {
        static ALL: LazyLock<Vec<ScenarioName>> =
            LazyLock::new(|| ScenarioConfig::NAMES.map(ScenarioName).to_vec());
        &ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.0))
    }
}

/// A `--method` value, listed in `--help` from `Method::ALL` (the names TOML's `method = ...` takes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MethodName(pub Method);

impl clap::ValueEnum for MethodName {
    fn value_variants<'a>() -> &'a [Self] {
        static ALL: LazyLock<Vec<MethodName>> =
            LazyLock::new(|| Method::ALL.map(MethodName).to_vec());
        &ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.0.as_str()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_round_trip_through_toml() {
        for &p in <Preset as clap::ValueEnum>::value_variants() {
            let c = RunConfig::preset(p);
            c.validate().unwrap();
            let back: RunConfig = toml::from_str(&c.to_toml().unwrap()).unwrap();
            assert_eq!(back, c);
        }
    }

    #[test]
    fn flags_override_the_file_and_bad_values_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("c.toml");
        std::fs::write(&f, "method = \"ddpg\"\n[scenario]\nscenario = \"navigation\"\nn_agents = 7\n[learner]\nbatch_rows = 700\n").unwrap();
        let args = ConfigArgs {
            config: Some(f.clone()),
            agents: Some(12),
            ..Default::default()
        };
        let c = args.resolve().unwrap();
        assert_eq!(c.method, Method::Ddpg);
        assert_eq!(c.learner.batch_rows, 700);
        let ScenarioConfig::Navigation(n) = &c.scenario else {
            panic!("navigation expected")
        };
        assert_eq!((n.n_agents, n.n_landmarks), (12, 12));

        std::fs::write(&f, "method = \"maddpg\"\n").unwrap();
        let e = ConfigArgs {
            config: Some(f.clone()),
            ..Default::default()
        }
        .resolve()
        .unwrap_err();
        assert!(
            format!("{e:#}").contains("maddpg") && format!("{e:#}").contains("commnet"),
            "{e:#}"
        );
        std::fs::write(&f, "[learner.hyper]\ngamma = 2.0\n").unwrap();
        let e = ConfigArgs {
            config: Some(f.clone()),
            ..Default::default()
        }
        .resolve()
        .unwrap_err();
        assert!(format!("{e:#}").contains("gamma"), "{e:#}");
        std::fs::write(&f, "[learner]\nbatch_size = 5\n").unwrap();
        let e = ConfigArgs {
            config: Some(f),
            ..Default::default()
        }
        .resolve()
        .unwrap_err();
        assert!(
            format!("{e:#}").contains("batch_size"),
            "unknown fields are refused: {e:#}"
        );
    }

    #[test]
    fn the_view_radius_flag_sets_the_sight_range_and_refuses_what_has_none() {
        let with = |scenario: &'static str, r: &str| ConfigArgs {
            scenario: Some(ScenarioName(scenario)),
            view_radius: Some(parse_view_radius(r).unwrap()),
            ..Default::default()
        };
        let c = with("navigation", "0.5").resolve().unwrap();
        assert_eq!(c.scenario.view_radius(), Some(Some(0.5)));
        let c = with("navigation", "unlimited").resolve().unwrap();
        assert_eq!(c.scenario.view_radius(), Some(None));
        let e = with("pushball", "0.5").resolve().unwrap_err();
        assert!(format!("{e:#}").contains("view_radius"), "{e:#}");
        for bad in ["0", "-1", "far"] {
            let e = parse_view_radius(bad).unwrap_err();
            assert!(e.contains(bad) && e.contains("unlimited"), "{e}");
        }
    }
}
