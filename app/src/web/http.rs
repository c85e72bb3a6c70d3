//! The HTTP side of `--web-listen`: a connection's request head read without taking it off the
//! socket (a WebSocket upgrade is then handed whole to tungstenite), and the built client's
//! files answered from memory.
//!
//! Written here, not with an HTTP framework: the server answers four fixed GETs and one
//! upgrade, which `httparse` and a formatted response cover; axum or hyper would add dozens of
//! crates and a second tungstenite for it.

use std::io;
use std::path::{Path, PathBuf};
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// The longest request head read, bytes (a browser's is under 2 KB).
pub const MAX_HEAD: usize = 8 * 1024;

/// How long a connection has to send its request head.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(5);

/// How often an incomplete head is looked at again.
const PEEK_AGAIN: Duration = Duration::from_millis(5);

/// The built client's files, read once at start.
pub struct ClientFiles {
    index: Vec<u8>,
    script: Vec<u8>,
    wasm: Vec<u8>,
    /// The module gzipped (`./setup` writes it): sent to a browser that accepts gzip.
    wasm_gz: Option<Vec<u8>>,
}

/// Why the client's files cannot be served.
#[derive(Debug, thiserror::Error)]
#[error("the web console's files are not in {dir} ({file}: {source}); `./setup` builds them")]
pub struct MissingClient {
    /// Where they were looked for.
    pub dir: PathBuf,
    /// The file that failed.
    pub file: &'static str,
    /// The reading error.
    #[source]
    pub source: io::Error,
}

impl ClientFiles {
    /// The files in `dir` (the output of `./setup`'s web build).
    pub fn load(dir: &Path) -> Result<ClientFiles, MissingClient> {
        let read = |file: &'static str| {
            std::fs::read(dir.join(file)).map_err(|source| MissingClient {
                dir: dir.to_path_buf(),
                file,
                source,
            })
        };
        Ok(ClientFiles {
            index: read("index.html")?,
            script: read("vader_web.js")?,
            wasm: read("vader_web_bg.wasm")?,
            wasm_gz: read("vader_web_bg.wasm.gz").ok(),
        })
    }

    /// The bytes a browser downloads to open the console (the module compressed where the
    /// browser takes it so), for the README's figure.
    pub fn download_size(&self) -> usize {
        self.index.len() + self.script.len() + self.wasm_gz.as_ref().unwrap_or(&self.wasm).len()
    }
}

/// A request head: its method, path, query and the headers the server reads.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Head {
    /// Its length, bytes (up to and including the blank line).
    pub len: usize,
    /// `GET`, ...
    pub method: String,
    /// The path, without the query.
    pub path: String,
    /// The query, without the `?` (empty when none).
    pub query: String,
    /// Whether the browser takes gzip.
    pub gzip: bool,
}

/// Why a request was not served.
#[derive(Debug, thiserror::Error)]
pub enum HeadError {
    /// The socket failed.
    #[error("the connection failed: {0}")]
    Io(#[source] io::Error),
    /// Closed before a whole head came.
    #[error("closed before its request")]
    Closed,
    /// No whole head within [`HEAD_TIMEOUT`].
    #[error("no request within {} s", HEAD_TIMEOUT.as_secs())]
    Slow,
    /// A head longer than [`MAX_HEAD`].
    #[error("a request head over {MAX_HEAD} bytes")]
    TooLong,
    /// Not HTTP.
    #[error("not an HTTP request: {0}")]
    Malformed(String),
}

/// Reads the request head off `stream` without consuming it.
pub async fn peek_head(stream: &TcpStream) -> Result<Head, HeadError> {
    let mut buf = vec![0u8; MAX_HEAD];
    let read = async {
        loop {
            let n = stream.peek(&mut buf).await.map_err(HeadError::Io)?;
            if n == 0 {
                return Err(HeadError::Closed);
            }
            if let Some(head) = parse(&buf[..n])? {
                return Ok(head);
            }
            if n == MAX_HEAD {
                return Err(HeadError::TooLong);
            }
            tokio::time::sleep(PEEK_AGAIN).await;
        }
    };
    tokio::time::timeout(HEAD_TIMEOUT, read)
        .await
        .map_err(|_| HeadError::Slow)?
}

/// The head at the start of `bytes`, `None` while it is incomplete.
fn parse(bytes: &[u8]) -> Result<Option<Head>, HeadError> {
    let mut headers = [httparse::EMPTY_HEADER; 64];
    let mut request = httparse::Request::new(&mut headers);
    let len = match request.parse(bytes) {
        Ok(httparse::Status::Complete(len)) => len,
        Ok(httparse::Status::Partial) => return Ok(None),
        Err(e) => return Err(HeadError::Malformed(e.to_string())),
    };
    let target = request.path.unwrap_or("/");
    let (path, query) = target.split_once('?').unwrap_or((target, ""));
    let gzip = request.headers.iter().any(|h| {
        h.name.eq_ignore_ascii_case("accept-encoding")
            && String::from_utf8_lossy(h.value).contains("gzip")
    });
    Ok(Some(Head {
        len,
        method: request.method.unwrap_or("").to_string(),
        path: path.to_string(),
        query: query.to_string(),
        gzip,
    }))
}

/// The value of `key` in a query string (`a=1&token=x`), as sent (tokens are URL-safe).
pub fn query_value<'a>(query: &'a str, key: &str) -> Option<&'a str> {
    query
        .split('&')
        .filter_map(|pair| pair.split_once('='))
        .find(|(k, _)| *k == key)
        .map(|(_, v)| v)
}

