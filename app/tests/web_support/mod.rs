//! What the web console's tests share: a desktop console on a fast simulated session with the
//! web server attached, and a "browser": a WebSocket client over loopback that folds what it
//! receives with the web console's own client logic and says what became of what it sent.

use std::net::{SocketAddr, TcpStream};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use tokio_tungstenite::tungstenite::stream::MaybeTlsStream;
use tokio_tungstenite::tungstenite::{self, Message, WebSocket};
use vader_app::console::ConsoleApp;
use vader_app::console::app::settings_of;
use vader_app::console::review;
use vader_app::web::{ClientFiles, Recorded, Serving, Tokens, WebConfig, WebServer};
use vader_core::harvest::{Gates, HarvestOptions, Phase};
use vader_ui::action::Action;
use vader_ui::model::ConsoleModel;
use vader_ui::remote::{ClientMessage, Refusal, Rights, Served, ServerMessage, Welcome, decode};
use vader_web::client::Client;

pub mod chromium;
#[path = "../fast_session/mod.rs"]
mod fast_session;

/// How long a test waits for what is quick (a reply, a welcome), s.
const SHORT: f64 = 10.0;
/// How long a test waits for what the harvest must do first, s.
const LONG: f64 = 90.0;

/// The tokens every test serves with.
fn tokens() -> Tokens {
    Tokens {
        view: "view-token-1234".into(),
        command: "command-token-5678".into(),
    }
}

/// The welcome of a session on the shipped rig with `harvest`'s settings.
fn welcome(harvest: &HarvestOptions) -> Welcome {
    let assets = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets");
    Welcome {
        you: String::new(),
        rights: Rights::View,
        served: Served::Live,
        rig_toml: std::fs::read_to_string(format!("{assets}/rig.toml")).unwrap(),
        urdf: std::fs::read_to_string(format!("{assets}/robot/xarm7.urdf")).unwrap(),
        settings: settings_of(harvest),
        same_pepper: harvest.same_pepper,
    }
}

/// The client `./setup` built.
pub fn built_client() -> ClientFiles {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../.deps/web");
    ClientFiles::load(std::path::Path::new(dir))
        .unwrap_or_else(|e| panic!("{e} (the test command runs it first)"))
}

/// A fast session with live camera frames at 2 Hz on a row of `harvests` peppers (two at
/// least), recorded into a folder of its own and run until `harvests` harvests ended; the
/// session's file.
pub fn recorded_session(name: &str, harvests: usize) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vader-web-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut config = fast_session::config(harvests.max(2), 7, Gates::None);
    config.feed_hz = 2.0;
    config.start = true;
    config.record = Some(dir.clone());
    let mut harness = Harness::builder()
        .with_size([1400.0, 900.0])
        .wgpu()
        .build_eframe(move |cc| ConsoleApp::new(cc, config, None));
    let seconds = LONG * harvests as f64;
    fast_session::wait_for(&mut harness, "the harvests' end", seconds, |m| {
        m.cycles.len() >= harvests
    });
    // Closing the console closes the recording.
    drop(harness);
    std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("the session's recording")
}

/// A recorded session served for review on a free loopback port.
pub struct ReviewSession {
    /// The server.
    pub web: Arc<WebServer>,
    /// Its tokens.
    pub tokens: Tokens,
    /// The session as the desktop's review reads it.
    pub replay: review::Replay,
}

impl ReviewSession {
    /// Serves `file` with `files` for the client.
    pub fn start(file: &std::path::Path, files: ClientFiles) -> ReviewSession {
        let replay = review::load(file).expect("the recording loads");
        let recorded = Recorded::new(&replay).expect("the recording encodes");
        let web = WebServer::start(WebConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 0)),
            tokens: tokens(),
            files,
            welcome: welcome(&HarvestOptions::default()),
            serving: Serving::Review(Arc::new(recorded)),
        })
        .expect("the web server starts");
        ReviewSession {
            web,
            tokens: tokens(),
            replay,
        }
    }

    /// Where browsers connect.
    pub fn addr(&self) -> SocketAddr {
        self.web.addr()
    }
}

