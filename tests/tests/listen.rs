//! A peer-mode actor listens on loopback only (docs/architecture.md, "Sessions"): Zenoh's own
//! default peer listener is `tcp/[::]:0`, every interface, with no authentication. The test finds
//! the real `atoc actor` process's listening sockets in /proc, and connects to each of their
//! ports on a non-loopback address of this host: it must be refused, while loopback answers.

use std::collections::HashSet;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use atoc_tests::{Proc, Run, serial};

/// The TCP sockets process `pid` listens on: its socket inodes (/proc/PID/fd) matched against
/// the LISTEN entries of /proc/PID/net/tcp and tcp6.
fn listening(pid: u32) -> Vec<SocketAddr> {
    let inodes: HashSet<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|d| {
            d.filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
                .filter_map(|l| {
                    let l = l.to_string_lossy().into_owned();
                    Some(l.strip_prefix("socket:[")?.strip_suffix(']')?.to_string())
                })
                .collect()
        })
        .unwrap_or_default();
    let mut out = Vec::new();
    for table in ["tcp", "tcp6"] {
        let text = std::fs::read_to_string(format!("/proc/{pid}/net/{table}")).unwrap_or_default();
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            // sl local_address rem_address st tx:rx tr:when retrnsmt uid timeout inode
            if f.len() > 9 && f[3] == "0A" && inodes.contains(f[9]) {
                out.push(parse_proc_addr(f[1]));
            }
        }
    }
    out
}

/// `0100007F:1F90` or a 32-hex-digit IPv6 address: the kernel writes each 32-bit word in host
/// (little-endian) byte order, the port in big-endian hex.
fn parse_proc_addr(s: &str) -> SocketAddr {
    let (ip, port) = s.split_once(':').expect("ADDR:PORT");
    let port = u16::from_str_radix(port, 16).unwrap();
    let words: Vec<u32> = (0..ip.len() / 8)
        .map(|i| u32::from_str_radix(&ip[i * 8..i * 8 + 8], 16).unwrap())
        .collect();
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    let ip = match bytes.len() {
        4 => IpAddr::V4(Ipv4Addr::new(bytes[0], bytes[1], bytes[2], bytes[3])),
        16 => IpAddr::V6(Ipv6Addr::from(<[u8; 16]>::try_from(bytes).unwrap())),
        n => panic!("{s}: {n} address bytes"),
    };
    SocketAddr::new(ip, port)
}

/// This host's addresses that are not loopback (nor IPv6 link-local, which needs a scope): the
/// IPv4 ones the kernel routes as LOCAL (/proc/net/fib_trie), the IPv6 ones of global scope
/// (/proc/net/if_inet6).
fn outside_addresses() -> Vec<IpAddr> {
    let mut out: Vec<IpAddr> = Vec::new();
    let trie = std::fs::read_to_string("/proc/net/fib_trie").unwrap_or_default();
    let mut last: Option<Ipv4Addr> = None;
    for line in trie.lines() {
        let line = line.trim_start();
        if let Some(ip) = line
            .strip_prefix("|-- ")
            .or_else(|| line.strip_prefix("+-- "))
        {
            last = ip.split('/').next().and_then(|ip| ip.parse().ok());
        } else if line.starts_with("/32 host LOCAL")
            && let Some(ip) = last
            && !ip.is_loopback()
            && !out.contains(&IpAddr::V4(ip))
        {
            out.push(IpAddr::V4(ip));
        }
    }
    let inet6 = std::fs::read_to_string("/proc/net/if_inet6").unwrap_or_default();
    for line in inet6.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        // address, ifindex, prefix length, scope (00 = global), flags, name
        if f.len() >= 4 && f[3] == "00" && f[0].len() == 32 {
            let bits = u128::from_str_radix(f[0], 16).unwrap();
            out.push(IpAddr::V6(Ipv6Addr::from(bits)));
        }
    }
    out
}

fn connects(addr: SocketAddr) -> bool {
    TcpStream::connect_timeout(&addr, Duration::from_secs(2)).is_ok()
}

#[test]
fn a_peer_mode_actor_is_not_reachable_from_outside() {
    let _g = serial();
    let outside = outside_addresses();
    if outside.is_empty() {
        eprintln!(
            "SKIPPED: this host has no non-loopback address to try the actor's ports on \
             (the check needs one; nothing was tested)"
        );
        return;
    }
    // No learner is needed: a peer opens its listener at once and keeps trying to connect.
    let run = Run::new("listen", "");
    let actor: Proc = run.actor("a-listen");
    let pid = actor.child.id();
    let t = Instant::now();
    let sockets = loop {
        let s = listening(pid);
        if !s.is_empty() {
            break s;
        }
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the actor opened no listening socket within 60 s (a Zenoh peer listens)\n{}",
            actor.log_tail()
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    for s in &sockets {
        assert!(
            s.ip().is_loopback(),
            "the actor listens on {s}: not loopback (outside addresses {outside:?})"
        );
        // Control: the port found is the actor's, and it answers where it should.
        assert!(
            connects(SocketAddr::new(s.ip(), s.port())),
            "{s} does not answer on loopback"
        );
        for ip in &outside {
            let there = SocketAddr::new(*ip, s.port());
            assert!(!connects(there), "the actor answers on {there}");
        }
    }
    eprintln!("actor listens on {sockets:?}; refused on {outside:?}");
}

#[test]
fn proc_addresses_parse() {
    assert_eq!(
        parse_proc_addr("0100007F:1F90"),
        "127.0.0.1:8080".parse().unwrap()
    );
    assert_eq!(
        parse_proc_addr("00000000000000000000000001000000:0050"),
        "[::1]:80".parse().unwrap()
    );
    assert_eq!(
        parse_proc_addr("00000000000000000000000000000000:1F90"),
        "[::]:8080".parse().unwrap()
    );
}