/// Answers `head` (already peeked) from `files`, and closes.
pub async fn serve_file(mut stream: TcpStream, head: &Head, files: &ClientFiles) -> io::Result<()> {
    let mut consumed = vec![0u8; head.len];
    stream.read_exact(&mut consumed).await?;
    let (status, kind, body, gzipped): (&str, &str, &[u8], bool) =
        match (head.method.as_str(), head.path.as_str()) {
            ("GET" | "HEAD", "/" | "/index.html") => {
                ("200 OK", "text/html; charset=utf-8", &files.index, false)
            }
            ("GET" | "HEAD", "/vader_web.js") => {
                ("200 OK", "text/javascript", &files.script, false)
            }
            ("GET" | "HEAD", "/vader_web_bg.wasm") => match (&files.wasm_gz, head.gzip) {
                (Some(gz), true) => ("200 OK", "application/wasm", gz, true),
                _ => ("200 OK", "application/wasm", &files.wasm, false),
            },
            ("GET" | "HEAD", _) => ("404 Not Found", "text/plain", b"no such file\n", false),
            _ => (
                "405 Method Not Allowed",
                "text/plain",
                b"only GET is served\n",
                false,
            ),
        };
    let encoding = if gzipped {
        "Content-Encoding: gzip\r\n"
    } else {
        ""
    };
    let response = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\n{encoding}\
         Cache-Control: no-cache\r\nReferrer-Policy: no-referrer\r\nConnection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(response.as_bytes()).await?;
    if head.method != "HEAD" {
        stream.write_all(body).await?;
    }
    stream.shutdown().await
}

/// Answers a refused upgrade with `status` and `why`, and closes.
pub async fn refuse(mut stream: TcpStream, head: &Head, status: &str, why: &str) -> io::Result<()> {
    let mut consumed = vec![0u8; head.len];
    stream.read_exact(&mut consumed).await?;
    let response = format!(
        "HTTP/1.1 {status}\r\nContent-Type: text/plain\r\nContent-Length: {}\r\n\
         Connection: close\r\n\r\n{why}\n",
        why.len() + 1
    );
    stream.write_all(response.as_bytes()).await?;
    stream.shutdown().await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_head_is_read_whole_or_not_at_all() {
        let request =
            b"GET /ws?token=abc&x=1 HTTP/1.1\r\nHost: robot\r\nAccept-Encoding: gzip, br\r\n\r\n";
        assert_eq!(parse(&request[..20]).unwrap(), None);
        let head = parse(request).unwrap().unwrap();
        assert_eq!(head.len, request.len());
        assert_eq!((head.path.as_str(), head.gzip), ("/ws", true));
        assert_eq!(query_value(&head.query, "token"), Some("abc"));
        assert_eq!(query_value(&head.query, "tok"), None);
        assert!(matches!(
            parse(b"\x16\x03\x01 not http\r\n\r\n"),
            Err(HeadError::Malformed(_))
        ));
    }
}
