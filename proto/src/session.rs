//! Opening Zenoh sessions: peer with explicit endpoints by default, client to a router, or any
//! Zenoh json5 config file with our options applied on top.

use std::path::PathBuf;

use secrecy::{ExposeSecret, SecretString};

use crate::error::ProtoError;

/// Zenoh session role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Talks directly to the peers it connects to or that connect to it (one machine, no router).
    #[default]
    Peer,
    /// Talks only through the router(s) in `connect`.
    Client,
    /// Routes for clients and peers (`atoc router`).
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

impl std::str::FromStr for Mode {
    type Err = ProtoError;

    fn from_str(s: &str) -> Result<Self, ProtoError> {
        match s {
            "peer" => Ok(Mode::Peer),
            "client" => Ok(Mode::Client),
            "router" => Ok(Mode::Router),
            other => Err(ProtoError::Config {
                setting: "mode".into(),
                detail: format!("{other:?} is not one of peer, client, router"),
            }),
        }
    }
}

/// How to open a session. Applied on top of `config_file` (or Zenoh's defaults): `mode` and
/// `multicast_scouting` always, `listen`/`connect` when non-empty, credentials when set. Every
/// session also lets a blocking put wait 5 minutes (Zenoh's default closes the link after 5 s).
/// `Debug` shows the password as `[REDACTED ...]`.
#[derive(Debug, Clone, Default)]
pub struct SessionOptions {
    pub mode: Mode,
    /// Zenoh endpoints to listen on, e.g. `tcp/127.0.0.1:7447`. Empty in peer mode: loopback
    /// only ([`PEER_DEFAULT_LISTEN`]) unless `config_file` names other endpoints.
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (peers or routers).
    pub connect: Vec<String>,
    /// A Zenoh json5 config (TLS, ACL, ...); the other options override what it sets.
    pub config_file: Option<PathBuf>,
    /// Off by default: sessions find each other only through explicit endpoints, so two runs on
    /// one LAN never mix.
    pub multicast_scouting: bool,
    /// User/password authentication (`auth_usrpwd`); both or neither.
    pub user: Option<String>,
    pub password: Option<SecretString>,
}

/// Where a peer listens when neither the options nor the config file say: loopback, a free port.
/// Zenoh's own default, `tcp/[::]:0`, is every interface, and a peer authenticates nobody.
pub const PEER_DEFAULT_LISTEN: &str = "tcp/127.0.0.1:0";

impl SessionOptions {
    /// Peer that listens on `endpoint` (the learner on one machine).
    pub fn peer_listen(endpoint: impl Into<String>) -> Self {
        SessionOptions {
            listen: vec![endpoint.into()],
            ..Self::default()
        }
    }

    /// Peer that connects to `endpoint` (an actor on one machine).
    pub fn peer_connect(endpoint: impl Into<String>) -> Self {
        SessionOptions {
            connect: vec![endpoint.into()],
            ..Self::default()
        }
    }

    /// Client of the router at `endpoint` (many machines).
    pub fn client(endpoint: impl Into<String>) -> Self {
        SessionOptions {
            mode: Mode::Client,
            connect: vec![endpoint.into()],
            ..Self::default()
        }
    }

    /// Context for an error opening a session as `role`. With credentials set it says that a
    /// refused user looks exactly like an unreachable router (Zenoh reports both as a timeout).
    pub fn open_hint(&self, role: &str) -> String {
        let mut m = format!(
            "opening the {role}'s Zenoh session ({} mode, connect {:?}, listen {:?})",
            self.mode.as_str(),
            self.connect,
            self.listen
        );
        if let Some(user) = &self.user {
            m += &format!(
                "; the router may have refused user {user:?}: a wrong or missing password looks the same as an \
                 unreachable router, so check --user/--password-file"
            );
        }
        m
    }

