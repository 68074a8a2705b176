//! Uploads: the body is streamed to a temporary file in the data folder
//! (never held whole in memory) under a size limit while its SHA-256 is
//! computed; then the file's format is sniffed and its header and a sample
//! (or, up to a size, all of it) are read before anyone is told "accepted".

use std::io::{Cursor, Read as _};
use std::path::{Path, PathBuf};

use axum::body::Bytes;
use futures_util::{Stream, StreamExt as _};
use orchard_core::io::{FormatKind, ReadError, ReadOptions};
use sha2::{Digest as _, Sha256};
use tokio::io::AsyncWriteExt as _;

use super::error::AppError;

/// A body written to a temporary file. The file is removed when this is
/// dropped, unless [`TempUpload::persist`] moved it into place.
#[derive(Debug)]
pub struct TempUpload {
    path: Option<PathBuf>,
    /// Hex SHA-256 of the bytes.
    pub sha256: String,
    /// Bytes written.
    pub size: u64,
}

impl TempUpload {
    /// The temporary file.
    #[must_use]
    pub fn path(&self) -> &Path {
        self.path.as_deref().unwrap_or_else(|| Path::new(""))
    }

    /// Renames the file to `dest` (same file system: atomic).
    ///
    /// # Errors
    /// When the rename fails (the file is then still removed on drop).
    pub fn persist(mut self, dest: &Path) -> std::io::Result<()> {
        if let Some(path) = &self.path {
            std::fs::rename(path, dest)?;
        }
        self.path = None;
        Ok(())
    }
}

impl Drop for TempUpload {
    fn drop(&mut self) {
        if let Some(path) = self.path.take() {
            let _ = std::fs::remove_file(path);
        }
    }
}

/// Streams `body` into a new file under `tmp_dir`, refusing more than `limit`
/// bytes (413) and turning a broken body into a 400.
///
/// # Errors
/// [`AppError::PayloadTooLarge`], [`AppError::BadRequest`] for an interrupted
/// or empty body, internal errors for the disk.
pub async fn stream_to_temp<S, E>(body: S, tmp_dir: &Path, limit: u64) -> Result<TempUpload, AppError>
where
    S: Stream<Item = Result<Bytes, E>>,
    E: std::fmt::Display,
{
    let path = tmp_dir.join(format!("{}.part", uuid::Uuid::new_v4()));
    let file = tokio::fs::File::create(&path).await?;
    let mut upload = TempUpload { path: Some(path), sha256: String::new(), size: 0 };
    let mut out = tokio::io::BufWriter::with_capacity(1 << 20, file);
    let mut hasher = Sha256::new();
    let mut body = std::pin::pin!(body);
    while let Some(chunk) = body.next().await {
        let chunk = chunk.map_err(|e| classify_body_error(&e.to_string(), limit))?;
        upload.size += chunk.len() as u64;
        if upload.size > limit {
            return Err(AppError::PayloadTooLarge { limit });
        }
        hasher.update(&chunk);
        out.write_all(&chunk).await?;
    }
    out.flush().await?;
    out.into_inner().sync_all().await?;
    if upload.size == 0 {
        return Err(AppError::BadRequest("the upload is empty: send the point-cloud file as the body".to_owned()));
    }
    upload.sha256 = hex::encode(hasher.finalize());
    Ok(upload)
}

fn classify_body_error(text: &str, limit: u64) -> AppError {
    if text.contains("length limit") || text.contains("too large") {
        AppError::PayloadTooLarge { limit }
    } else {
        AppError::BadRequest(format!("the upload was interrupted or malformed: {text}"))
    }
}

/// What validation found.
#[derive(Debug, Clone, Copy)]
pub struct Validated {
    /// Reader family.
    pub kind: FormatKind,
}

/// The short name stored for a format kind.
#[must_use]
pub fn kind_name(kind: FormatKind) -> &'static str {
    match kind {
        FormatKind::Pcd => "pcd",
        FormatKind::Las => "las",
        FormatKind::Ply => "ply",
    }
}

/// Sniffs and validates the file at `path` (blocking: run it off the runtime).
/// Files up to `full_below` bytes are read whole; larger ones have their
/// header and first [`super::config::SAMPLE_BYTES`] read, and errors that
/// only the cut sample causes are ignored.
///
/// # Errors
/// 415 for an unknown format, 422 for a cloud its reader refuses.
pub fn validate(path: &Path, name: &str, size: u64, full_below: u64, max_points: u64) -> Result<Validated, AppError> {
    let mut start = Vec::with_capacity(orchard_core::io::SNIFF_LEN);
    let mut file = std::fs::File::open(path)?;
    (&mut file).take(orchard_core::io::SNIFF_LEN as u64).read_to_end(&mut start)?;
    let Some(kind) = orchard_core::io::sniff(&start) else {
        return Err(AppError::UnsupportedMediaType(format!(
            "{name}: not a PCD, LAS/LAZ or PLY point cloud (the format is told from the first bytes)"
        )));
    };
    let options = ReadOptions { max_points };
    if size <= full_below {
        return match orchard_core::io::read_file(path, &options) {
            Ok(_) => Ok(Validated { kind }),
            Err(err) => Err(read_error(err, name)),
        };
    }
    let mut sample = Vec::new();
    std::fs::File::open(path)?.take(super::config::SAMPLE_BYTES).read_to_end(&mut sample)?;
    match orchard_core::io::read(Cursor::new(sample), name, &options) {
        Ok(_) | Err(ReadError::Truncated { .. }) => Ok(Validated { kind }),
        Err(ReadError::ClaimExceedsFile { offset, needed_bytes, .. }) if offset.saturating_add(needed_bytes) <= size => {
            Ok(Validated { kind })
        }
        Err(ReadError::Las { source: las::Error::Io(_), .. }) => Ok(Validated { kind }),
        Err(err) => Err(read_error(err, name)),
    }
}

fn read_error(err: ReadError, name: &str) -> AppError {
    match err {
        ReadError::Io { source, .. } => AppError::Internal(anyhow::Error::new(source).context(format!("reading {name}"))),
        ReadError::UnknownFormat { .. } => AppError::UnsupportedMediaType(err.to_string()),
        other => AppError::Unprocessable(other.to_string()),
    }
}
