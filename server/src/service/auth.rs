//! API keys and roles, and the per-client rate limit.
//!
//! Keys are `orch_` + 64 hex digits (256 random bits); only their SHA-256 is
//! stored. Roles: `manager` uploads, deletes and re-processes; `robot` and
//! `dashboard` read and plan routes. A server with no key at all accepts
//! loopback clients only (and treats them as managers).

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use axum::extract::{ConnectInfo, FromRequestParts, Request, State};
use axum::http::request::Parts;
use axum::middleware::Next;
use axum::response::{IntoResponse as _, Response};
use sha2::{Digest as _, Sha256};
use sqlx::SqlitePool;
use tokio::sync::RwLock;

use super::error::AppError;
use super::http::AppState;

/// What a key may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Upload, delete, re-process, and everything a reader does.
    Manager,
    /// Read maps and plan routes.
    Robot,
    /// Read maps and plan routes.
    Dashboard,
}

impl Role {
    /// The stored name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Manager => "manager",
            Self::Robot => "robot",
            Self::Dashboard => "dashboard",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        match s {
            "manager" => Some(Self::Manager),
            "robot" => Some(Self::Robot),
            "dashboard" => Some(Self::Dashboard),
            _ => None,
        }
    }
}

/// Hex SHA-256 of a key, as stored.
#[must_use]
pub fn hash_key(key: &str) -> String {
    hex::encode(Sha256::digest(key.as_bytes()))
}

/// Creates a key with `role`, stores its hash and returns the key (shown once).
///
/// # Errors
/// When the system's random source or the database fails.
pub async fn create_key(db: &SqlitePool, role: Role, label: &str) -> anyhow::Result<String> {
    let mut bytes = [0_u8; 32];
    getrandom::fill(&mut bytes).map_err(|e| anyhow::anyhow!("random source: {e}"))?;
    let key = format!("orch_{}", hex::encode(bytes));
    let id = uuid::Uuid::new_v4().to_string();
    super::db::keys::insert(db, &id, &hash_key(&key), role.name(), label).await?;
    Ok(key)
}

/// The known keys, reloaded from the database every few seconds so keys
/// created with `orchard keys create` while the server runs take effect.
#[derive(Debug)]
pub struct KeyStore {
    keys: RwLock<(Instant, KeyMap)>,
    /// Held by the one request that reloads stale keys.
    refreshing: tokio::sync::Mutex<()>,
}

/// Key hash → (key id, role).
type KeyMap = HashMap<String, (String, Role)>;

const KEY_REFRESH: Duration = Duration::from_secs(5);

impl KeyStore {
    /// Loads the keys.
    ///
    /// # Errors
    /// Database errors.
    pub async fn load(db: &SqlitePool) -> Result<Self, sqlx::Error> {
        let keys = Self::read(db).await?;
        Ok(Self { keys: RwLock::new((Instant::now(), keys)), refreshing: tokio::sync::Mutex::new(()) })
    }

    async fn read(db: &SqlitePool) -> Result<KeyMap, sqlx::Error> {
        Ok(super::db::keys::all(db)
            .await?
            .into_iter()
            .filter_map(|(id, hash, role)| Role::parse(&role).map(|r| (hash, (id, r))))
            .collect())
    }

    /// How many keys exist.
    pub async fn count(&self) -> usize {
        self.keys.read().await.1.len()
    }

    async fn refresh_if_stale(&self, db: &SqlitePool) -> Result<(), sqlx::Error> {
        if self.keys.read().await.0.elapsed() < KEY_REFRESH {
            return Ok(());
        }
        // One request reloads; the others go on with the keys there are
        // rather than all queueing for the database at once.
        let Ok(_refreshing) = self.refreshing.try_lock() else {
            return Ok(());
        };
        if self.keys.read().await.0.elapsed() < KEY_REFRESH {
            return Ok(());
        }
        let fresh = Self::read(db).await?;
        *self.keys.write().await = (Instant::now(), fresh);
        Ok(())
    }
}

/// Who is calling: set by [`authenticate`] on every API request.
#[derive(Debug, Clone)]
pub struct Caller {
    /// The role, or `None` for a request without a key on a server with keys.
    pub role: Option<Role>,
    /// Key id, or the peer address: what the rate limit counts by.
    pub client: String,
}

