//! Who may talk to the GUI. The page drives a robot and writes files, so a
//! request is served only when it comes from the page itself:
//!
//! - **Host** must name the address the server is bound to (`127.0.0.1:P`,
//!   `localhost:P`, `[::1]:P` on loopback; the bound IP otherwise). A page
//!   of another site that rebinds its own name to 127.0.0.1 (DNS rebinding)
//!   sends its own name as Host and is refused.
//! - **Origin**, when the browser sends one, must be the page's own origin;
//!   `Sec-Fetch-Site`, when sent, must be `same-origin` or `none` for the
//!   API (a link from elsewhere may still open the page itself).
//! - **Actions are JSON only** (`Content-Type: application/json`): an HTML
//!   form cannot send that type, and a script of another origin cannot send
//!   it without a CORS preflight, which this server never grants.
//! - **A per-run token** when bound beyond loopback: printed with the
//!   address (`/?token=…`), kept by the browser in a `SameSite=Strict`,
//!   `HttpOnly` cookie, or sent as the `X-Marineblue-Token` header.

use std::net::SocketAddr;

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;

/// The cookie and header that carry the token.
pub const TOKEN_COOKIE: &str = "marineblue_token";
pub const TOKEN_HEADER: &str = "x-marineblue-token";

/// What a request must show to be served.
#[derive(Debug, Clone)]
pub struct Access {
    /// Acceptable `Host` values (`host:port`, lower case).
    hosts: Vec<String>,
    /// Bound to every address (0.0.0.0 or ::): any IP literal with the port.
    any_ip_port: Option<u16>,
    token: Option<String>,
}

impl Access {
    /// The rules for a server bound to `local`; `token` is required when
    /// given (always when `local` is not loopback).
    pub fn new(local: SocketAddr, token: Option<String>) -> Access {
        let port = local.port();
        let mut hosts = vec![match local {
            SocketAddr::V4(a) => format!("{}:{port}", a.ip()),
            SocketAddr::V6(a) => format!("[{}]:{port}", a.ip()),
        }];
        if local.ip().is_loopback() {
            hosts.extend([
                format!("127.0.0.1:{port}"),
                format!("localhost:{port}"),
                format!("[::1]:{port}"),
            ]);
        }
        Access {
            hosts,
            any_ip_port: local.ip().is_unspecified().then_some(port),
            token,
        }
    }

    fn host_ok(&self, host: &str) -> bool {
        let host = host.to_ascii_lowercase();
        if self.hosts.contains(&host) {
            return true;
        }
        // Bound to every address: an IP literal cannot be rebound by DNS.
        self.any_ip_port
            .is_some_and(|port| host.parse::<SocketAddr>().is_ok_and(|a| a.port() == port))
    }

    /// Why this request is refused, if it is.
    pub fn check(
        &self,
        method: &Method,
        path: &str,
        query: &str,
        headers: &HeaderMap,
    ) -> Result<(), (StatusCode, String)> {
        let forbidden = |m: String| Err((StatusCode::FORBIDDEN, m));
        let header = |name: &str| headers.get(name).and_then(|v| v.to_str().ok());
        let Some(host) = header(header::HOST.as_str()) else {
            return forbidden("no Host header".into());
        };
        if !self.host_ok(host) {
            return forbidden(format!(
                "Host {host:?} is not this server's address ({}): refused (DNS rebinding?)",
                self.hosts[0]
            ));
        }
        if let Some(origin) = header(header::ORIGIN.as_str()) {
            let own = origin
                .strip_prefix("http://")
                .is_some_and(|o| self.host_ok(o));
            if !own {
                return forbidden(format!("requests from {origin:?} are refused: only the page itself may use this server"));
            }
        }
        let api = path.starts_with("/api/");
        if api {
            if let Some(site) = header("sec-fetch-site") {
                if site != "same-origin" && site != "none" {
                    return forbidden(format!(
                        "a {site} request is refused: only the page itself may use the API"
                    ));
                }
            }
        }
        if let Some(token) = &self.token {
            let given = header(TOKEN_HEADER)
                .map(str::to_string)
                .or_else(|| cookie(headers, TOKEN_COOKIE))
                .or_else(|| {
                    (method == Method::GET && path == "/")
                        .then(|| query_token(query))
                        .flatten()
                });
            if !given.is_some_and(|g| same(g.as_bytes(), token.as_bytes())) {
                return Err((
                    StatusCode::UNAUTHORIZED,
                    "this server needs its token: open the address it printed at start (…/?token=…)".into(),
                ));
            }
        }
        if method == Method::POST {
            let json = header(header::CONTENT_TYPE.as_str()).is_some_and(|t| {
                t.split(';')
                    .next()
                    .is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"))
            });
            if !json {
                return Err((
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                    "actions must be sent as Content-Type: application/json".into(),
                ));
            }
        } else if method != Method::GET && method != Method::HEAD {
            return Err((
                StatusCode::METHOD_NOT_ALLOWED,
                format!("{method} is not served here"),
            ));
        }
        Ok(())
    }
}

