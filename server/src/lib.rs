//! # orchard-server
//!
//! The map service behind `orchard serve`: HTTP handlers, the SQLite store,
//! the persistent job queue and the workers that run `orchard-core`'s
//! pipeline. The `orchard` binary (`main.rs`) parses the command line and
//! calls into [`service`].

pub mod recording;
pub mod service;
