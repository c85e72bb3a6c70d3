//! The web console's server (`vader --web-listen ADDR`): the built client (`app/web`, built by
//! `./setup` into `.deps/web`) over HTTP, and on `/ws` a WebSocket per browser that streams the
//! session's updates as the desktop console gets them and takes the operator's commands.
//!
//! Two tokens, each compared in constant time: the viewing one shows everything and commands
//! nothing; the commanding one may take control, which one browser holds at a time (the others
//! see who). Every browser's command is logged, and so recorded, with the browser's name and
//! address. A lost link from the browser in control pauses a harvest in motion. The browser's
//! e-stop is a convenience: the robot's hardware e-stop is the one that counts.
//!
//! Serving takes only the CPU time the pipeline leaves: the pipeline's threads hand each update
//! to a queue ([`WebServer::tap`]); encoding (JPEG frames) and sending run on one worker at the
//! lowest priority (nice 19), as the Foxglove server's do.

mod connection;
mod http;
mod hub;
mod review;

pub use connection::MAX_SOCKET_MESSAGE;
pub use http::{ClientFiles, MissingClient};
pub use hub::{
    ANSWER_TIMEOUT, BrowserId, CatchUp, Hub, JoinRefusal, MAX_BROWSERS, Presence, QUEUE, Serving,
    Waker,
};
pub use review::Recorded;

use std::net::SocketAddr;
use std::sync::{Arc, Mutex, Weak};
use std::time::Duration;

use subtle::ConstantTimeEq;
use tokio::net::TcpListener;
use tokio::sync::{mpsc, watch};
use vader_core::harvest::Command;
use vader_ui::action::{Action, Jog};
use vader_ui::flow::{Level, Update};
use vader_ui::model::ConsoleModel;
use vader_ui::remote::{Rights, Welcome};

use crate::console::session::{Session, SessionError};
use connection::{Shared, lock};

/// The port `--web-listen` takes when given none.
pub const DEFAULT_PORT: u16 = 8080;

/// How often commands awaiting the harvester's answer are checked for their timeout.
const EXPIRE_PERIOD: Duration = Duration::from_millis(250);

/// What the pipeline's side hands the server's worker, in order.
enum Fed {
    /// An update of the session.
    Update(Update),
    /// A new session begins: browsers start again from this model.
    Begin(Box<ConsoleModel>),
}

/// What the server needs of a running session to command it.
pub trait Commander: Send + Sync {
    /// Sends `command` to the harvester (which answers with an `Event::Command`).
    fn command(&self, command: Command);
    /// Starts the harvest.
    fn start(&self) -> Result<(), SessionError>;
    /// Jogs an arm held in teleop.
    fn jog(&self, jog: Jog);
    /// Says `text` in the session's log (and so its recording).
    fn note(&self, level: Level, text: String);
}

/// The web console commands a session as the desktop's buttons do.
impl Commander for Session {
    fn command(&self, command: Command) {
        Session::command(self, command);
    }

    fn start(&self) -> Result<(), SessionError> {
        Session::start(self)
    }

    fn jog(&self, jog: Jog) {
        Session::jog(self, jog);
    }

    fn note(&self, level: Level, text: String) {
        Session::note(self, level, text);
    }
}

/// The two tokens.
#[derive(Debug, Clone)]
pub struct Tokens {
    /// Shows everything, commands nothing.
    pub view: String,
    /// May take control and command.
    pub command: String,
}

impl Tokens {
    /// The rights `presented` gives, compared in constant time (a wrong token gets nothing).
    pub fn rights(&self, presented: &str) -> Option<Rights> {
        let matches = |token: &str| bool::from(token.as_bytes().ct_eq(presented.as_bytes()));
        // Both compared, whichever matches: the time taken says nothing of which.
        let (command, view) = (matches(&self.command), matches(&self.view));
        match (command, view) {
            (true, _) => Some(Rights::Command),
            (false, true) => Some(Rights::View),
            (false, false) => None,
        }
    }
}