    /// The Zenoh configuration these options describe.
    pub fn to_config(&self) -> Result<zenoh::Config, ProtoError> {
        let mut config = match &self.config_file {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| ProtoError::Config {
                setting: format!("file {}", path.display()),
                detail: e.to_string(),
            })?,
            None => zenoh::Config::default(),
        };
        insert(&mut config, "mode", &json_str(self.mode.as_str()))?;
        let scouting = if self.multicast_scouting {
            "true"
        } else {
            "false"
        };
        insert(&mut config, "scouting/multicast/enabled", scouting)?;
        // Zenoh closes a link whose blocking put has waited 5 s for queue space, losing what was
        // queued. A learner busy checkpointing may not read for longer than that, so we wait
        // 5 min. (Not "forever" (-1): zenoh 1.10 then adds Duration::MAX to an Instant and
        // panics.) A dead peer still ends the wait sooner: its link closes (TCP reset, lease).
        insert(
            &mut config,
            BLOCK_WAIT_KEY,
            &BLOCK_WAIT_BEFORE_CLOSE_US.to_string(),
        )?;
        // Zenoh reassembles messages of up to 1 GiB by default. Up to the protocol's own limit
        // (plus 1 MiB of headroom) a message reaches the decoder, which refuses and counts what is
        // over the limit; Zenoh drops anything larger unseen, so no message can hold more memory.
        insert(
            &mut config,
            "transport/link/rx/max_message_size",
            &MAX_ZENOH_MESSAGE.to_string(),
        )?;
        if !self.listen.is_empty() {
            insert(&mut config, "listen/endpoints", &json_list(&self.listen))?;
        } else if self.mode == Mode::Peer && listens_by_zenoh_default(&config) {
            insert(
                &mut config,
                "listen/endpoints",
                &json_list(&[PEER_DEFAULT_LISTEN.to_string()]),
            )?;
        }
        if !self.connect.is_empty() {
            insert(&mut config, "connect/endpoints", &json_list(&self.connect))?;
        }
        match (&self.user, &self.password) {
            (Some(user), Some(password)) => {
                insert(&mut config, "transport/auth/usrpwd/user", &json_str(user))?;
                insert_secret(&mut config, "transport/auth/usrpwd/password", password)?;
            }
            (None, None) => {}
            _ => {
                return Err(ProtoError::Config {
                    setting: "user/password".into(),
                    detail: "give both a user and a password, or neither".into(),
                });
            }
        }
        Ok(config)
    }
}

/// The largest message Zenoh reassembles: the protocol's limit plus 1 MiB for headers.
pub const MAX_ZENOH_MESSAGE: usize = crate::limits::MAX_MESSAGE_BYTES + (1 << 20);

/// How long a blocking put may wait for queue space before Zenoh gives up on the link: 5 minutes.
pub const BLOCK_WAIT_BEFORE_CLOSE_US: u64 = 300_000_000;
const BLOCK_WAIT_KEY: &str = "transport/link/tx/queue/congestion_control/block/wait_before_close";

/// Opens a session as `opts` say.
pub async fn open_session(opts: &SessionOptions) -> Result<zenoh::Session, ProtoError> {
    let config = opts.to_config()?;
    zenoh::open(config).await.map_err(|e| {
        ProtoError::zenoh(
            format!(
                "open ({:?} mode, listen {:?}, connect {:?})",
                opts.mode, opts.listen, opts.connect
            ),
            e,
        )
    })
}

/// Whether the peer listen endpoints are still Zenoh's built-in ones (no file changed them).
fn listens_by_zenoh_default(config: &zenoh::Config) -> bool {
    let key = "listen/endpoints";
    config.get_json(key).ok() == zenoh::Config::default().get_json(key).ok()
}

/// Like [`insert`], but an error names the setting only, never the value.
fn insert_secret(
    config: &mut zenoh::Config,
    key: &str,
    value: &SecretString,
) -> Result<(), ProtoError> {
    config
        .insert_json5(key, &json_str(value.expose_secret()))
        .map_err(|_| ProtoError::Config {
            setting: key.into(),
            detail: "the value (not shown: it is secret) was refused".into(),
        })
}

fn insert(config: &mut zenoh::Config, key: &str, value: &str) -> Result<(), ProtoError> {
    config
        .insert_json5(key, value)
        .map_err(|e| ProtoError::Config {
            setting: key.into(),
            detail: format!("{value}: {e}"),
        })
}

/// A JSON string literal (escapes quotes and backslashes, so endpoints and passwords survive).
fn json_str(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn json_list(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|s| json_str(s)).collect();
    format!("[{}]", quoted.join(","))
}
