//! A scripted OpenAI-compatible server on `127.0.0.1:0`, for tests with no
//! LLM: replies come from a queue, then from a responder function, or from
//! the heuristic ("smart" mode) so whole episodes run against it. It records
//! every request and the usage it reported, so tests can check that results
//! count exactly the tokens the server said.
//!
//! Minimal HTTP/1.1: request line, headers, `Content-Length` body; every
//! response closes its connection (`Connection: close`).

use super::client::REQUEST_ID_HEADER;
use crate::prompt::answer_json;
use crate::reasoner::{Reasoner, ReasonerRequest, Usage};
use serde_json::{Value, json};
use std::collections::{HashMap, VecDeque};
use std::io;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::task::JoinHandle;

/// One scripted answer.
#[derive(Clone, Debug)]
pub enum Reply {
    /// 200 with this `message.content` and this `usage`.
    Json(String, Usage),
    /// 200 with prose content (usage derived from lengths).
    Text(String),
    /// 200 with content that is broken JSON.
    Malformed,
    /// 200 with this content and `finish_reason: "length"`.
    Truncated(String),
    /// Wait, then answer; if the client hangs up meanwhile, nothing is sent or counted.
    Delay(Duration, Box<Reply>),
    /// This status with an error body; `Some(secs)` adds `Retry-After`.
    Status(u16, Option<u64>),
    /// This status with this raw body (e.g. a 400 naming `response_format`).
    Body(u16, String),
    /// This status, these headers and this raw body (a `Retry-After` date).
    BodyWith(u16, Vec<(String, String)>, String),
    /// Read the request, then close the connection without answering.
    Drop,
}

impl Reply {
    /// A 200 whose content is this JSON value, usage derived from lengths.
    pub fn value(v: &Value) -> Reply {
        Reply::Text(v.to_string())
    }
}

/// A request as the mock saw it.
#[derive(Clone, Debug)]
pub struct MockRequest {
    /// `POST` etc.
    pub method: String,
    /// `/v1/chat/completions` etc.
    pub path: String,
    /// Headers, names lower-cased.
    pub headers: Vec<(String, String)>,
    /// Raw body.
    pub body: String,
}

impl MockRequest {
    /// The body as JSON (`Null` if it is not).
    pub fn json(&self) -> Value {
        serde_json::from_str(&self.body).unwrap_or(Value::Null)
    }

    /// A header by lower-case name.
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    }

    /// The reasoner request id the LLM client sent, if any.
    pub fn request_id(&self) -> Option<u64> {
        self.header(REQUEST_ID_HEADER)?.parse().ok()
    }

    /// The `messages` array's contents, in order.
    pub fn messages(&self) -> Vec<(String, String)> {
        let v = self.json();
        v.get("messages")
            .and_then(Value::as_array)
            .map(|ms| {
                ms.iter()
                    .map(|m| {
                        let f = |k| {
                            m.get(k)
                                .and_then(Value::as_str)
                                .unwrap_or_default()
                                .to_string()
                        };
                        (f("role"), f("content"))
                    })
                    .collect()
            })
            .unwrap_or_default()
    }
}

/// Requests being answered, by id, shared between an `LlmReasoner` (which
/// publishes) and the mock's smart mode (which looks them up).
#[derive(Clone, Default)]
pub struct RequestTap(Arc<Mutex<HashMap<u64, ReasonerRequest>>>);

/// Removes a published request when its answer is done.
pub struct TapGuard {
    tap: RequestTap,
    id: u64,
}

impl Drop for TapGuard {
    fn drop(&mut self) {
        lock(&self.tap.0).remove(&self.id);
    }
}

impl RequestTap {
    /// Publishes `req` until the guard is dropped.
    pub fn publish(&self, req: &ReasonerRequest) -> TapGuard {
        lock(&self.0).insert(req.id, req.clone());
        TapGuard {
            tap: self.clone(),
            id: req.id,
        }
    }

    /// The published request with this id.
    pub fn get(&self, id: u64) -> Option<ReasonerRequest> {
        lock(&self.0).get(&id).cloned()
    }
}

/// A function of the request that picks the reply.
pub type Responder = Arc<dyn Fn(&MockRequest) -> Reply + Send + Sync>;

#[derive(Clone)]
enum Fallback {
    None,
    Func(Responder),
    Smart(RequestTap, Arc<dyn Reasoner>),
}

struct Shared {
    queue: Mutex<VecDeque<Reply>>,
    requests: Mutex<Vec<MockRequest>>,
    usage: Mutex<Usage>,
    answered: Mutex<u32>,
    fallback: Mutex<Fallback>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The mock server. Stops when dropped.
pub struct MockLlmServer {
    addr: SocketAddr,
    shared: Arc<Shared>,
    task: JoinHandle<()>,
}

impl Drop for MockLlmServer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl MockLlmServer {
    /// Starts a server that answers from its queue, then with HTTP 500.
    pub async fn start() -> io::Result<MockLlmServer> {
        Self::start_with(Fallback::None).await
    }

