//! SHA-256 for the model file's provenance: the hash of each dataset's
//! `manifest.toml` and of a fine-tuning run's initial model, so a model names
//! exactly what it came from without recording a machine's paths.

use sha2::{Digest, Sha256};

/// The digest as 64 lowercase hex digits (what `sha256sum` prints).
pub fn hex(data: &[u8]) -> String {
    Sha256::digest(data)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The hex digest of a file's bytes; an unreadable file is an error naming it.
pub fn file_hex(path: &std::path::Path) -> Result<String, String> {
    std::fs::read(path)
        .map(|b| hex(&b))
        .map_err(|e| format!("{}: {e}", path.display()))
}