/// Equal bytes, compared in time that does not depend on where they differ.
fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
}

fn cookie(headers: &HeaderMap, name: &str) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v.to_string())
}

fn query_token(query: &str) -> Option<String> {
    query
        .split('&')
        .filter_map(|kv| kv.split_once('='))
        .find(|(k, _)| *k == "token")
        .map(|(_, v)| v.to_string())
}

/// A fresh token: 128 bits from the operating system, hex.
///
/// # Errors
/// `/dev/urandom` cannot be read.
pub fn new_token() -> std::io::Result<String> {
    use std::io::Read;
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// The middleware: refuses what [`Access::check`] refuses, with a JSON
/// error; sets the token cookie when the page was opened with `?token=`.
pub async fn guard(
    State(access): State<std::sync::Arc<Access>>,
    req: Request,
    next: Next,
) -> Response {
    let (method, path, query) = (
        req.method().clone(),
        req.uri().path().to_string(),
        req.uri().query().unwrap_or("").to_string(),
    );
    if let Err((status, error)) = access.check(&method, &path, &query, req.headers()) {
        // The refusal is logged: a page that keeps trying shows up here.
        eprintln!("marineblue gui: refused {method} {path}: {error}");
        return (status, Json(json!({"ok": false, "error": error}))).into_response();
    }
    let set_cookie = access
        .token
        .as_ref()
        .filter(|_| path == "/" && query_token(&query).is_some())
        .cloned();
    let mut resp = next.run(req).await;
    if let Some(t) = set_cookie {
        if let Ok(v) = format!("{TOKEN_COOKIE}={t}; HttpOnly; SameSite=Strict; Path=/").parse() {
            resp.headers_mut().insert(header::SET_COOKIE, v);
        }
    }
    let h = resp.headers_mut();
    // No framing by other pages (clickjacking), no content sniffing.
    h.insert(
        header::X_FRAME_OPTIONS,
        header::HeaderValue::from_static("DENY"),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        header::HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        header::HeaderValue::from_static(
            "default-src 'self'; img-src 'self' data:; frame-ancestors 'none'",
        ),
    );
    resp
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(pairs: &[(&str, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.append(
                axum::http::HeaderName::from_bytes(k.as_bytes()).unwrap(),
                v.parse().unwrap(),
            );
        }
        h
    }

    #[test]
    fn only_the_page_itself_is_served() {
        let a = Access::new("127.0.0.1:8080".parse().unwrap(), None);
        let post = |h: &[(&str, &str)]| a.check(&Method::POST, "/api/action", "", &headers(h));
        let json = ("content-type", "application/json");
        assert!(post(&[("host", "127.0.0.1:8080"), json]).is_ok());
        assert!(post(&[
            ("host", "localhost:8080"),
            ("origin", "http://localhost:8080"),
            json
        ])
        .is_ok());
        assert!(post(&[("host", "evil.example"), json]).is_err());
        assert!(post(&[("host", "evil.example:8080"), json]).is_err());
        assert!(post(&[
            ("host", "127.0.0.1:8080"),
            ("origin", "http://evil.example"),
            json
        ])
        .is_err());
        assert!(post(&[("host", "127.0.0.1:8080"), ("origin", "null"), json]).is_err());
        assert!(post(&[
            ("host", "127.0.0.1:8080"),
            ("origin", "http://127.0.0.1:9999"),
            json
        ])
        .is_err());
        assert!(post(&[("host", "127.0.0.1:8080"), ("content-type", "text/plain")]).is_err());
        assert!(post(&[("host", "127.0.0.1:8080")]).is_err());
        assert!(post(&[
            ("host", "127.0.0.1:8080"),
            ("sec-fetch-site", "cross-site"),
            json
        ])
        .is_err());
        assert!(a
            .check(
                &Method::PUT,
                "/api/action",
                "",
                &headers(&[("host", "127.0.0.1:8080")])
            )
            .is_err());
    }

    #[test]
    fn beyond_loopback_the_token_is_needed() {
        let a = Access::new("0.0.0.0:8080".parse().unwrap(), Some("abc123".into()));
        let get =
            |path: &str, q: &str, h: &[(&str, &str)]| a.check(&Method::GET, path, q, &headers(h));
        assert!(get("/api/state", "", &[("host", "192.0.2.7:8080")]).is_err());
        assert!(get("/", "token=abc123", &[("host", "192.0.2.7:8080")]).is_ok());
        assert!(get("/", "token=abc124", &[("host", "192.0.2.7:8080")]).is_err());
        assert!(get(
            "/api/state",
            "",
            &[
                ("host", "192.0.2.7:8080"),
                ("cookie", "a=b; marineblue_token=abc123")
            ]
        )
        .is_ok());
        assert!(get(
            "/api/state",
            "",
            &[
                ("host", "robot.example:8080"),
                ("cookie", "marineblue_token=abc123")
            ]
        )
        .is_err());
        assert!(get(
            "/api/state",
            "",
            &[("host", "192.0.2.7:8080"), ("x-marineblue-token", "abc123")]
        )
        .is_ok());
    }
}
