//! Zenoh session flags shared by `atoc learner`, `atoc actor` and `atoc router`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use atoc_proto::{Mode, SessionOptions};

/// The session modes a learner or actor can take (`atoc router` is the router).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ModeArg {
    /// Talk directly to the peers given (one machine, no router).
    #[default]
    Peer,
    /// Talk only through the router(s) in `--connect`.
    Client,
}

#[derive(Debug, Clone, Default, clap::Args)]
pub struct NetArgs {
    /// Zenoh mode.
    #[arg(long, value_enum, default_value_t = ModeArg::Peer)]
    pub mode: ModeArg,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Endpoint to connect to: the learner (peer mode) or a router (client mode) (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// A Zenoh json5 config file (TLS, access control); the flags above override what it sets.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh multicast scouting (off by default: endpoints are explicit).
    #[arg(long)]
    pub multicast: bool,
    /// User for Zenoh user/password authentication (or ATOC_ZENOH_USER).
    #[arg(long, env = "ATOC_ZENOH_USER")]
    pub user: Option<String>,
    /// File holding the password (or ATOC_ZENOH_PASSWORD); never passed on the command line.
    #[arg(long, env = "ATOC_ZENOH_PASSWORD_FILE")]
    pub password_file: Option<PathBuf>,
}

impl NetArgs {
    pub fn session(&self) -> Result<SessionOptions> {
        let mode = match self.mode {
            ModeArg::Peer => Mode::Peer,
            ModeArg::Client => Mode::Client,
        };
        let password = match &self.password_file {
            Some(p) => Some(
                std::fs::read_to_string(p)
                    .with_context(|| format!("reading password file {}", p.display()))?
                    .trim_end_matches(['\n', '\r'])
                    .to_string(),
            ),
            None => std::env::var("ATOC_ZENOH_PASSWORD").ok(),
        };
        Ok(SessionOptions {
            mode,
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            config_file: self.zenoh_config.clone(),
            multicast_scouting: self.multicast,
            user: self.user.clone(),
            password,
        })
    }
}
