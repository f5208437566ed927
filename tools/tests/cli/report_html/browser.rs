//! A headless chromium driven over the DevTools protocol on a pipe (`--remote-debugging-pipe`:
//! JSON messages ended by a NUL byte, read on fd 3 and written on fd 4), no Node and no
//! websocket: open a page, collect its console errors, evaluate an expression, take a screenshot.

use serde::de::DeserializeOwned;
use serde::Deserialize;
use serde_json::{json, Value};
use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::os::fd::{AsRawFd, OwnedFd};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

/// Where Debian's chromium is.
pub const CHROMIUM: &str = "/usr/bin/chromium";

/// What installs it.
pub const INSTALL_SCRIPT: &str = "tools/scripts/install-test-deps.sh";

/// How long one protocol call or the page load may take.
const TIMEOUT: Duration = Duration::from_secs(60);

/// One message from the browser: a reply (`id`) or an event (`method`).
#[derive(Debug, Deserialize)]
struct Message {
    id: Option<u64>,
    method: Option<String>,
    #[serde(default)]
    params: Value,
    result: Option<Value>,
    error: Option<Value>,
}

/// `Runtime.exceptionThrown`.
#[derive(Debug, Deserialize)]
#[serde(rename_all = "camelCase")]
struct ExceptionThrown {
    exception_details: ExceptionDetails,
}

#[derive(Debug, Deserialize)]
struct ExceptionDetails {
    text: String,
    #[serde(default)]
    exception: Option<ThrownObject>,
}

#[derive(Debug, Deserialize)]
struct ThrownObject {
    #[serde(default)]
    description: Option<String>,
}

/// `Runtime.consoleAPICalled`.
#[derive(Debug, Deserialize)]
struct ConsoleApiCalled {
    #[serde(rename = "type")]
    kind: String,
    #[serde(default)]
    args: Vec<Value>,
}

/// `Log.entryAdded`.
#[derive(Debug, Deserialize)]
struct LogEntryAdded {
    entry: LogEntry,
}

#[derive(Debug, Deserialize)]
struct LogEntry {
    level: String,
    text: String,
    #[serde(default)]
    url: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "camelCase")]
struct CreatedTarget {
    target_id: String,
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "camelCase")]
struct Attached {
    session_id: String,
}

#[derive(Debug, Deserialize)]
struct Evaluated {
    result: RemoteValue,
}

#[derive(Debug, Deserialize)]
struct RemoteValue {
    value: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "camelCase")]
struct LayoutMetrics {
    css_content_size: Size,
}

#[derive(Debug, Deserialize)]
struct Size {
    width: f64,
    height: f64,
}

#[derive(Debug, Deserialize)]
struct Screenshot {
    data: String,
}

/// `Page.navigate`'s reply: `errorText` when the page could not be opened.
#[derive(Debug, Deserialize)]
#[serde(rename_all = "camelCase")]
struct Navigated {
    #[serde(default)]
    error_text: Option<String>,
}

/// A running headless chromium with a fresh profile, in a process group of its own (its zygote
/// and renderers go with it when the test ends, passed or not).
pub struct Browser {
    child: Child,
    to_browser: File,
    /// The messages of a reader thread (so that every wait has a real timeout); its last item
    /// is an error once the browser closed its pipe or sent what is not a message.
    from_browser: Receiver<Result<Message, String>>,
    next_id: u64,
    /// Events seen while waiting for a reply, for a later [`Browser::wait_event`].
    seen: Vec<String>,
    /// Console errors, exceptions and error log entries seen so far.
    pub errors: Vec<String>,
    _profile: tempfile::TempDir,
}

/// A pipe whose both ends close on exec: (read end, write end).
fn pipe() -> (OwnedFd, OwnedFd) {
    let mut fds = [0; 2];
    // SAFETY: pipe2 writes two descriptors into the array.
    let rc = unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) };
    assert_eq!(rc, 0, "pipe2: {}", std::io::Error::last_os_error());
    // SAFETY: both descriptors are new and owned by nobody else.
    unsafe {
        use std::os::fd::FromRawFd;
        (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1]))
    }
}

/// Reads NUL-ended protocol messages from `pipe` and sends them on until the pipe closes.
fn spawn_reader(pipe: File) -> Receiver<Result<Message, String>> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut reader = BufReader::new(pipe);
        loop {
            let mut bytes = Vec::new();
            let message = match reader.read_until(0, &mut bytes) {
                Ok(0) => Err("the browser closed its pipe".to_string()),
                Err(e) => Err(format!("the browser's pipe: {e}")),
                Ok(_) => {
                    bytes.pop();
                    serde_json::from_slice(&bytes).map_err(|e| {
                        format!(
                            "a protocol message: {e}: {}",
                            String::from_utf8_lossy(&bytes)
                        )
                    })
                }
            };
            let end = message.is_err();
            if tx.send(message).is_err() || end {
                return;
            }
        }
    });
    rx
}

