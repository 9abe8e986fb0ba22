//! Zenoh session flags shared by `atoc learner`, `atoc actor` and `atoc router`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use atoc_proto::{Mode, SecretString, SessionOptions};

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
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable). Default in peer mode: the
    /// learner tcp/127.0.0.1:7447, everyone else loopback on a free port (tcp/127.0.0.1:0), unless
    /// --zenoh-config names endpoints; give e.g. tcp/0.0.0.0:7447 to be reachable from elsewhere.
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
    /// File holding the password on its first line (or the password itself in ATOC_ZENOH_PASSWORD);
    /// never passed on the command line, never logged.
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
            Some(p) => Some(read_password(p)?),
            None => std::env::var("ATOC_ZENOH_PASSWORD")
                .ok()
                .map(SecretString::new),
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

/// The first line of a password file, without its line end; an empty one is an error (Zenoh
/// would refuse it at the router, where it looks like a wrong password).
fn read_password(path: &std::path::Path) -> Result<SecretString> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading password file {}", path.display()))?;
    let password = text.lines().next().unwrap_or_default();
    anyhow::ensure!(
        !password.is_empty(),
        "password file {} is empty: it must hold the password on its first line",
        path.display()
    );
    Ok(SecretString::new(password.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args_with(file: &std::path::Path) -> NetArgs {
        NetArgs {
            mode: ModeArg::Client,
            connect: vec!["tcp/10.0.0.1:7447".into()],
            user: Some("actor".into()),
            password_file: Some(file.to_path_buf()),
            ..NetArgs::default()
        }
    }

    #[test]
    fn the_password_file_is_read_and_never_shown() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("actor.password");
        std::fs::write(&file, "hunter2-pa55\n").unwrap();
        let args = args_with(&file);
        let opts = args.session().unwrap();
        use atoc_proto::ExposeSecret;
        assert_eq!(
            opts.password.as_ref().unwrap().expose_secret(),
            "hunter2-pa55"
        );
        let shown = format!("{args:?} {opts:?} {}", opts.open_hint("actor"));
        assert!(!shown.contains("hunter2"), "{shown}");
    }

    #[test]
    fn an_empty_or_missing_password_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let empty = dir.path().join("empty.password");
        std::fs::write(&empty, "\n").unwrap();
        let err = format!("{:#}", args_with(&empty).session().unwrap_err());
        assert!(
            err.contains("empty.password") && err.contains("empty"),
            "{err}"
        );
        let missing = dir.path().join("missing.password");
        let err = format!("{:#}", args_with(&missing).session().unwrap_err());
        assert!(err.contains("missing.password"), "{err}");
    }
}
