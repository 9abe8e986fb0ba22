//! A network namespace joined to the host by a veth pair: an actor's own host whose link a test
//! can cut (`ip netns`, root only).

use std::process::Command;

/// A network namespace with a veth pair to the host, removed when dropped.
pub struct Netns {
    /// The namespace's name, for `ip netns exec`.
    pub name: String,
    host_if: String,
    /// The host side's address, where a learner inside the host listens for the namespace.
    pub host_ip: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("running ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

impl Netns {
    /// Makes the namespace and its veth pair (host side up, `10.251.x.1/30`); an error where
    /// namespaces cannot be made (no root, no `ip`).
    pub fn create() -> Result<Netns, String> {
        let tag = std::process::id() % 100_000;
        let ns = Netns {
            name: format!("atoc-cut-{tag}"),
            host_if: format!("atch{tag}"),
            host_ip: format!("10.251.{}.1", tag % 250),
        };
        let peer_if = format!("atcn{tag}");
        let peer_ip = format!("10.251.{}.2/30", tag % 250);
        ip(&["netns", "add", &ns.name])?;
        let host_cidr = format!("{}/30", ns.host_ip);
        let steps: Vec<Vec<&str>> = vec![
            vec![
                "link",
                "add",
                &ns.host_if,
                "type",
                "veth",
                "peer",
                "name",
                &peer_if,
            ],
            vec!["link", "set", &peer_if, "netns", &ns.name],
            vec!["addr", "add", &host_cidr, "dev", &ns.host_if],
            vec!["link", "set", &ns.host_if, "up"],
            vec!["-n", &ns.name, "addr", "add", &peer_ip, "dev", &peer_if],
            vec!["-n", &ns.name, "link", "set", &peer_if, "up"],
            vec!["-n", &ns.name, "link", "set", "lo", "up"],
        ];
        for s in steps {
            ip(&s)?;
        }
        Ok(ns)
    }

    /// Brings the host side of the link up or down: a cut that both sides see as a dead link.
    pub fn set_link(&self, up: bool) {
        ip(&["link", "set", &self.host_if, if up { "up" } else { "down" }]).unwrap();
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = ip(&["link", "del", &self.host_if]);
        let _ = ip(&["netns", "del", &self.name]);
    }
}