/// The web console's files as the server needs them to start; the protocol tests fetch none.
pub fn placeholder_files() -> ClientFiles {
    let dir = std::env::temp_dir().join(format!("vader-web-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for file in ["index.html", "vader_web.js", "vader_web_bg.wasm"] {
        std::fs::write(dir.join(file), file).unwrap();
    }
    ClientFiles::load(&dir).unwrap()
}

/// A desktop console on a fast session, served on a free loopback port.
pub struct WebSession {
    harness: Harness<'static, ConsoleApp>,
    /// The server.
    pub web: Arc<WebServer>,
    /// Its tokens.
    pub tokens: Tokens,
}

impl WebSession {
    /// A session stopping at `gates`, not started, served with placeholders for the client's
    /// files (the protocol's tests fetch none).
    pub fn start(gates: Gates) -> WebSession {
        WebSession::serving(gates, placeholder_files(), 0.0)
    }

    /// The same, serving the client `./setup` built, with live camera frames at 2 Hz.
    pub fn serving_the_client(gates: Gates) -> WebSession {
        WebSession::serving(gates, built_client(), 2.0)
    }

    fn serving(gates: Gates, files: ClientFiles, feed_hz: f64) -> WebSession {
        let mut config = fast_session::config(3, 7, gates);
        config.feed_hz = feed_hz;
        let rig = vader_testkit::rig();
        let tokens = tokens();
        let settings = settings_of(&config.harvest);
        let model = ConsoleModel::new(Arc::new(rig), settings, config.harvest.same_pepper);
        let web = WebServer::start(WebConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 0)),
            tokens: tokens.clone(),
            files,
            welcome: welcome(&config.harvest),
            serving: Serving::Live(Box::new(model)),
        })
        .expect("the web server starts");
        let served = web.clone();
        let harness = Harness::builder()
            .with_size([1400.0, 900.0])
            .wgpu()
            .build_eframe(move |cc| ConsoleApp::new(cc, config, Some(served)));
        WebSession {
            harness,
            web,
            tokens,
        }
    }

    /// Where browsers connect.
    pub fn addr(&self) -> SocketAddr {
        self.web.addr()
    }

    /// Whether the desktop console's model comes to show `change` within `time` (stepping it
    /// all along), for a test that asserts something did not happen.
    pub fn changes_within(
        &mut self,
        time: Duration,
        change: impl Fn(&ConsoleModel) -> bool,
    ) -> bool {
        vader_testkit::wait::within(time, || {
            self.harness.step();
            change(self.harness.state().model())
        })
    }

    /// Steps the desktop console until its model shows `done`.
    pub fn wait(&mut self, what: &str, done: impl Fn(&ConsoleModel) -> bool) {
        fast_session::wait_for(&mut self.harness, what, SHORT, done);
    }

    /// The same, for what the harvest must get to first.
    pub fn wait_long(&mut self, what: &str, done: impl Fn(&ConsoleModel) -> bool) {
        fast_session::wait_for(&mut self.harness, what, LONG, done);
    }

    /// The desktop console's model now.
    pub fn model(&mut self) -> &ConsoleModel {
        self.harness.step();
        self.harness.state().model()
    }

    /// Whether the desktop console shows a label with `text` in it.
    pub fn shows(&mut self, text: &str) -> bool {
        self.harness.step();
        self.harness.query_by_label_contains(text).is_some()
    }

    /// Every line of the desktop console's log.
    pub fn log_texts(&mut self) -> Vec<String> {
        self.harness.step();
        let log = &self.harness.state().model().log;
        log.iter().map(|e| e.text.clone()).collect()
    }
}

/// A browser's phase, once welcomed.
pub fn phase_of(browser: &Browser) -> Option<Phase> {
    browser.model().map(|m| m.phase.0)
}

/// A WebSocket client with the web console's client logic.
pub struct Browser {
    socket: WebSocket<MaybeTlsStream<TcpStream>>,
    /// What it knows of the session.
    pub client: Client,
    replies: Vec<(u64, Result<(), Refusal>)>,
    refusals: Vec<Refusal>,
    closed: bool,
    next_id: u64,
    /// Bytes of the server's messages so far.
    pub received: usize,
}

impl Browser {
    /// Connects with the query `query` (`?token=...`), or the HTTP status it was refused with.
    pub fn try_connect(addr: SocketAddr, query: &str) -> Result<Browser, u16> {
        let url = format!("ws://{addr}/ws{query}");
        match tungstenite::connect(url.as_str()) {
            Ok((socket, _)) => {
                if let MaybeTlsStream::Plain(tcp) = socket.get_ref() {
                    tcp.set_read_timeout(Some(Duration::from_millis(50)))
                        .unwrap();
                    // As browsers do for their WebSockets.
                    tcp.set_nodelay(true).unwrap();
                }
                Ok(Browser {
                    socket,
                    client: Client::new(),
                    replies: Vec::new(),
                    refusals: Vec::new(),
                    closed: false,
                    next_id: 1000,
                    received: 0,
                })
            }
            Err(tungstenite::Error::Http(response)) => Err(response.status().as_u16()),
            Err(e) => panic!("cannot reach {url}: {e}"),
        }
    }

    /// Connects with `token`.
    pub fn connect(addr: SocketAddr, token: &str) -> Browser {
        Browser::try_connect(addr, &format!("?token={token}")).expect("the token is taken")
    }