/// Middleware: resolves the API key (`Authorization: Bearer KEY` or
/// `X-Api-Key: KEY`) into a [`Caller`], applies the loopback rule when no
/// key exists, then the rate limit.
pub async fn authenticate(State(state): State<AppState>, mut request: Request, next: Next) -> Response {
    let peer = request.extensions().get::<ConnectInfo<SocketAddr>>().map(|c| c.0);
    let presented = request
        .headers()
        .get(axum::http::header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .or_else(|| request.headers().get("x-api-key").and_then(|v| v.to_str().ok()))
        .map(|k| k.trim().to_owned());
    match resolve(&state, peer, presented.as_deref()).await {
        Ok(caller) => {
            if let Err(err) = state.limiter.check(&caller.client) {
                return err.into_response();
            }
            request.extensions_mut().insert(caller);
            next.run(request).await
        }
        Err(err) => err.into_response(),
    }
}

async fn resolve(state: &AppState, peer: Option<SocketAddr>, presented: Option<&str>) -> Result<Caller, AppError> {
    state.keys.refresh_if_stale(&state.db).await?;
    let keys = state.keys.keys.read().await;
    if let Some(key) = presented {
        return match keys.1.get(&hash_key(key)) {
            Some((id, role)) => Ok(Caller { role: Some(*role), client: format!("key:{id}") }),
            None => Err(AppError::Unauthorized("the API key is not known to this server".to_owned())),
        };
    }
    let client = peer.map_or_else(|| "unknown".to_owned(), |p| format!("ip:{}", p.ip()));
    if !keys.1.is_empty() {
        return Ok(Caller { role: None, client });
    }
    if peer.is_some_and(|p| p.ip().is_loopback()) {
        Ok(Caller { role: Some(Role::Manager), client })
    } else {
        Err(AppError::Forbidden(
            "this server has no API keys yet, so it only accepts clients on this machine; \
             create one with `orchard keys create --role robot`"
                .to_owned(),
        ))
    }
}

fn caller(parts: &Parts) -> Result<&Caller, AppError> {
    parts.extensions.get::<Caller>().ok_or_else(|| AppError::Internal(anyhow::anyhow!("no caller resolved")))
}

/// Extractor: any role may read (401 without a key).
#[derive(Debug, Clone, Copy)]
pub struct Reader;

impl<S: Send + Sync> FromRequestParts<S> for Reader {
    type Rejection = AppError;
    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, AppError> {
        match caller(parts)?.role {
            Some(_) => Ok(Self),
            None => Err(AppError::Unauthorized(
                "send an API key as `Authorization: Bearer KEY` (create one with `orchard keys create`)".to_owned(),
            )),
        }
    }
}

/// Extractor: only managers (401 without a key, 403 with another role).
#[derive(Debug, Clone, Copy)]
pub struct Manager;

impl<S: Send + Sync> FromRequestParts<S> for Manager {
    type Rejection = AppError;
    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, AppError> {
        Reader::from_request_parts(parts, state).await?;
        match caller(parts)?.role {
            Some(Role::Manager) => Ok(Self),
            Some(role) => Err(AppError::Forbidden(format!(
                "a {} key may read and plan routes; uploading, deleting and re-processing need a manager key",
                role.name()
            ))),
            None => Err(AppError::Unauthorized("an API key is required".to_owned())),
        }
    }
}

/// Token buckets per client: `rate` requests a second, bursts up to `rate`.
#[derive(Debug)]
pub struct RateLimiter {
    rate: u32,
    buckets: Mutex<HashMap<String, (f64, Instant)>>,
}

impl RateLimiter {
    /// A limiter allowing `rate` requests a second per client (0: unlimited).
    #[must_use]
    pub fn new(rate: u32) -> Self {
        Self { rate, buckets: Mutex::new(HashMap::new()) }
    }

    /// Takes a token for `client`.
    ///
    /// # Errors
    /// [`AppError::TooManyRequests`] when its bucket is empty.
    pub fn check(&self, client: &str) -> Result<(), AppError> {
        if self.rate == 0 {
            return Ok(());
        }
        let rate = f64::from(self.rate);
        let now = Instant::now();
        let mut buckets = self.buckets.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if buckets.len() > 100_000 {
            buckets.retain(|_, (_, t)| now.duration_since(*t) < Duration::from_secs(60));
        }
        let (tokens, last) = buckets.entry(client.to_owned()).or_insert((rate, now));
        *tokens = (*tokens + now.duration_since(*last).as_secs_f64() * rate).min(rate);
        *last = now;
        if *tokens >= 1.0 {
            *tokens -= 1.0;
            Ok(())
        } else {
            Err(AppError::TooManyRequests { limit: self.rate, retry_after: 1 })
        }
    }
}