/// Why the web server did not start.
#[derive(Debug, thiserror::Error)]
pub enum WebError {
    /// The client's files are missing.
    #[error(transparent)]
    Client(#[from] MissingClient),
    /// The tokens are too short, or the same.
    #[error("{0}")]
    Tokens(&'static str),
    /// The server's thread did not start.
    #[error("cannot start the web server's thread: {0}")]
    Runtime(#[source] std::io::Error),
    /// The address could not be bound.
    #[error("cannot serve the web console on {addr}: {source}")]
    Bind {
        /// The address given.
        addr: SocketAddr,
        /// The system's reason.
        #[source]
        source: std::io::Error,
    },
}

/// What the server serves.
pub struct WebConfig {
    /// Where to listen.
    pub listen: SocketAddr,
    /// The tokens.
    pub tokens: Tokens,
    /// The built client.
    pub files: ClientFiles,
    /// The welcome (each browser's name and rights are filled in).
    pub welcome: Welcome,
    /// A live session (from its first model) or a recording.
    pub serving: Serving,
}

/// The shortest token taken, characters.
pub const MIN_TOKEN: usize = 8;

/// A running web server; dropping it closes every browser's link and stops listening.
pub struct WebServer {
    addr: SocketAddr,
    /// Whether it serves a recording (which takes no commands).
    review: bool,
    hub: Arc<Mutex<Hub>>,
    tokens: Tokens,
    download: usize,
    updates: mpsc::UnboundedSender<Fed>,
    shutdown: watch::Sender<bool>,
    runtime: Option<tokio::runtime::Runtime>,
}

impl WebServer {
    /// Serves `config` (port 0: any free port; see [`WebServer::announcement`]).
    pub fn start(config: WebConfig) -> Result<Arc<WebServer>, WebError> {
        let tokens = config.tokens;
        if tokens.view.len() < MIN_TOKEN || tokens.command.len() < MIN_TOKEN {
            return Err(WebError::Tokens("web tokens must be at least 8 characters"));
        }
        if tokens.view == tokens.command {
            return Err(WebError::Tokens(
                "the viewing and commanding tokens must differ",
            ));
        }
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("web console")
            .on_thread_start(crate::live::yield_to_the_pipeline)
            .enable_all()
            .build()
            .map_err(WebError::Runtime)?;
        let listen = config.listen;
        let bind = |source| WebError::Bind {
            addr: listen,
            source,
        };
        let listener = std::net::TcpListener::bind(listen).map_err(bind)?;
        listener.set_nonblocking(true).map_err(bind)?;
        let addr = listener.local_addr().map_err(bind)?;
        let listener = {
            let _inside = runtime.enter();
            TcpListener::from_std(listener).map_err(bind)?
        };
        let review = matches!(config.serving, Serving::Review(_));
        let hub = Arc::new(Mutex::new(Hub::new(config.welcome, config.serving)));
        let download = config.files.download_size();
        let shared = Arc::new(Shared {
            hub: hub.clone(),
            files: config.files,
            tokens: tokens.clone(),
        });
        let (updates, received) = mpsc::unbounded_channel();
        let (shutdown, stopping) = watch::channel(false);
        runtime.spawn(accept(listener, shared, stopping.clone()));
        runtime.spawn(fan_out(hub.clone(), received, stopping));
        Ok(Arc::new(WebServer {
            addr,
            review,
            hub,
            tokens,
            download,
            updates,
            shutdown,
            runtime: Some(runtime),
        }))
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The bytes a browser downloads to open the console.
    pub fn download_size(&self) -> usize {
        self.download
    }

    /// The lines a command prints when it starts serving: the two addresses to open.
    pub fn announcement(&self) -> String {
        if self.review {
            // A recording takes no commands: the viewing address is the one to hand out.
            return format!(
                "serving the recorded session on http://{addr}/?token={view}",
                addr = self.addr,
                view = self.tokens.view
            );
        }
        format!(
            "serving the web console on http://{addr}/?token={view} (view only) and \
             http://{addr}/?token={command} (may command)",
            addr = self.addr,
            view = self.tokens.view,
            command = self.tokens.command
        )
    }

    /// Hands `update` to the server (cheap: it is queued; the server's worker does the rest).
    pub fn publish(&self, update: Update) {
        // Fails only once the server is stopping.
        let _ = self.updates.send(Fed::Update(update));
    }

    /// A new session begins (the next row): every browser starts again from `fresh`, after the
    /// old session's updates already queued and before the new one's.
    pub fn begin(&self, fresh: ConsoleModel) {
        let _ = self.updates.send(Fed::Begin(Box::new(fresh)));
    }

    /// Commands go to `commander` from now on.
    pub fn attach(&self, commander: Weak<dyn Commander>) {
        lock(&self.hub).attach(commander);
    }

    /// Browsers connected now.
    pub fn browsers(&self) -> usize {
        lock(&self.hub).browsers()
    }

    /// Who is connected and who commands.
    pub fn presence(&self) -> Presence {
        lock(&self.hub).presence()
    }

    /// `wake` is called when a browser asks the robot's console itself for something (see
    /// [`WebServer::take_requests`]).
    pub fn on_request(&self, wake: Waker) {
        lock(&self.hub).on_request(wake);
    }

    /// What browsers holding control asked of the robot's console itself (the next row: the
    /// console owns the session), since the last call.
    pub fn take_requests(&self) -> Vec<Action> {
        lock(&self.hub).take_requests()
    }
}

impl Drop for WebServer {
    /// Tells every browser the console closed; their tasks finish in the background.
    fn drop(&mut self) {
        let _ = self.shutdown.send(true);
        if let Some(runtime) = self.runtime.take() {
            runtime.shutdown_timeout(Duration::from_millis(500));
        }
    }
}

async fn accept(listener: TcpListener, shared: Arc<Shared>, stopping: watch::Receiver<bool>) {
    let mut stop = stopping.clone();
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, peer)) => {
                    tokio::spawn(connection::serve(stream, peer, shared.clone(), stopping.clone()));
                }
                Err(e) => tracing::warn!("web: cannot accept a connection: {e}"),
            },
            _ = stop.changed() => return,
        }
    }
}

async fn fan_out(
    hub: Arc<Mutex<Hub>>,
    mut updates: mpsc::UnboundedReceiver<Fed>,
    mut stopping: watch::Receiver<bool>,
) {
    let mut expire = tokio::time::interval(EXPIRE_PERIOD);
    loop {
        tokio::select! {
            update = updates.recv() => match update {
                Some(Fed::Update(update)) => lock(&hub).publish(update),
                Some(Fed::Begin(fresh)) => lock(&hub).begin(*fresh),
                None => return,
            },
            _ = expire.tick() => lock(&hub).expire(std::time::Instant::now()),
            _ = stopping.changed() => return,
        }
    }
}
