//! The page's glue (wasm32 only): the WebSocket to the serving `vader`, whose messages wait in
//! an inbox until the next frame (and a new one when the console says the lost link is due to
//! be tried again), and eframe's web runner drawing [`WebConsole`] on the canvas.

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;
use web_sys::{BinaryType, CloseEvent, ErrorEvent, HtmlCanvasElement, MessageEvent, WebSocket};

use crate::console::{Tick, WebConsole};
use vader_ui::remote::{ClientMessage, SOCKET_PATH};

/// What the socket delivered since the last frame.
enum Incoming {
    Bytes(Vec<u8>),
    Closed(String),
}

type Inbox = Rc<RefCell<VecDeque<Incoming>>>;

/// The open socket and the handlers it calls (kept as long as it is).
struct Socket {
    ws: WebSocket,
    inbox: Inbox,
    _on_message: Closure<dyn FnMut(MessageEvent)>,
    _on_close: Closure<dyn FnMut(CloseEvent)>,
    _on_error: Closure<dyn FnMut(ErrorEvent)>,
}

impl Socket {
    fn open(url: &str, ctx: egui::Context) -> Result<Socket, JsValue> {
        let ws = WebSocket::new(url)?;
        ws.set_binary_type(BinaryType::Arraybuffer);
        let inbox: Inbox = Rc::default();
        let deliver = move |inbox: &Inbox, ctx: &egui::Context, item| {
            inbox.borrow_mut().push_back(item);
            ctx.request_repaint();
        };
        let on_message = {
            let (inbox, ctx) = (inbox.clone(), ctx.clone());
            Closure::<dyn FnMut(MessageEvent)>::new(move |event: MessageEvent| {
                if let Ok(buffer) = event.data().dyn_into::<js_sys::ArrayBuffer>() {
                    let bytes = js_sys::Uint8Array::new(&buffer).to_vec();
                    deliver(&inbox, &ctx, Incoming::Bytes(bytes));
                }
            })
        };
        let on_close = {
            let (inbox, ctx) = (inbox.clone(), ctx.clone());
            Closure::<dyn FnMut(CloseEvent)>::new(move |event: CloseEvent| {
                let why = match event.reason() {
                    r if r.is_empty() => format!("closed (code {})", event.code()),
                    r => format!("{r} (code {})", event.code()),
                };
                deliver(&inbox, &ctx, Incoming::Closed(why));
            })
        };
        let on_error = {
            let (inbox, ctx) = (inbox.clone(), ctx);
            Closure::<dyn FnMut(ErrorEvent)>::new(move |_: ErrorEvent| {
                deliver(
                    &inbox,
                    &ctx,
                    Incoming::Closed("the connection failed".into()),
                );
            })
        };
        ws.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
        ws.set_onclose(Some(on_close.as_ref().unchecked_ref()));
        ws.set_onerror(Some(on_error.as_ref().unchecked_ref()));
        Ok(Socket {
            ws,
            inbox,
            _on_message: on_message,
            _on_close: on_close,
            _on_error: on_error,
        })
    }

    fn send(&self, message: &ClientMessage) {
        if let Ok(text) = serde_json::to_string(message) {
            // A send on a closing socket fails; its close handler says so.
            let _ = self.ws.send_with_str(&text);
        }
    }
}

impl Drop for Socket {
    /// Unhooks the handlers before they are freed (the browser would call freed closures) and
    /// closes the socket.
    fn drop(&mut self) {
        self.ws.set_onmessage(None);
        self.ws.set_onclose(None);
        self.ws.set_onerror(None);
        let _ = self.ws.close();
    }
}

struct Page {
    console: WebConsole,
    socket: Socket,
    /// The socket's address, to reconnect to.
    url: String,
}

thread_local! {
    /// What the page showed in its latest frame, as JSON (see [`shown`]).
    static SHOWN: RefCell<String> = const { RefCell::new(String::new()) };
}

/// What the page shows now, as JSON (`console::Shown`): the link, who commands, the phase and
/// where each labelled button was drawn, for a browser's automation to click.
#[wasm_bindgen]
pub fn shown() -> String {
    SHOWN.with(|s| s.borrow().clone())
}

impl eframe::App for Page {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let now = ui.input(|i| i.time);
        match self.console.tick(now) {
            Tick::Nothing => {}
            Tick::Wait(seconds) => {
                ui.ctx()
                    .request_repaint_after(std::time::Duration::from_secs_f64(seconds));
            }
            Tick::Reconnect => match Socket::open(&self.url, ui.ctx().clone()) {
                Ok(socket) => {
                    self.socket = socket;
                    self.console.reconnected();
                }
                Err(e) => self
                    .console
                    .client()
                    .closed(format!("cannot reconnect: {e:?}")),
            },
        }
        let incoming: Vec<Incoming> = self.socket.inbox.borrow_mut().drain(..).collect();
        for item in incoming {
            match item {
                Incoming::Bytes(bytes) => self.console.receive(&bytes),
                Incoming::Closed(why) => self.console.client().closed(why),
            }
        }
        for message in self.console.show(ui, frame.wgpu_render_state()) {
            self.socket.send(&message);
        }
        if let Ok(json) = serde_json::to_string(&self.console.shown()) {
            SHOWN.with(|s| *s.borrow_mut() = json);
        }
    }
}

/// Where the tab keeps its token once it is out of the address bar.
const TOKEN_KEY: &str = "vader-query";

/// The page's query (`?token=...`), taken out of the address bar, so the token is not left in
/// the history or on the screen, and kept in the tab's session storage for a reload.
fn token_query(window: &web_sys::Window) -> Result<String, JsValue> {
    let location = window.location();
    let search = location.search()?;
    let storage = window.session_storage()?;
    if search.contains("token=") {
        if let Some(storage) = &storage {
            storage.set_item(TOKEN_KEY, &search)?;
        }
        let here = location.pathname()?;
        window
            .history()?
            .replace_state_with_url(&JsValue::NULL, "", Some(&here))?;
        return Ok(search);
    }
    Ok(storage
        .and_then(|s| s.get_item(TOKEN_KEY).ok().flatten())
        .unwrap_or_default())
}

/// Starts the console on `canvas`, connecting to the page's own server with the page's token.
#[wasm_bindgen]
pub async fn start(canvas: HtmlCanvasElement) -> Result<(), JsValue> {
    let window = web_sys::window().ok_or("no window")?;
    let query = token_query(&window)?;
    let location = window.location();
    let scheme = if location.protocol()? == "https:" {
        "wss"
    } else {
        "ws"
    };
    let url = format!("{scheme}://{}{SOCKET_PATH}{query}", location.host()?);
    eframe::WebRunner::new()
        .start(
            canvas,
            eframe::WebOptions::default(),
            Box::new(move |cc| {
                let socket = Socket::open(&url, cc.egui_ctx.clone())
                    .map_err(|e| format!("cannot open {url}: {e:?}"))?;
                Ok(Box::new(Page {
                    console: WebConsole::new(),
                    socket,
                    url,
                }))
            }),
        )
        .await
}
