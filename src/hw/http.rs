//! A small HTTP/1.0 client for the hardware path's own needs (camera
//! snapshots, the twin's person): one request per connection, bounded in
//! time and size, plain `http://` on the local network.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

/// `http://HOST[:PORT]/PATH`, parsed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Url {
    pub host: String,
    pub port: u16,
    pub path: String,
}

impl std::fmt::Display for Url {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "http://{}:{}{}", self.host, self.port, self.path)
    }
}

impl Url {
    /// Parses an `http://` address.
    ///
    /// # Errors
    /// Not `http://HOST[:PORT]/PATH` (HTTPS is refused by name).
    pub fn parse(s: &str) -> Result<Url, String> {
        if s.starts_with("https://") {
            return Err(format!(
                "{s:?}: HTTPS is not supported; use http:// on the local network"
            ));
        }
        let Some(rest) = s.strip_prefix("http://") else {
            return Err(format!("{s:?}: expected http://HOST:PORT/PATH"));
        };
        let (authority, path) = match rest.find('/') {
            Some(i) => (&rest[..i], &rest[i..]),
            None => (rest, "/"),
        };
        let (host, port) = match authority.rsplit_once(':') {
            Some((h, p)) => (
                h,
                p.parse::<u16>()
                    .map_err(|_| format!("{s:?}: port {p:?} is not a number"))?,
            ),
            None => (authority, 80),
        };
        if host.is_empty() || path.chars().any(|c| c.is_control() || c == ' ') {
            return Err(format!("{s:?}: expected http://HOST:PORT/PATH"));
        }
        Ok(Url {
            host: host.to_string(),
            port,
            path: path.to_string(),
        })
    }

    /// One request; the body of a 200 answer.
    ///
    /// # Errors
    /// No connection, no whole answer within `timeout`, an answer over
    /// `max_bytes`, or a status other than 200 (its line is given).
    pub fn request(
        &self,
        post_json: Option<&str>,
        accept: &str,
        timeout: Duration,
        max_bytes: usize,
    ) -> Result<Vec<u8>, String> {
        use std::net::ToSocketAddrs;
        let url = self.to_string();
        let deadline = Instant::now() + timeout;
        let addr = (self.host.as_str(), self.port)
            .to_socket_addrs()
            .map_err(|e| format!("{url}: {e}"))?
            .next()
            .ok_or_else(|| format!("{url}: no address"))?;
        let mut s = TcpStream::connect_timeout(&addr, timeout)
            .map_err(|e| format!("{url}: cannot connect: {e}"))?;
        let head = match post_json {
            None => format!(
                "GET {} HTTP/1.0\r\nHost: {}:{}\r\nAccept: {accept}\r\nConnection: close\r\n\r\n",
                self.path, self.host, self.port
            ),
            Some(body) => format!(
                "POST {} HTTP/1.0\r\nHost: {}:{}\r\nAccept: {accept}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                self.path,
                self.host,
                self.port,
                body.len()
            ),
        };
        s.write_all(head.as_bytes())
            .map_err(|e| format!("{url}: {e}"))?;
        let mut bytes = Vec::new();
        let mut chunk = [0u8; 16 * 1024];
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(format!(
                    "{url}: no whole answer within {:.1} s",
                    timeout.as_secs_f64()
                ));
            }
            s.set_read_timeout(Some(left))
                .map_err(|e| format!("{url}: {e}"))?;
            match s.read(&mut chunk) {
                Ok(0) => break,
                Ok(n) => bytes.extend_from_slice(&chunk[..n]),
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(e) => return Err(format!("{url}: {e}")),
            }
            if bytes.len() > max_bytes + 64 * 1024 {
                return Err(format!("{url}: answer larger than {max_bytes} bytes"));
            }
        }
        let end = bytes
            .windows(4)
            .position(|w| w == b"\r\n\r\n")
            .ok_or_else(|| format!("{url}: not an HTTP answer"))?;
        let head = String::from_utf8_lossy(&bytes[..end]).to_string();
        let status = head.split_whitespace().nth(1).unwrap_or("");
        if status != "200" {
            let first = head.lines().next().unwrap_or("").to_string();
            let body = String::from_utf8_lossy(&bytes[end + 4..]);
            let body: String = body.chars().take(200).collect();
            return Err(format!("{url}: {first} {}", body.trim()));
        }
        Ok(bytes[end + 4..].to_vec())
    }
}
