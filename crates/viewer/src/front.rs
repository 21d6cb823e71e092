//! The live view's front door: a TCP relay on the user's address before the
//! `foxglove` crate's server, which listens on a loopback port of its own.
//! It does three things the crate (0.30.3) does not:
//!
//! - **The protocol's first name.** The server negotiates only
//!   `foxglove.sdk.v1` and `foxglove.sdk.v1.1`, and refuses a client that
//!   offers `foxglove.websocket.v1` (the same protocol under its earlier
//!   name), which `FoxgloveClient` of `@foxglove/ws-protocol` 0.8.0, the
//!   newest published, and the tools and older Foxglove and Lichtblick
//!   releases built on it, offer alone. For such a client the relay asks
//!   the server for `foxglove.sdk.v1` and answers with
//!   `foxglove.websocket.v1`; the messages are the same.
//! - **A handshake error that says what is wrong.** The crate answers any
//!   refused handshake "Missing expected sec-websocket-protocol header",
//!   also when the header was sent. The relay answers a request that is not
//!   a WebSocket upgrade, or offers no protocol it speaks, itself: HTTP 400,
//!   with what it got and what it speaks.
//! - **The closing handshake.** The crate drops the connection when a
//!   client closes, without the close frame RFC 6455 §5.5.1 asks for in
//!   reply, so the client sees 1006 (abnormal closure). The relay follows
//!   the frames both ways; when the client has sent its close frame and
//!   the server ends the connection without one, it sends the client a
//!   close frame with the client's status code (1000 if none) between two
//!   of the server's frames.

use std::net::SocketAddr;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

/// The names of the protocol the server speaks, newest first.
pub const SUBPROTOCOLS: [&str; 3] = ["foxglove.sdk.v1.1", "foxglove.sdk.v1", LEGACY];

/// `foxglove.sdk.v1` under its earlier name.
const LEGACY: &str = "foxglove.websocket.v1";

/// The largest request or response head the relay reads.
const MAX_HEAD: usize = 16 << 10;

/// Relay connections on `listener` to the server at `server`, forever (the
/// task ends with the runtime).
pub async fn serve(listener: TcpListener, server: SocketAddr) {
    loop {
        let Ok((client, peer)) = listener.accept().await else {
            continue;
        };
        tokio::spawn(async move {
            if let Err(e) = relay(client, server).await {
                tracing::debug!(%peer, "live view connection: {e}");
            }
        });
    }
}

/// What the client offered in its handshake.
#[derive(Debug, PartialEq, Eq)]
enum Offer {
    /// One the server negotiates itself.
    Native,
    /// Only the earlier name.
    Legacy,
    /// Not a WebSocket upgrade, or no protocol the server speaks: the reply.
    Refused(String),
}

/// Read an HTTP head (up to the blank line) from `s`; what follows it too.
async fn read_head(s: &mut TcpStream) -> std::io::Result<(String, Vec<u8>)> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 2048];
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let rest = buf.split_off(end + 4);
            return Ok((String::from_utf8_lossy(&buf).into_owned(), rest));
        }
        if buf.len() > MAX_HEAD {
            return Err(std::io::Error::other("HTTP head too long"));
        }
        let n = s.read(&mut chunk).await?;
        if n == 0 {
            return Err(std::io::ErrorKind::UnexpectedEof.into());
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// The values of header `name` in an HTTP head, comma-separated lists split.
fn header_values<'a>(head: &'a str, name: &str) -> Vec<&'a str> {
    head.lines()
        .skip(1)
        .filter_map(|l| l.split_once(':'))
        .filter(|(k, _)| k.trim().eq_ignore_ascii_case(name))
        .flat_map(|(_, v)| v.split(','))
        .map(str::trim)
        .filter(|v| !v.is_empty())
        .collect()
}

/// What to do with a client's handshake `head`.
fn offer(head: &str) -> Offer {
    let upgrade = header_values(head, "upgrade")
        .iter()
        .any(|v| v.eq_ignore_ascii_case("websocket"));
    if !upgrade {
        return Offer::Refused(format!(
            "This is the atitude live view, a Foxglove WebSocket server: connect a WebSocket client \
             (Foxglove: Open connection → Foxglove WebSocket) offering the subprotocol {}.",
            SUBPROTOCOLS.join(", ")
        ));
    }
    let offered = header_values(head, "sec-websocket-protocol");
    if offered.iter().any(|o| SUBPROTOCOLS[..2].contains(o)) {
        Offer::Native
    } else if offered.contains(&LEGACY) {
        Offer::Legacy
    } else {
        Offer::Refused(format!(
            "No WebSocket subprotocol this server speaks was offered (Sec-WebSocket-Protocol: {}); \
             it speaks {}.",
            if offered.is_empty() {
                "none".to_string()
            } else {
                offered.join(", ")
            },
            SUBPROTOCOLS.join(", ")
        ))
    }
}

