//! Headless Chromium (Debian's, installed by `./setup`) driven over the DevTools protocol: open
//! a page, read what the web console says it shows, click where a button was drawn, take a
//! screenshot. The protocol is JSON over a WebSocket, spoken here with tungstenite.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use base64::Engine;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::stream::MaybeTlsStream;
use tokio_tungstenite::tungstenite::{self, Message, WebSocket};

/// The page's size, CSS pixels (one per point: the device scale factor is 1).
pub const VIEWPORT: [u32; 2] = [1400, 900];

/// A running headless Chromium; killed when dropped.
pub struct Chromium {
    child: Child,
    port: u16,
    profile: PathBuf,
}

impl Chromium {
    /// Starts Chromium with WebGL on SwiftShader (no GPU here; WebGPU finds no adapter and the
    /// console falls back to WebGL2, as on a browser without WebGPU).
    pub fn launch() -> Chromium {
        // A profile of its own: a second Chromium on the same profile hands its page to the
        // first and exits (tests run in parallel).
        static LAUNCHED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = LAUNCHED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let profile =
            std::env::temp_dir().join(format!("vader-chromium-{}-{n}", std::process::id()));
        let mut child = Command::new("chromium")
            .args([
                "--headless=new",
                "--no-sandbox",
                "--no-first-run",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--remote-debugging-port=0",
                &format!("--window-size={},{}", VIEWPORT[0], VIEWPORT[1]),
                &format!("--user-data-dir={}", profile.display()),
                "about:blank",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("Chromium starts (./setup installs Debian's chromium)");
        let stderr = child.stderr.take().expect("piped");
        let mut lines = BufReader::new(stderr).lines();
        let port = loop {
            let line = lines
                .next()
                .expect("Chromium says where DevTools listen")
                .expect("Chromium's output reads");
            if let Some(rest) = line.split("DevTools listening on ws://127.0.0.1:").nth(1) {
                break rest
                    .split('/')
                    .next()
                    .and_then(|p| p.parse().ok())
                    .expect("a port");
            }
        };
        // Chromium keeps writing to stderr: drain it so it never blocks on a full pipe.
        std::thread::spawn(move || for _ in lines {});
        Chromium {
            child,
            port,
            profile,
        }
    }

    /// Opens a DevTools session on the browser's page, sized to [`VIEWPORT`].
    pub fn page(&self) -> Page {
        let list = http_get(self.port, "/json/list");
        let pages: Vec<Value> = serde_json::from_str(&list).expect("DevTools lists its pages");
        let url = pages
            .iter()
            .find(|p| p["type"] == "page")
            .and_then(|p| p["webSocketDebuggerUrl"].as_str())
            .expect("a page to drive")
            .to_string();
        let (socket, _) = tungstenite::connect(url.as_str()).expect("DevTools' socket opens");
        let mut page = Page { socket, next_id: 0 };
        page.call(
            "Emulation.setDeviceMetricsOverride",
            json!({"width": VIEWPORT[0], "height": VIEWPORT[1], "deviceScaleFactor": 1, "mobile": false}),
        );
        page
    }
}

impl Drop for Chromium {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.profile);
    }
}

/// `path` from DevTools' HTTP endpoint. It keeps the connection open after answering (and
/// answers HTTP/1.0 with nothing), so the body is read by its length.
fn http_get(port: u16, path: &str) -> String {
    let mut stream = TcpStream::connect(("127.0.0.1", port)).expect("DevTools' HTTP answers");
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    // DevTools names its sockets after the Host it was asked for.
    write!(
        stream,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n"
    )
    .unwrap();
    let mut reader = BufReader::new(stream);
    let mut length = 0;
    loop {
        let mut line = String::new();
        reader.read_line(&mut line).expect("DevTools' headers");
        let line = line.trim_end();
        if line.is_empty() {
            break;
        }
        if let Some((name, value)) = line.split_once(':')
            && name.eq_ignore_ascii_case("content-length")
        {
            length = value.trim().parse().expect("a length");
        }
    }
    let mut body = vec![0; length];
    reader.read_exact(&mut body).expect("DevTools' body");
    String::from_utf8(body).expect("JSON is text")
}