    /// Its model, once welcomed.
    pub fn model(&self) -> Option<&ConsoleModel> {
        self.client.model()
    }

    /// Reads what came, for at most a read timeout.
    fn pump(&mut self) {
        match self.socket.read() {
            Ok(Message::Binary(bytes)) => {
                self.received += bytes.len();
                let message = decode(&bytes).expect("the server's messages decode");
                match &message {
                    ServerMessage::Reply { id, outcome } => {
                        self.replies.push((*id, outcome.clone()))
                    }
                    ServerMessage::Refused(why) => self.refusals.push(why.clone()),
                    _ => {}
                }
                self.client.receive(message).expect("the client takes it");
            }
            Ok(Message::Close(_)) => self.closed = true,
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => self.closed = true,
        }
    }

    fn wait_for(&mut self, what: &str, seconds: f64, done: impl Fn(&Browser) -> bool) {
        let began = Instant::now();
        while !done(self) {
            assert!(!self.closed, "the link closed while waiting for {what}");
            assert!(
                began.elapsed().as_secs_f64() < seconds,
                "waited {seconds} s for {what}; the browser sees {:?}, last log: {:?}",
                phase_of(self),
                self.model().map(|m| m
                    .log
                    .iter()
                    .rev()
                    .take(5)
                    .map(|l| l.text.clone())
                    .collect::<Vec<_>>())
            );
            self.pump();
        }
    }

    /// Reads until `done` holds (quick things).
    pub fn wait(&mut self, what: &str, done: impl Fn(&Browser) -> bool) {
        self.wait_for(what, SHORT, done);
    }

    /// Reads until `done` holds (what the harvest must get to first).
    pub fn wait_long(&mut self, what: &str, done: impl Fn(&Browser) -> bool) {
        self.wait_for(what, LONG, done);
    }

    fn send_text(&mut self, text: String) {
        self.socket
            .send(Message::text(text))
            .expect("the link takes it");
    }

    /// Sends `message` as is (not through the client's own checks) and waits for its reply.
    pub fn ask(&mut self, message: ClientMessage) -> Result<(), Refusal> {
        let id = message.id();
        self.replies.retain(|(i, _)| *i != id);
        self.send_text(serde_json::to_string(&message).unwrap());
        self.wait(&format!("the reply to #{id}"), |b| {
            b.replies.iter().any(|(i, _)| *i == id)
        });
        let at = self.replies.iter().position(|(i, _)| *i == id).unwrap();
        self.replies.remove(at).1
    }

    /// Brings its review to its cursor and sends the asks for the pixels its panels show.
    fn review_frame(&mut self) {
        let (asks, _) = self.client.review_frame();
        for ask in asks {
            self.send_text(serde_json::to_string(&ask).unwrap());
        }
    }

    /// Brings its review to its cursor, sends its asks and reads what came.
    pub fn review_step(&mut self) {
        self.review_frame();
        self.pump();
    }

    /// Steps its review until `done` holds, checked as soon as what came is folded in;
    /// whether it had to wait for the server.
    pub fn review_until(&mut self, what: &str, done: impl Fn(&Browser) -> bool) -> bool {
        let began = Instant::now();
        let mut waited = false;
        loop {
            self.review_frame();
            if done(self) {
                return waited;
            }
            waited = true;
            assert!(!self.closed, "the link closed while waiting for {what}");
            assert!(
                began.elapsed().as_secs_f64() < SHORT,
                "waited {SHORT} s for {what}"
            );
            self.pump();
        }
    }

    /// Sends `action` and waits for its reply.
    pub fn act(&mut self, action: Action) -> Result<(), Refusal> {
        self.next_id += 1;
        self.ask(ClientMessage::Act {
            id: self.next_id,
            action,
        })
    }

    /// Sends `text` and returns the refusal it got.
    pub fn garbage(&mut self, text: &str) -> Refusal {
        let before = self.refusals.len();
        self.send_text(text.to_string());
        self.wait("a refusal", |b| b.refusals.len() > before);
        self.refusals[before].clone()
    }

    /// Sends `bytes` as a binary message and returns the refusal it got.
    pub fn binary(&mut self, bytes: &[u8]) -> Refusal {
        let before = self.refusals.len();
        self.socket
            .send(Message::binary(bytes.to_vec()))
            .expect("the link takes it");
        self.wait("a refusal", |b| b.refusals.len() > before);
        self.refusals[before].clone()
    }

    /// Sends a message of `len` bytes; whether the server closed the link within a while.
    pub fn flood(&mut self, len: usize) -> bool {
        if self.socket.send(Message::text("x".repeat(len))).is_err() {
            return true;
        }
        let began = Instant::now();
        while !self.closed && began.elapsed() < Duration::from_secs_f64(SHORT) {
            self.pump();
        }
        self.closed
    }
}