/// `head` with the values of its Sec-WebSocket-Protocol header(s) replaced
/// by `value`.
fn with_protocol(head: &str, value: &str) -> String {
    let mut out = String::with_capacity(head.len());
    for line in head.split_inclusive("\r\n") {
        match line.split_once(':') {
            Some((k, _)) if k.trim().eq_ignore_ascii_case("sec-websocket-protocol") => {
                out += &format!("{k}: {value}\r\n");
            }
            _ => out += line,
        }
    }
    out
}

async fn relay(mut client: TcpStream, server: SocketAddr) -> std::io::Result<()> {
    let (head, early) = read_head(&mut client).await?;
    let legacy = match offer(&head) {
        Offer::Refused(why) => {
            let reply = format!(
                "HTTP/1.1 400 Bad Request\r\nContent-Type: text/plain; charset=utf-8\r\n\
                 Content-Length: {}\r\nConnection: close\r\n\r\n{why}",
                why.len()
            );
            client.write_all(reply.as_bytes()).await?;
            return client.shutdown().await;
        }
        Offer::Native => false,
        Offer::Legacy => true,
    };
    let mut up = TcpStream::connect(server).await?;
    let _ = up.set_nodelay(true);
    let _ = client.set_nodelay(true);
    let head = if legacy {
        with_protocol(&head, "foxglove.sdk.v1")
    } else {
        head
    };
    up.write_all(head.as_bytes()).await?;
    up.write_all(&early).await?;
    let (reply, after) = read_head(&mut up).await?;
    let reply = if legacy {
        with_protocol(&reply, LEGACY)
    } else {
        reply
    };
    client.write_all(reply.as_bytes()).await?;
    if !reply.starts_with("HTTP/1.1 101") {
        client.write_all(&after).await?;
        return client.shutdown().await;
    }
    let (mut cr, mut cw) = client.into_split();
    let (mut ur, mut uw) = up.into_split();
    // client → server: note the client's close frame (before the server
    // has it)
    let client_close = std::sync::Arc::new(std::sync::Mutex::new(None));
    let noted = client_close.clone();
    let to_server = tokio::spawn(async move {
        let mut frames = Frames::default();
        pump(&mut cr, &mut uw, &mut frames, 16 << 10, |code| {
            *noted.lock().unwrap_or_else(|e| e.into_inner()) = Some(code);
        })
        .await;
        let _ = uw.shutdown().await;
    });
    // server → client, frame boundaries followed
    let mut frames = Frames::default();
    frames.feed(&after);
    cw.write_all(&after).await?;
    if !pump(&mut ur, &mut cw, &mut frames, 64 << 10, |_| {}).await {
        return Ok(());
    }
    // the server ended the connection: if the client had closed and the
    // server did not answer with a close frame, answer for it (the client
    // waits for it before it ends its side)
    let code = *client_close.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(code) = code
        && frames.close.is_none()
        && frames.at_boundary()
    {
        let mut f = vec![0x88, 2];
        f.extend_from_slice(&code.to_be_bytes());
        cw.write_all(&f).await?;
    }
    let r = cw.shutdown().await;
    to_server.abort();
    r
}

/// Copy `from` to `to` until `from` ends, following the frames in
/// `frames`; `on_close` gets the status code of a close frame before it is
/// passed on. False if `to` refused a write.
async fn pump(
    from: &mut tokio::net::tcp::OwnedReadHalf,
    to: &mut tokio::net::tcp::OwnedWriteHalf,
    frames: &mut Frames,
    buf_len: usize,
    mut on_close: impl FnMut(u16),
) -> bool {
    let mut buf = vec![0u8; buf_len];
    loop {
        let n = match from.read(&mut buf).await {
            Ok(0) | Err(_) => return true,
            Ok(n) => n,
        };
        frames.feed(&buf[..n]);
        if let Some(code) = frames.close {
            on_close(code);
        }
        if to.write_all(&buf[..n]).await.is_err() {
            return false;
        }
    }
}

/// Follows WebSocket frames (RFC 6455 §5.2) in a byte stream: where each
/// ends, and the status code of a close frame (1005, "no status", sent
/// back as 1000).
#[derive(Debug, Default)]
struct Frames {
    /// The bytes of the frame header read so far.
    header: Vec<u8>,
    /// Payload bytes still to come of the current frame.
    payload_left: u64,
    /// A close frame: its mask and the payload bytes of it seen so far.
    closing: Option<([u8; 4], Vec<u8>)>,
    /// The status code of the close frame, once it has been seen whole.
    close: Option<u16>,
}

impl Frames {
    fn at_boundary(&self) -> bool {
        self.header.is_empty() && self.payload_left == 0
    }

