//! The blocking HTTP client set-up that serp's outbound clients share: the chat-model
//! client (`serp-llm`) and the daemon's GCOT client (`serp-gcot-api`).
//!
//! - [`blocking_client`]: a reqwest blocking client with rustls and ring as its crypto
//!   provider (no aws-lc C build), made on a thread of its own so that async code can
//!   make one too (reqwest's blocking builder panics inside a tokio runtime).
//! - [`bearer`]: an `Authorization: Bearer …` value marked sensitive, so the secret never
//!   shows in debug output.
//! - [`exchange`]: one attempt, sent and read: a [`Reply`] (status, `Retry-After`, body),
//!   or a [`Failure`] saying why there was none and whether trying again may help. Each
//!   client then classifies replies by its own protocol.

use std::sync::Once;
use std::time::Duration;

use reqwest::blocking::{Client, RequestBuilder};
use reqwest::header::{HeaderValue, RETRY_AFTER};

/// Installs ring as the process's rustls crypto provider (reqwest is built without one),
/// unless one is installed already.
fn install_crypto_provider() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // rustls deprecates ring's provider for lacking post-quantum key exchange; the
        // classical suites are fine for these calls and spare the aws-lc C build.
        #[allow(deprecated)]
        let provider = rustls::crypto::ring::default_provider();
        // An error means another provider is installed: that one serves as well.
        let _ = provider.install_default();
    });
}

/// A blocking client allowing `connect` to open a connection and `total` for a whole
/// attempt (request and reply). The error says what failed, for a config error.
pub fn blocking_client(connect: Duration, total: Duration) -> Result<Client, String> {
    install_crypto_provider();
    let builder = Client::builder().connect_timeout(connect).timeout(total);
    std::thread::spawn(move || builder.build())
        .join()
        .map_err(|_| "the HTTP client set-up panicked".to_string())?
        .map_err(|e| format!("HTTP client: {e}"))
}

/// `Bearer {secret}` as a header value marked sensitive; `None` for no or an empty
/// secret; an error when the secret cannot be a header value (control characters).
pub fn bearer(secret: Option<&str>) -> Result<Option<HeaderValue>, InvalidSecret> {
    let Some(secret) = secret.filter(|s| !s.is_empty()) else {
        return Ok(None);
    };
    let mut value =
        HeaderValue::from_str(&format!("Bearer {secret}")).map_err(|_| InvalidSecret)?;
    value.set_sensitive(true);
    Ok(Some(value))
}

/// A reply to one HTTP attempt, of any status.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    /// HTTP status code.
    pub status: u16,
    /// The `Retry-After` header in whole seconds, when the server sent one.
    pub retry_after: Option<Duration>,
    /// The body, as text.
    pub body: String,
}

/// Why one HTTP attempt got no reply.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Failure {
    /// What failed, with its causes (never the request's headers).
    pub message: String,
    /// Whether the attempt ran out of time.
    pub timeout: bool,
    /// Whether another attempt may succeed (the request was sent or the reply lost;
    /// false when the request could not even be built).
    pub retryable: bool,
}

/// Sends `request` and reads its reply.
pub fn exchange(request: RequestBuilder) -> Result<Reply, Failure> {
    let failure = |e: reqwest::Error, retryable: bool| Failure {
        message: with_causes(&e),
        timeout: e.is_timeout(),
        retryable,
    };
    let response = request.send().map_err(|e| {
        let retryable = !e.is_builder();
        failure(e, retryable)
    })?;
    let status = response.status().as_u16();
    let retry_after = response
        .headers()
        .get(RETRY_AFTER)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok())
        .map(Duration::from_secs);
    let body = response.text().map_err(|e| failure(e, true))?;
    Ok(Reply {
        status,
        retry_after,
        body,
    })
}

/// `e` and its causes, `: `-separated (reqwest's own message omits the cause, e.g.
/// "connection refused").
pub fn with_causes(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(&format!(": {c}"));
        cause = c.source();
    }
    text
}

/// A secret that cannot be sent in an HTTP header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InvalidSecret;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bearer_values_are_sensitive_and_empty_means_none() {
        let v = bearer(Some("s3cret")).unwrap().unwrap();
        assert!(v.is_sensitive());
        assert_eq!(v.to_str().unwrap(), "Bearer s3cret");
        assert!(!format!("{v:?}").contains("s3cret"));
        assert_eq!(bearer(Some("")), Ok(None));
        assert_eq!(bearer(None), Ok(None));
        assert_eq!(bearer(Some("a\nb")), Err(InvalidSecret));
    }

    #[test]
    fn clients_are_made_with_the_ring_provider_more_than_once() {
        for _ in 0..2 {
            assert!(blocking_client(Duration::from_secs(1), Duration::from_secs(2)).is_ok());
        }
        assert!(rustls::crypto::CryptoProvider::get_default().is_some());
    }
}
