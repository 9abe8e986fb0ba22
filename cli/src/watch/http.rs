//! The watch page's HTTP side (hyper, HTTP/1): `/` the page (HTML + JS compiled into the
//! binary), `/state` the current state as JSON, `/events` the same as server-sent events
//! (`live` on every change, `curves` about once a second). Read-only: GET only.

use std::convert::Infallible;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use bytes::Bytes;
use hyper::body::{Frame, Incoming};
use hyper::header::{CACHE_CONTROL, CONTENT_TYPE};
use hyper::server::conn::http1;
use hyper::service::service_fn;
use hyper::{Method, Request, Response, StatusCode};
use hyper_util::rt::TokioIo;
use tokio::net::TcpListener;
use tokio::sync::{mpsc, watch};

const PAGE: &str = include_str!("page.html");
/// A comment line this often keeps proxies and the browser from timing an idle stream out.
const KEEPALIVE: Duration = Duration::from_secs(15);

/// The latest JSON documents the page is fed.
#[derive(Clone)]
pub struct Feeds {
    pub live: watch::Receiver<Arc<str>>,
    pub curves: watch::Receiver<Arc<str>>,
}

/// Serves connections on `listener` until the task is dropped.
pub async fn serve(listener: TcpListener, feeds: Feeds) {
    loop {
        let stream = match listener.accept().await {
            Ok((stream, _)) => stream,
            Err(e) => {
                tracing::warn!("accepting an HTTP connection failed: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let feeds = feeds.clone();
        tokio::spawn(async move {
            let service = service_fn(move |req| {
                let feeds = feeds.clone();
                async move { Ok::<_, Infallible>(route(&req, &feeds)) }
            });
            if let Err(e) = http1::Builder::new()
                .serve_connection(TokioIo::new(stream), service)
                .await
            {
                tracing::debug!("HTTP connection ended: {e}");
            }
        });
    }
}

fn route(req: &Request<Incoming>, feeds: &Feeds) -> Response<Body> {
    if req.method() != Method::GET {
        return text(StatusCode::METHOD_NOT_ALLOWED, "only GET is served\n");
    }
    match req.uri().path() {
        "/" => reply(StatusCode::OK, "text/html; charset=utf-8", PAGE.into()),
        "/state" => {
            let doc = format!(
                r#"{{"live":{},"curves":{}}}"#,
                feeds.live.borrow().as_ref(),
                feeds.curves.borrow().as_ref()
            );
            reply(StatusCode::OK, "application/json", doc.into())
        }
        "/events" => events(feeds.clone()),
        other => text(
            StatusCode::NOT_FOUND,
            &format!("no page {other:?}: try /\n"),
        ),
    }
}

fn text(status: StatusCode, body: &str) -> Response<Body> {
    reply(status, "text/plain; charset=utf-8", body.to_owned().into())
}

fn reply(status: StatusCode, content_type: &str, body: Bytes) -> Response<Body> {
    let mut r = Response::new(Body::Full(Some(body)));
    *r.status_mut() = status;
    r.headers_mut().insert(
        CONTENT_TYPE,
        content_type.parse().expect("a valid header value"),
    );
    r.headers_mut().insert(
        CACHE_CONTROL,
        "no-store".parse().expect("a valid header value"),
    );
    r
}

/// An event stream: the current documents at once, then each new one. The stream ends when
/// the browser goes away (the send fails) or the watcher stops (the feeds close).
fn events(mut feeds: Feeds) -> Response<Body> {
    let (tx, rx) = mpsc::channel::<Bytes>(4);
    tokio::spawn(async move {
        let first = [
            event("live", &feeds.live.borrow_and_update()),
            event("curves", &feeds.curves.borrow_and_update()),
        ];
        for e in first {
            if tx.send(e).await.is_err() {
                return;
            }
        }
        loop {
            let next = tokio::select! {
                r = feeds.live.changed() => r.ok().map(|()| event("live", &feeds.live.borrow_and_update())),
                r = feeds.curves.changed() => r.ok().map(|()| event("curves", &feeds.curves.borrow_and_update())),
                () = tokio::time::sleep(KEEPALIVE) => Some(Bytes::from_static(b": keepalive\n\n")),
            };
            let Some(bytes) = next else { return };
            if tx.send(bytes).await.is_err() {
                return;
            }
        }
    });
    let mut r = reply(StatusCode::OK, "text/event-stream", Bytes::new());
    *r.body_mut() = Body::Events(rx);
    r
}

/// One server-sent event; the JSON is on one line, as `data:` requires.
fn event(name: &str, json: &str) -> Bytes {
    format!("event: {name}\ndata: {json}\n\n").into()
}

/// A response body: a whole document, or an event stream fed through a channel.
pub enum Body {
    Full(Option<Bytes>),
    Events(mpsc::Receiver<Bytes>),
}

impl hyper::body::Body for Body {
    type Data = Bytes;
    type Error = Infallible;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, Infallible>>> {
        match self.get_mut() {
            Body::Full(doc) => Poll::Ready(doc.take().map(|b| Ok(Frame::data(b)))),
            Body::Events(rx) => rx.poll_recv(cx).map(|b| b.map(|b| Ok(Frame::data(b)))),
        }
    }
}
