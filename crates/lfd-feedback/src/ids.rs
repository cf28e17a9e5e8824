//! Content hashes and stable point ids.
//!
//! A point id is the first 8 bytes (big-endian) of a SHA-256 over a
//! domain-separation tag and the point's origin, shifted right by one so it
//! fits a non-negative `i64` (the steps table's `predicting_point_id` column
//! is Int64). Ids therefore depend only on where a point came from, never
//! on the order or the run in which it was made, and the tags keep feedback
//! ids and demonstration ids apart. With 63-bit ids the chance of any
//! collision among a million points is about 5e-8; a collision is still
//! caught, because the policy core refuses a duplicate id.

use sha2::{Digest, Sha256};

/// Lowercase hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    format!("{:x}", Sha256::digest(bytes))
}

/// Whether `s` is a SHA-256 in hex (64 hex digits, either case).
pub(crate) fn is_sha256_hex(s: &str) -> bool {
    s.len() == 64 && s.bytes().all(|b| b.is_ascii_hexdigit())
}

fn id_from(tag: &[u8], parts: &[&[u8]]) -> u64 {
    let mut h = Sha256::new();
    h.update(tag);
    for part in parts {
        // Length-prefixed, so that no two different part lists hash alike.
        h.update((part.len() as u64).to_le_bytes());
        h.update(part);
    }
    let digest = h.finalize();
    let mut first = [0u8; 8];
    first.copy_from_slice(&digest[..8]);
    u64::from_be_bytes(first) >> 1
}

/// Id of the point that item `item_index` of the annotation with content hash
/// `annotation_sha256` made from execution step `step_index`.
pub fn feedback_point_id(annotation_sha256: &str, item_index: usize, step_index: u64) -> u64 {
    id_from(
        b"lfd-feedback/point/v1",
        &[
            annotation_sha256.as_bytes(),
            &(item_index as u64).to_le_bytes(),
            &step_index.to_le_bytes(),
        ],
    )
}

/// Id of a demonstration point: step `step_index` of episode `episode_id` of
/// the log with hash `log_sha256`. Offered so that every stable id in the
/// project is derived in one place; pipelines that number demonstrations
/// otherwise need not use it.
pub fn demonstration_point_id(log_sha256: &str, episode_id: u64, step_index: u64) -> u64 {
    id_from(
        b"lfd-feedback/demonstration/v1",
        &[
            log_sha256.to_ascii_lowercase().as_bytes(),
            &episode_id.to_le_bytes(),
            &step_index.to_le_bytes(),
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_of_known_input() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert!(is_sha256_hex(&sha256_hex(b"")));
        assert!(!is_sha256_hex("abc"));
        assert!(!is_sha256_hex(&"g".repeat(64)));
    }

    #[test]
    fn ids_depend_on_every_part_of_the_origin() {
        let h = sha256_hex(b"annotation");
        let base = feedback_point_id(&h, 0, 10);
        assert_eq!(base, feedback_point_id(&h, 0, 10), "stable");
        assert_ne!(base, feedback_point_id(&h, 1, 10));
        assert_ne!(base, feedback_point_id(&h, 0, 11));
        assert_ne!(base, feedback_point_id(&sha256_hex(b"other"), 0, 10));
        assert_ne!(base, demonstration_point_id(&h, 0, 10), "domains differ");
        assert!(i64::try_from(base).is_ok(), "fits the Int64 column");
        assert_eq!(
            demonstration_point_id(&h.to_ascii_uppercase(), 2, 3),
            demonstration_point_id(&h, 2, 3)
        );
    }
}