/// One page under DevTools.
pub struct Page {
    socket: WebSocket<MaybeTlsStream<TcpStream>>,
    next_id: u64,
}

impl Page {
    /// Calls `method` and returns its result (events in between are skipped).
    pub fn call(&mut self, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let request = json!({"id": id, "method": method, "params": params});
        self.socket
            .send(Message::text(request.to_string()))
            .expect("DevTools takes the call");
        loop {
            let Message::Text(text) = self.socket.read().expect("DevTools answers") else {
                continue;
            };
            let answer: Value = serde_json::from_str(text.as_str()).expect("DevTools speaks JSON");
            if answer["id"] == id {
                assert!(answer.get("error").is_none(), "{method}: {answer}");
                return answer["result"].clone();
            }
        }
    }

    /// Goes to `url`.
    pub fn open(&mut self, url: &str) {
        self.call("Page.navigate", json!({ "url": url }));
    }

    /// The value of the JavaScript `expression` in the page.
    pub fn eval(&mut self, expression: &str) -> Value {
        let result = self.call(
            "Runtime.evaluate",
            json!({"expression": expression, "returnByValue": true}),
        );
        result["result"]["value"].clone()
    }

    /// What the web console says it shows (`window.vaderShown()`), once it says anything.
    pub fn shown(&mut self) -> Option<Value> {
        let value = self.eval("window.vaderShown ? JSON.stringify(window.vaderShown()) : null");
        let text = value.as_str()?;
        serde_json::from_str::<Value>(text)
            .ok()
            .filter(|v| !v.is_null())
    }

    /// Waits until what the console shows satisfies `done` (at most `seconds`); returns it.
    pub fn wait(&mut self, what: &str, seconds: f64, done: impl Fn(&Value) -> bool) -> Value {
        let mut last: Option<Value> = None;
        let found = vader_testkit::wait::within(Duration::from_secs_f64(seconds), || {
            if let Some(shown) = self.shown() {
                let finished = done(&shown);
                last = Some(shown);
                return finished;
            }
            false
        });
        let shows = last.as_ref().map_or("nothing".into(), Value::to_string);
        assert!(
            found,
            "waited {seconds} s for {what}; the page shows {shows}"
        );
        last.expect("found")
    }

    /// The centre of the button labelled `label` in `shown`, if drawn and enabled.
    pub fn button(shown: &Value, label: &str) -> Option<(f64, f64)> {
        shown["buttons"].as_array()?.iter().find_map(|b| {
            let r = b["rect"].as_array()?;
            let at = |i: usize| r[i].as_f64();
            (b["label"] == label && b["enabled"] == true)
                .then(|| Some(((at(0)? + at(2)?) / 2.0, (at(1)? + at(3)?) / 2.0)))
                .flatten()
        })
    }

    /// Clicks the button labelled `label` once it is drawn and enabled (at most `seconds`).
    pub fn click(&mut self, label: &str, seconds: f64) {
        let shown = self.wait(&format!("{label} to be clickable"), seconds, |s| {
            Page::button(s, label).is_some()
        });
        let (x, y) = Page::button(&shown, label).expect("found just now");
        let mut frames = shown["frames"].as_u64();
        for kind in ["mouseMoved", "mousePressed", "mouseReleased"] {
            self.call(
                "Input.dispatchMouseEvent",
                json!({"type": kind, "x": x, "y": y, "button": "left", "clickCount": 1}),
            );
            // A frame drawn between each, as a hand gives the console.
            let drawn = self.wait(&format!("a frame after {kind}"), 10.0, |s| {
                s["frames"].as_u64() > frames
            });
            frames = drawn["frames"].as_u64();
        }
    }

    /// The page as it looks now.
    pub fn screenshot(&mut self) -> image::RgbImage {
        let result = self.call("Page.captureScreenshot", json!({"format": "png"}));
        let png = base64::engine::general_purpose::STANDARD
            .decode(result["data"].as_str().expect("a screenshot"))
            .expect("base64");
        image::load_from_memory(&png).expect("a PNG").into_rgb8()
    }
}
