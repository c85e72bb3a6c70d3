//! A camera served on the network as a frame stream: each connection is sent the camera's hello,
//! then a frame for each ask, captured when asked. The HIL rig serves its simulated palm cameras
//! so; a test can serve any [`RgbdCamera`].
//!
//! Plain threads and blocking sockets: a frame or two a second per camera.

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::{self, JoinHandle};
use std::time::Duration;

use vader_core::hal::RgbdCamera;

use super::protocol::{ASK, FrameHeader, Hello, StreamFrame};

/// How often blocked threads look at the stop flag.
const POLL: Duration = Duration::from_millis(20);

struct Shared {
    camera: Mutex<Box<dyn RgbdCamera>>,
    hello: Hello,
    stop: AtomicBool,
    /// Every client's link, to close when the server stops.
    connections: Mutex<Vec<TcpStream>>,
}

/// A camera being served; stops when dropped.
pub struct FrameServer {
    shared: Arc<Shared>,
    addr: SocketAddr,
    accept: Option<JoinHandle<()>>,
}

impl FrameServer {
    /// Serves `camera` on `listen` (port 0 picks a free one; see [`FrameServer::addr`]), its
    /// depth in units of `depth_scale` m.
    pub fn start(
        camera: Box<dyn RgbdCamera>,
        depth_scale: f64,
        listen: SocketAddr,
    ) -> io::Result<FrameServer> {
        let listener = TcpListener::bind(listen)?;
        let addr = listener.local_addr()?;
        listener.set_nonblocking(true)?;
        let hello = Hello {
            camera: camera.name().to_string(),
            intrinsics: camera.intrinsics(),
            depth_scale,
        };
        let shared = Arc::new(Shared {
            camera: Mutex::new(camera),
            hello,
            stop: AtomicBool::new(false),
            connections: Mutex::new(Vec::new()),
        });
        let accept = {
            let shared = shared.clone();
            thread::spawn(move || accept(&listener, &shared))
        };
        Ok(FrameServer {
            shared,
            addr,
            accept: Some(accept),
        })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
}

impl Drop for FrameServer {
    /// Stops listening and closes every client's link (their next ask finds it gone).
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.accept.take() {
            let _ = t.join();
        }
        let open = std::mem::take(
            &mut *self
                .shared
                .connections
                .lock()
                .unwrap_or_else(PoisonError::into_inner),
        );
        for stream in open {
            let _ = stream.shutdown(std::net::Shutdown::Both);
        }
    }
}

fn accept(listener: &TcpListener, shared: &Arc<Shared>) {
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let _ = stream.set_nonblocking(false);
                let _ = stream.set_nodelay(true);
                let _ = stream.set_read_timeout(Some(POLL));
                if let Ok(kept) = stream.try_clone() {
                    shared
                        .connections
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .push(kept);
                }
                let shared = shared.clone();
                thread::spawn(move || serve(stream, &shared));
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => thread::sleep(POLL),
            Err(_) => thread::sleep(POLL),
        }
    }
}

/// One client: the hello, then a frame per ask, until it goes, the server stops, or it sends
/// anything but an ask (it is not a frame-stream client: the link is closed).
fn serve(mut stream: TcpStream, shared: &Shared) {
    if stream.write_all(&shared.hello.encode()).is_err() {
        return;
    }
    let mut byte = [0u8; 1];
    while !shared.stop.load(Ordering::Relaxed) {
        match stream.read(&mut byte) {
            Ok(0) => return,
            Ok(_) if byte[0] == ASK => {
                let captured = shared
                    .camera
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .capture();
                // A camera that cannot capture ends the link: the client's next ask says so.
                let Ok(frame) = captured else { return };
                let k = frame.intrinsics;
                let bytes = StreamFrame {
                    header: FrameHeader {
                        stamp: frame.stamp,
                        width: k.width,
                        height: k.height,
                    },
                    colour: frame.colour,
                    depth: frame.depth,
                }
                .encode();
                if stream.write_all(&bytes).is_err() {
                    return;
                }
            }
            Ok(_) => return,
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return,
        }
    }
}
