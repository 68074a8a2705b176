//! Integration tests of the map service: the real server on a random port
//! against a fresh database and data folder per test.

mod api;
mod console;
mod crash;
mod errors;
mod fleet;
mod helpers;
mod ops;
mod pipeline;
mod process;
mod recording;
mod spec;
