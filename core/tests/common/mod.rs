//! Helpers shared by the integration tests.
#![allow(dead_code, unreachable_pub)]

use std::path::PathBuf;

/// A file in the repository's real-data folder (`tests/data`, sources and
/// licences in its README). Fails the test, with the path, if the file is
/// missing: these tests are the proof that the readers open real files, so
/// they never skip silently.
pub fn test_data(rel: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data").join(rel);
    assert!(p.exists(), "test data missing: {} (tests/data is part of the repository)", p.display());
    p
}

/// Seeded byte mutations and truncations of `bytes`, for fuzz-style tests.
pub fn corruptions(bytes: &[u8], seed: u64, count: usize) -> Vec<Vec<u8>> {
    let mut state = seed | 1;
    let mut next = move || {
        // xorshift64*: enough to spread mutations; the seed makes failures reproducible.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        state.wrapping_mul(0x2545_F491_4F6C_DD1D)
    };
    let mut out = Vec::with_capacity(count * 2);
    for _ in 0..count {
        let cut = (next() as usize) % (bytes.len() + 1);
        out.push(bytes[..cut].to_vec());
        let mut m = bytes.to_vec();
        if !m.is_empty() {
            // Mutations near the start hit the header, the most sensitive part.
            let span = if next() % 2 == 0 { m.len().min(600) } else { m.len() };
            for _ in 0..1 + next() % 4 {
                let at = (next() as usize) % span;
                m[at] = next() as u8;
            }
        }
        out.push(m);
    }
    out
}