impl Browser {
    /// Starts chromium at `path`; an error (naming the install script) when it is not there.
    pub fn launch_at(path: &Path) -> Result<Self, String> {
        if !path.is_file() {
            return Err(format!(
                "{} not found: the HTML report test needs Debian's chromium; install it with \
                 `bash {INSTALL_SCRIPT}`",
                path.display()
            ));
        }
        let profile = tempfile::tempdir().map_err(|e| e.to_string())?;
        let (to_read, to_write) = pipe();
        let (from_read, from_write) = pipe();
        let (child_in, child_out) = (to_read.as_raw_fd(), from_write.as_raw_fd());
        let mut command = Command::new(path);
        command
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--remote-debugging-pipe",
            ])
            .arg(format!("--user-data-dir={}", profile.path().display()))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0);
        // SAFETY: only async-signal-safe calls (fcntl, dup2, close) between fork and exec. The
        // ends are first copied above fd 10 so that dup2 onto 3 and 4 never meets one of them;
        // the copies are closed after (the originals close on exec).
        unsafe {
            command.pre_exec(move || {
                let high_in = libc::fcntl(child_in, libc::F_DUPFD, 10);
                let high_out = libc::fcntl(child_out, libc::F_DUPFD, 10);
                if high_in < 0
                    || high_out < 0
                    || libc::dup2(high_in, 3) < 0
                    || libc::dup2(high_out, 4) < 0
                {
                    return Err(std::io::Error::last_os_error());
                }
                libc::close(high_in);
                libc::close(high_out);
                Ok(())
            });
        }
        let child = command
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", path.display()))?;
        // The child's ends are the child's now.
        drop((to_read, from_write));
        Ok(Self {
            child,
            to_browser: File::from(to_write),
            from_browser: spawn_reader(File::from(from_read)),
            next_id: 0,
            seen: Vec::new(),
            errors: Vec::new(),
            _profile: profile,
        })
    }

    /// Starts [`CHROMIUM`]; panics (naming the install script) when it is missing.
    pub fn launch() -> Self {
        Self::launch_at(Path::new(CHROMIUM)).unwrap_or_else(|e| panic!("{e}"))
    }

    /// The next message, waiting at most until `deadline`; panics with `waiting_for` after it.
    fn read(&mut self, deadline: Instant, waiting_for: &str) -> Message {
        let left = deadline.saturating_duration_since(Instant::now());
        match self.from_browser.recv_timeout(left) {
            Ok(Ok(message)) => message,
            Ok(Err(e)) => panic!(
                "{e}, waiting for {waiting_for}; errors so far {:?}",
                self.errors
            ),
            Err(RecvTimeoutError::Timeout) => panic!("no {waiting_for} within {TIMEOUT:?}"),
            Err(RecvTimeoutError::Disconnected) => {
                panic!("the browser's reader stopped, waiting for {waiting_for}")
            }
        }
    }

    /// Records an event's error, if it is one.
    fn note(&mut self, method: &str, params: Value) {
        let text = match method {
            "Runtime.exceptionThrown" => serde_json::from_value::<ExceptionThrown>(params)
                .map(|e| {
                    let d = e.exception_details;
                    let what = d.exception.and_then(|x| x.description).unwrap_or_default();
                    format!("exception: {} {what}", d.text)
                })
                .ok(),
            "Runtime.consoleAPICalled" => serde_json::from_value::<ConsoleApiCalled>(params)
                .ok()
                .filter(|c| c.kind == "error")
                .map(|c| format!("console.error: {:?}", c.args)),
            "Log.entryAdded" => serde_json::from_value::<LogEntryAdded>(params)
                .ok()
                .filter(|l| l.entry.level == "error")
                .map(|l| format!("log: {} ({:?})", l.entry.text, l.entry.url)),
            _ => None,
        };
        self.errors.extend(text);
    }

    /// Waits for the event `done` (noting errors on the way); one seen during an earlier call
    /// counts.
    fn wait_event(&mut self, done: &str) {
        if let Some(at) = self.seen.iter().position(|m| m == done) {
            self.seen.remove(at);
            return;
        }
        let deadline = Instant::now() + TIMEOUT;
        loop {
            let m = self.read(deadline, done);
            if let Some(method) = m.method {
                let hit = method == done;
                self.note(&method, m.params);
                if hit {
                    return;
                }
            }
        }
    }

    /// Calls `method` (in `session`, if any) and returns its result as a `T`.
    fn call<T: DeserializeOwned>(
        &mut self,
        session: Option<&str>,
        method: &str,
        params: Value,
    ) -> T {
        self.next_id += 1;
        let id = self.next_id;
        let mut message = json!({ "id": id, "method": method, "params": params });
        if let Some(s) = session {
            message["sessionId"] = json!(s);
        }
        let mut bytes = serde_json::to_vec(&message).expect("JSON");
        bytes.push(0);
        self.to_browser
            .write_all(&bytes)
            .expect("the browser's pipe writes");
        let deadline = Instant::now() + TIMEOUT;
        let waiting_for = format!("reply to {method}");
        loop {
            let m = self.read(deadline, &waiting_for);
            if let Some(event) = m.method {
                self.note(&event, m.params);
                self.seen.push(event);
                continue;
            }
            if m.id != Some(id) {
                continue;
            }
            if let Some(e) = m.error {
                panic!("{method} failed: {e}");
            }
            let result = m.result.unwrap_or(Value::Null);
            return serde_json::from_value(result.clone())
                .unwrap_or_else(|e| panic!("{method}: unexpected reply {result}: {e}"));
        }
    }

    /// Opens `page` in a new tab and waits for its load event; returns the tab's session.
    pub fn open(&mut self, page: &Path) -> String {
        let target: CreatedTarget =
            self.call(None, "Target.createTarget", json!({ "url": "about:blank" }));
        let attached: Attached = self.call(
            None,
            "Target.attachToTarget",
            json!({ "targetId": target.target_id, "flatten": true }),
        );
        let s = attached.session_id;
        for domain in ["Runtime.enable", "Log.enable", "Page.enable"] {
            let _: Value = self.call(Some(&s), domain, json!({}));
        }
        let _: Value = self.call(
            Some(&s),
            "Emulation.setDeviceMetricsOverride",
            json!({ "width": 1280, "height": 900, "deviceScaleFactor": 1, "mobile": false }),
        );
        let url = format!("file://{}", page.display());
        self.seen.clear();
        let navigated: Navigated = self.call(Some(&s), "Page.navigate", json!({ "url": url }));
        if let Some(e) = navigated.error_text {
            panic!("cannot open {url}: {e}");
        }
        self.wait_event("Page.loadEventFired");
        s
    }

    /// Evaluates `expression` (which must give a JSON string) in the page and parses it.
    pub fn evaluate<T: DeserializeOwned>(&mut self, session: &str, expression: &str) -> T {
        let evaluated: Evaluated = self.call(
            Some(session),
            "Runtime.evaluate",
            json!({ "expression": expression, "returnByValue": true }),
        );
        let text = evaluated
            .result
            .value
            .expect("the expression gives a string");
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"))
    }

    /// A PNG of the whole page (at most `max_height` pixels high).
    pub fn screenshot(&mut self, session: &str, max_height: f64) -> Vec<u8> {
        let metrics: LayoutMetrics = self.call(Some(session), "Page.getLayoutMetrics", json!({}));
        let size = metrics.css_content_size;
        let clip = json!({
            "x": 0, "y": 0, "width": size.width, "height": size.height.min(max_height), "scale": 1
        });
        let shot: Screenshot = self.call(
            Some(session),
            "Page.captureScreenshot",
            json!({ "format": "png", "clip": clip, "captureBeyondViewport": true }),
        );
        decode_base64(&shot.data)
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        // The whole group: chromium, its zygote, renderers and GPU process.
        // SAFETY: a plain signal to the group this child leads (`process_group(0)`).
        unsafe { libc::kill(-(self.child.id() as libc::pid_t), libc::SIGKILL) };
        let _ = self.child.wait();
    }
}

/// Standard base64 (with padding) to bytes.
fn decode_base64(text: &str) -> Vec<u8> {
    let value = |c: u8| -> u32 {
        match c {
            b'A'..=b'Z' => u32::from(c - b'A'),
            b'a'..=b'z' => u32::from(c - b'a') + 26,
            b'0'..=b'9' => u32::from(c - b'0') + 52,
            b'+' => 62,
            b'/' => 63,
            _ => panic!("not base64: {c}"),
        }
    };
    let mut out = Vec::with_capacity(text.len() * 3 / 4);
    for chunk in text.as_bytes().chunks(4) {
        let data: Vec<u8> = chunk.iter().copied().filter(|&c| c != b'=').collect();
        let bits = data
            .iter()
            .enumerate()
            .fold(0u32, |acc, (i, &c)| acc | value(c) << (18 - 6 * i));
        let bytes = bits.to_be_bytes();
        out.extend_from_slice(&bytes[1..data.len().max(1)]);
    }
    out
}

#[test]
fn base64_decodes() {
    assert_eq!(decode_base64("aGVsbG8="), b"hello");
    assert_eq!(decode_base64("aGk="), b"hi");
    assert_eq!(decode_base64("YWJj"), b"abc");
}
