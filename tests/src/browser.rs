//! Headless Chromium driven over the DevTools protocol: open a page, evaluate JavaScript in it,
//! take a screenshot. Enough for a test to check what a page drew from the page's own state.
//!
//! Chromium is found as `$ATOC_CHROMIUM`, else `chromium` or `chromium-browser` on the PATH
//! (Debian: `apt-get install chromium`; `.ci/run` installs it when missing).

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use base64::Engine;
use serde_json::{Value, json};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

/// A headless Chromium showing one page; killed when dropped.
pub struct Browser {
    child: Child,
    _profile: tempfile::TempDir,
    socket: WebSocket<MaybeTlsStream<TcpStream>>,
    next_id: u64,
}

/// The Chromium binary to run.
pub fn chromium() -> Result<PathBuf> {
    if let Some(p) = std::env::var_os("ATOC_CHROMIUM") {
        return Ok(p.into());
    }
    for name in ["chromium", "chromium-browser"] {
        let found = std::env::var_os("PATH")
            .into_iter()
            .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
            .map(|d| d.join(name))
            .find(|p| p.is_file());
        if let Some(p) = found {
            return Ok(p);
        }
    }
    bail!(
        "no Chromium: install it (Debian: apt-get install chromium) or set ATOC_CHROMIUM to its path"
    )
}

impl Browser {
    /// Starts Chromium on `url` with a `width`×`height` window and connects to the page.
    pub fn open(url: &str, width: u32, height: u32) -> Result<Browser> {
        let profile = tempfile::tempdir()?;
        let port = crate::free_port();
        let child = Command::new(chromium()?)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-dev-shm-usage",
                "--no-first-run",
                "--hide-scrollbars",
                &format!("--remote-debugging-port={port}"),
                &format!("--user-data-dir={}", profile.path().display()),
                &format!("--window-size={width},{height}"),
                url,
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("starting Chromium")?;
        let ws_url = page_socket(port, url, Duration::from_secs(30))?;
        let (socket, _) = tungstenite::connect(ws_url.as_str())
            .with_context(|| format!("connecting to the DevTools socket {ws_url}"))?;
        Ok(Browser {
            child,
            _profile: profile,
            socket,
            next_id: 1,
        })
    }

    /// Calls a DevTools method and returns its `result`.
    pub fn call(&mut self, method: &str, params: Value) -> Result<Value> {
        let id = self.next_id;
        self.next_id += 1;
        let msg = json!({"id": id, "method": method, "params": params}).to_string();
        self.socket.send(Message::text(msg))?;
        loop {
            let Message::Text(text) = self.socket.read()? else {
                continue;
            };
            let v: Value = serde_json::from_str(text.as_str())?;
            if v["id"] != json!(id) {
                continue; // an event, or the answer to an earlier call
            }
            if let Some(err) = v.get("error") {
                bail!("{method}: {err}");
            }
            return Ok(v["result"].clone());
        }
    }

    /// Evaluates `expr` in the page; its value, as JSON.
    pub fn eval(&mut self, expr: &str) -> Result<Value> {
        let r = self.call(
            "Runtime.evaluate",
            json!({"expression": expr, "returnByValue": true}),
        )?;
        if let Some(e) = r.get("exceptionDetails") {
            bail!("evaluating {expr}: {e}");
        }
        Ok(r["result"]["value"].clone())
    }

    /// Evaluates `expr` until `ok` accepts its value; the last value when `limit` passes.
    pub fn eval_until(
        &mut self,
        expr: &str,
        limit: Duration,
        ok: impl Fn(&Value) -> bool,
    ) -> Result<Value, Value> {
        let t = Instant::now();
        loop {
            let v = self.eval(expr).unwrap_or_else(|e| json!(e.to_string()));
            if ok(&v) {
                return Ok(v);
            }
            if t.elapsed() > limit {
                return Err(v);
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// A PNG of the page as it is now.
    pub fn screenshot(&mut self, path: &Path) -> Result<()> {
        let r = self.call("Page.captureScreenshot", json!({"format": "png"}))?;
        let data = r["data"]
            .as_str()
            .ok_or_else(|| anyhow!("captureScreenshot returned no data"))?;
        let png = base64::engine::general_purpose::STANDARD.decode(data)?;
        std::fs::write(path, png).with_context(|| format!("writing {}", path.display()))
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The DevTools WebSocket URL of the page showing `url`, from Chromium's `/json/list`.
fn page_socket(port: u16, url: &str, limit: Duration) -> Result<String> {
    let t = Instant::now();
    loop {
        if let Ok(list) = http_get(port, "/json/list")
            && let Ok(targets) = serde_json::from_str::<Vec<Value>>(&list)
            && let Some(ws) = targets
                .iter()
                .find(|t| {
                    t["type"] == "page" && t["url"].as_str().is_some_and(|u| u.starts_with(url))
                })
                .and_then(|t| t["webSocketDebuggerUrl"].as_str())
        {
            return Ok(ws.to_owned());
        }
        if t.elapsed() > limit {
            bail!("Chromium showed no page for {url} on DevTools port {port} within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The body of `GET path` on 127.0.0.1:`port`. HTTP/1.1 with `Connection: close`, read up to its
/// `Content-Length`: Chromium's DevTools server answers nothing to HTTP/1.0 and keeps the
/// connection open after its answer.
pub fn http_get(port: u16, path: &str) -> Result<String> {
    let mut s = TcpStream::connect(("127.0.0.1", port))?;
    s.set_read_timeout(Some(Duration::from_secs(5)))?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
    )?;
    let mut raw = Vec::new();
    let mut buf = [0u8; 16 * 1024];
    loop {
        let n = s.read(&mut buf)?;
        raw.extend_from_slice(&buf[..n]);
        if n == 0 || response_complete(&raw) {
            break;
        }
    }
    let text = String::from_utf8_lossy(&raw);
    let (head, body) = text
        .split_once("\r\n\r\n")
        .ok_or_else(|| anyhow!("GET {path}: no header end in {text:?}"))?;
    if !head.starts_with("HTTP/1.1 200") && !head.starts_with("HTTP/1.0 200") {
        bail!("GET {path}: {}", head.lines().next().unwrap_or(head));
    }
    if head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked")
    {
        return dechunk(body).ok_or_else(|| anyhow!("GET {path}: bad chunked body {body:?}"));
    }
    Ok(body.to_owned())
}

/// The body of a chunked response (hyper answers HTTP/1.1 so when it streams).
fn dechunk(mut rest: &str) -> Option<String> {
    let mut out = String::new();
    loop {
        let (size, tail) = rest.split_once("\r\n")?;
        let size = usize::from_str_radix(size.split(';').next()?.trim(), 16).ok()?;
        if size == 0 {
            return Some(out);
        }
        out.push_str(tail.get(..size)?);
        rest = tail.get(size..)?.strip_prefix("\r\n")?;
    }
}

/// Whether `raw` holds a whole response: its headers and `Content-Length` bytes of body.
fn response_complete(raw: &[u8]) -> bool {
    let Some(end) = raw.windows(4).position(|w| w == b"\r\n\r\n") else {
        return false;
    };
    let head = String::from_utf8_lossy(&raw[..end]).to_ascii_lowercase();
    head.lines()
        .find_map(|l| l.strip_prefix("content-length:"))
        .and_then(|v| v.trim().parse::<usize>().ok())
        .is_some_and(|len| raw.len() >= end + 4 + len)
}