    /// Starts a server that answers from its queue, then with `f(request)`.
    pub async fn with_responder(
        f: impl Fn(&MockRequest) -> Reply + Send + Sync + 'static,
    ) -> io::Result<MockLlmServer> {
        Self::start_with(Fallback::Func(Arc::new(f))).await
    }

    /// Starts a server that answers from its queue, then validly: it looks
    /// the request up in `tap` (by the client's request-id header), asks
    /// `reasoner` (the heuristic) and writes its answer in the stage's shape.
    pub async fn smart(tap: RequestTap, reasoner: Arc<dyn Reasoner>) -> io::Result<MockLlmServer> {
        Self::start_with(Fallback::Smart(tap, reasoner)).await
    }

    async fn start_with(fallback: Fallback) -> io::Result<MockLlmServer> {
        let listener = TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        let shared = Arc::new(Shared {
            queue: Mutex::new(VecDeque::new()),
            requests: Mutex::new(Vec::new()),
            usage: Mutex::new(Usage::default()),
            answered: Mutex::new(0),
            fallback: Mutex::new(fallback),
        });
        let s = shared.clone();
        let task = tokio::spawn(async move {
            loop {
                let Ok((stream, _)) = listener.accept().await else {
                    continue;
                };
                let s = s.clone();
                tokio::spawn(async move {
                    let _ = serve(stream, s).await;
                });
            }
        });
        Ok(MockLlmServer { addr, shared, task })
    }

    /// `http://127.0.0.1:<port>/v1`, for `LlmConfig::base_url`.
    pub fn base_url(&self) -> String {
        format!("http://{}/v1", self.addr)
    }

    /// The bound address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Queues a reply (served before the fallback mode).
    pub fn push(&self, reply: Reply) {
        lock(&self.shared.queue).push_back(reply);
    }

    /// Queues several replies.
    pub fn push_all(&self, replies: impl IntoIterator<Item = Reply>) {
        lock(&self.shared.queue).extend(replies);
    }

    /// Every request received so far, in arrival order.
    pub fn requests(&self) -> Vec<MockRequest> {
        lock(&self.shared.requests).clone()
    }

    /// Usage summed over the completions actually sent (not over dropped or delayed-away ones).
    pub fn reported_usage(&self) -> Usage {
        *lock(&self.shared.usage)
    }

    /// Completions (200 answers) actually sent.
    pub fn completions_sent(&self) -> u32 {
        *lock(&self.shared.answered)
    }
}

/// Reads one request; `None` on EOF or garbage.
async fn read_request(stream: &mut TcpStream) -> io::Result<Option<MockRequest>> {
    let mut buf = Vec::with_capacity(4096);
    let mut chunk = [0u8; 4096];
    let header_end = loop {
        if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            break i;
        }
        if buf.len() > 1 << 20 {
            return Ok(None);
        }
        let n = stream.read(&mut chunk).await?;
        if n == 0 {
            return Ok(None);
        }
        buf.extend_from_slice(&chunk[..n]);
    };
    let head = String::from_utf8_lossy(&buf[..header_end]).to_string();
    let mut lines = head.split("\r\n");
    let mut first = lines.next().unwrap_or_default().split_whitespace();
    let method = first.next().unwrap_or_default().to_string();
    let path = first.next().unwrap_or_default().to_string();
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    let len = headers
        .iter()
        .find(|(k, _)| k == "content-length")
        .and_then(|(_, v)| v.parse::<usize>().ok())
        .unwrap_or(0);
    let mut body = buf[header_end + 4..].to_vec();
    while body.len() < len {
        let n = stream.read(&mut chunk).await?;
        if n == 0 {
            return Ok(None);
        }
        body.extend_from_slice(&chunk[..n]);
    }
    body.truncate(len);
    Ok(Some(MockRequest {
        method,
        path,
        headers,
        body: String::from_utf8_lossy(&body).to_string(),
    }))
}

