//! A headless chromium driven over the DevTools protocol on a pipe (`--remote-debugging-pipe`:
//! JSON messages ended by a NUL byte, read on fd 3 and written on fd 4), no Node and no
//! websocket: open a page, collect its console errors, evaluate an expression, take a screenshot.

use serde::de::DeserializeOwned;
use serde::Deserialize;
use serde_json::{json, Value};
use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::os::fd::{FromRawFd, RawFd};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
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

/// A running headless chromium with a fresh profile.
pub struct Browser {
    child: Child,
    to_browser: File,
    from_browser: BufReader<File>,
    next_id: u64,
    /// Console errors, exceptions and error log entries seen so far.
    pub errors: Vec<String>,
    _profile: tempfile::TempDir,
}

/// A pipe whose both ends close on exec: (read end, write end).
fn pipe() -> (RawFd, RawFd) {
    let mut fds = [0; 2];
    // SAFETY: pipe2 writes two descriptors into the array.
    let rc = unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) };
    assert_eq!(rc, 0, "pipe2: {}", std::io::Error::last_os_error());
    (fds[0], fds[1])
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
            .stderr(Stdio::null());
        // SAFETY: only async-signal-safe calls (fcntl, dup2) between fork and exec. The ends are
        // first copied above fd 10 so that dup2 onto 3 and 4 never meets one of them.
        unsafe {
            command.pre_exec(move || {
                let high_in = libc::fcntl(to_read, libc::F_DUPFD, 10);
                let high_out = libc::fcntl(from_write, libc::F_DUPFD, 10);
                if high_in < 0
                    || high_out < 0
                    || libc::dup2(high_in, 3) < 0
                    || libc::dup2(high_out, 4) < 0
                {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = command
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", path.display()))?;
        // SAFETY: the parent owns these ends from here on; the child's copies are closed here.
        let (to_browser, from_browser) = unsafe {
            libc::close(to_read);
            libc::close(from_write);
            (File::from_raw_fd(to_write), File::from_raw_fd(from_read))
        };
        Ok(Self {
            child,
            to_browser,
            from_browser: BufReader::new(from_browser),
            next_id: 0,
            errors: Vec::new(),
            _profile: profile,
        })
    }

    /// Starts [`CHROMIUM`]; panics (naming the install script) when it is missing.
    pub fn launch() -> Self {
        Self::launch_at(Path::new(CHROMIUM)).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Reads the next message.
    fn read(&mut self) -> Message {
        let mut bytes = Vec::new();
        let n = self
            .from_browser
            .read_until(0, &mut bytes)
            .expect("the browser's pipe reads");
        assert!(
            n > 0,
            "the browser closed its pipe; errors so far {:?}",
            self.errors
        );
        bytes.pop();
        serde_json::from_slice(&bytes).unwrap_or_else(|e| {
            panic!(
                "a protocol message: {e}: {}",
                String::from_utf8_lossy(&bytes)
            )
        })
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

    /// Reads until `done` accepts an event (noting errors on the way).
    fn wait_event(&mut self, done: &str) {
        let start = Instant::now();
        loop {
            assert!(start.elapsed() < TIMEOUT, "no {done} within {TIMEOUT:?}");
            let m = self.read();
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
        let start = Instant::now();
        loop {
            assert!(
                start.elapsed() < TIMEOUT,
                "no reply to {method} within {TIMEOUT:?}"
            );
            let m = self.read();
            if let Some(event) = m.method {
                self.note(&event, m.params);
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
        let _: Value = self.call(Some(&s), "Page.navigate", json!({ "url": url }));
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
        let _ = self.child.kill();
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