    /// The header's length, once its first two bytes are known.
    fn header_len(&self) -> Option<usize> {
        let b1 = *self.header.get(1)?;
        let ext = match b1 & 0x7f {
            126 => 2,
            127 => 8,
            _ => 0,
        };
        Some(2 + ext + if b1 & 0x80 != 0 { 4 } else { 0 })
    }

    fn feed(&mut self, mut bytes: &[u8]) {
        while !bytes.is_empty() {
            if self.payload_left > 0 {
                let n = (self.payload_left.min(bytes.len() as u64)) as usize;
                if let Some((_, seen)) = self.closing.as_mut() {
                    seen.extend_from_slice(&bytes[..n.min(2usize.saturating_sub(seen.len()))]);
                }
                self.payload_left -= n as u64;
                bytes = &bytes[n..];
                if self.payload_left == 0 {
                    self.end_of_frame();
                }
                continue;
            }
            self.header.push(bytes[0]);
            bytes = &bytes[1..];
            let Some(len) = self.header_len() else {
                continue;
            };
            if self.header.len() < len {
                continue;
            }
            let h = std::mem::take(&mut self.header);
            let masked = h[1] & 0x80 != 0;
            let ext = len - 2 - if masked { 4 } else { 0 };
            self.payload_left = match ext {
                2 => u64::from(u16::from_be_bytes([h[2], h[3]])),
                8 => u64::from_be_bytes(h[2..10].try_into().expect("8 bytes")),
                _ => u64::from(h[1] & 0x7f),
            };
            if h[0] & 0x0f == 0x8 {
                let mask = if masked {
                    h[len - 4..len].try_into().expect("4 bytes")
                } else {
                    [0; 4]
                };
                self.closing = Some((mask, Vec::new()));
            }
            if self.payload_left == 0 {
                self.end_of_frame();
            }
        }
    }

    fn end_of_frame(&mut self) {
        if let Some((mask, seen)) = self.closing.take() {
            let code = match seen.as_slice() {
                [a, b] => u16::from_be_bytes([a ^ mask[0], b ^ mask[1]]),
                _ => 1000,
            };
            self.close = Some(code);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn head(protocols: &[&str]) -> String {
        let mut h = "GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            .to_string();
        for p in protocols {
            h += &format!("Sec-WebSocket-Protocol: {p}\r\n");
        }
        h + "\r\n"
    }

    #[test]
    fn each_name_of_the_protocol_is_taken_and_anything_else_is_told_why_not() {
        assert_eq!(offer(&head(&["foxglove.sdk.v1"])), Offer::Native);
        assert_eq!(
            offer(&head(&["foxglove.websocket.v1, foxglove.sdk.v1.1"])),
            Offer::Native
        );
        assert_eq!(offer(&head(&["foxglove.websocket.v1"])), Offer::Legacy);
        let Offer::Refused(why) = offer(&head(&["mqtt"])) else {
            panic!("refused")
        };
        assert!(why.contains("Sec-WebSocket-Protocol: mqtt") && why.contains(LEGACY));
        let Offer::Refused(why) = offer(&head(&[])) else {
            panic!("refused")
        };
        assert!(why.contains("Sec-WebSocket-Protocol: none"), "{why}");
        let Offer::Refused(why) = offer("GET / HTTP/1.1\r\nHost: x\r\n\r\n") else {
            panic!("refused")
        };
        assert!(why.contains("live view"), "{why}");
        let h = with_protocol(&head(&["foxglove.websocket.v1"]), "foxglove.sdk.v1");
        assert!(
            h.contains("Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n"),
            "{h}"
        );
        assert!(!h.contains(LEGACY) && h.ends_with("\r\n\r\n"), "{h}");
    }

    #[test]
    fn frames_are_followed_across_reads_and_a_close_code_is_read_through_its_mask() {
        // a text frame of 300 bytes (16-bit length), unmasked, then a masked
        // close frame with code 1001, fed a byte at a time and whole
        let mut stream = vec![0x81, 126, 1, 44];
        stream.extend(std::iter::repeat_n(b'x', 300));
        let mask = [0x11, 0x22, 0x33, 0x44];
        let code = 1001u16.to_be_bytes();
        stream.extend([0x88, 0x82]);
        stream.extend(mask);
        stream.extend([code[0] ^ mask[0], code[1] ^ mask[1]]);
        for step in [1, 7, stream.len()] {
            let mut f = Frames::default();
            for (i, c) in stream.chunks(step).enumerate() {
                f.feed(c);
                if (i + 1) * step < 304 {
                    assert!(f.close.is_none());
                }
            }
            assert_eq!(f.close, Some(1001), "step {step}");
            assert!(f.at_boundary(), "step {step}");
        }
        let mut f = Frames::default();
        f.feed(&stream[..100]);
        assert!(!f.at_boundary());
        // a close frame without a status code
        let mut f = Frames::default();
        f.feed(&[0x88, 0x80, 1, 2, 3, 4]);
        assert_eq!(f.close, Some(1000));
    }
}