async fn serve(mut stream: TcpStream, s: Arc<Shared>) -> io::Result<()> {
    let Some(req) = read_request(&mut stream).await? else {
        return Ok(());
    };
    lock(&s.requests).push(req.clone());
    if req.method == "GET" && (req.path.ends_with("/models") || req.path == "/health") {
        let body = json!({"object": "list", "data": [{"id": "mock", "object": "model"}]});
        return write_response(&mut stream, 200, &[], &body.to_string()).await;
    }
    let queued = lock(&s.queue).pop_front();
    let mut reply = match queued {
        Some(r) => r,
        None => {
            let fallback = lock(&s.fallback).clone();
            match fallback {
                Fallback::None => Reply::Body(500, "{\"error\":\"mock: script exhausted\"}".into()),
                Fallback::Func(f) => f(&req),
                Fallback::Smart(tap, reasoner) => smart_reply(&req, &tap, reasoner.as_ref()).await,
            }
        }
    };
    loop {
        match reply {
            Reply::Delay(d, next) => {
                let mut probe = [0u8; 1];
                tokio::select! {
                    _ = tokio::time::sleep(d) => {}
                    // The client hung up (its timeout fired): send and count nothing.
                    _ = stream.read(&mut probe) => return Ok(()),
                }
                reply = *next;
            }
            Reply::Drop => {
                return stream.shutdown().await;
            }
            Reply::Status(code, retry_after) => {
                let ra = retry_after.map(|s| ("Retry-After", s.to_string()));
                let hdrs: Vec<(&str, String)> = ra.into_iter().collect();
                let body =
                    json!({"error": {"message": format!("mock status {code}"), "code": code}});
                return write_response(&mut stream, code, &hdrs, &body.to_string()).await;
            }
            Reply::Body(code, body) => {
                return write_response(&mut stream, code, &[], &body).await;
            }
            Reply::BodyWith(code, headers, body) => {
                let hdrs: Vec<(&str, String)> = headers
                    .iter()
                    .map(|(k, v)| (k.as_str(), v.clone()))
                    .collect();
                return write_response(&mut stream, code, &hdrs, &body).await;
            }
            Reply::Json(content, usage) => {
                return complete(&mut stream, &s, content, "stop", usage).await;
            }
            Reply::Text(content) => {
                let usage = length_usage(&req, &content);
                return complete(&mut stream, &s, content, "stop", usage).await;
            }
            Reply::Truncated(content) => {
                let usage = length_usage(&req, &content);
                return complete(&mut stream, &s, content, "length", usage).await;
            }
            Reply::Malformed => {
                let content = "{\"reason\": \"I will plan\", \"robot_id_task_pairs\": [{\"robot_id\": \"0\", \"action_chain\": [\"[gocheck".to_string();
                let usage = length_usage(&req, &content);
                return complete(&mut stream, &s, content, "stop", usage).await;
            }
        }
    }
}

/// Deterministic usage for replies without an explicit one: ~4 bytes a token.
fn length_usage(req: &MockRequest, content: &str) -> Usage {
    Usage {
        prompt_tokens: (req.body.len() as u64).div_ceil(4),
        completion_tokens: (content.len() as u64).div_ceil(4),
        cached_prompt_tokens: 0,
        estimated: false,
    }
}

async fn smart_reply(req: &MockRequest, tap: &RequestTap, reasoner: &dyn Reasoner) -> Reply {
    let Some(rr) = req.request_id().and_then(|id| tap.get(id)) else {
        return Reply::Body(
            400,
            "{\"error\":\"mock smart mode: unknown request id (use LlmReasoner::with_tap)\"}"
                .into(),
        );
    };
    let stage = rr.kind.stage();
    match reasoner.call(rr).await {
        Ok(ans) => {
            let content = answer_json(stage, &ans.proposals, &ans.reason).to_string();
            let mut usage = length_usage(req, &content);
            if ans.usage.prompt_tokens > 0 {
                usage.prompt_tokens = ans.usage.prompt_tokens;
                usage.completion_tokens = ans.usage.completion_tokens;
            }
            Reply::Json(content, usage)
        }
        Err(e) => Reply::Body(500, json!({"error": e.to_string()}).to_string()),
    }
}

async fn complete(
    stream: &mut TcpStream,
    s: &Shared,
    content: String,
    finish: &str,
    usage: Usage,
) -> io::Result<()> {
    let body = json!({
        "id": "chatcmpl-mock",
        "object": "chat.completion",
        "model": "mock",
        "choices": [{
            "index": 0,
            "message": {"role": "assistant", "content": content},
            "finish_reason": finish,
        }],
        "usage": {
            "prompt_tokens": usage.prompt_tokens,
            "completion_tokens": usage.completion_tokens,
            "total_tokens": usage.prompt_tokens + usage.completion_tokens,
            "prompt_tokens_details": {"cached_tokens": usage.cached_prompt_tokens},
        },
    });
    write_response(stream, 200, &[], &body.to_string()).await?;
    lock(&s.usage).add(&usage);
    *lock(&s.answered) += 1;
    Ok(())
}

async fn write_response(
    stream: &mut TcpStream,
    code: u16,
    headers: &[(&str, String)],
    body: &str,
) -> io::Result<()> {
    let reason = match code {
        200 => "OK",
        400 => "Bad Request",
        401 => "Unauthorized",
        404 => "Not Found",
        429 => "Too Many Requests",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        _ => "Status",
    };
    let mut head = format!(
        "HTTP/1.1 {code} {reason}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n",
        body.len()
    );
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    stream.write_all(head.as_bytes()).await?;
    stream.write_all(body.as_bytes()).await?;
    stream.flush().await?;
    stream.shutdown().await
}
