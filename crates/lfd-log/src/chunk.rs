//! Chunk records decoded by our own code, for the streaming reader and for
//! `recover` alike: bounded decompression (zstd or lz4, MCAP's two
//! registered compressions, or none), the uncompressed CRC, and the framing
//! of the records inside, each checked against the chunk's own bounds (the
//! `mcap` crate's reader trusts an inner record's length in an uncompressed
//! chunk, and a fuzzed file made it overflow).

use std::io::Read;

use mcap::records::{Record, op};

use crate::reader::parse_record_checked;

/// A chunk's data decompressed into memory, at most `size` bytes.
fn decompress(compression: &str, data: &[u8], size: usize) -> Result<Vec<u8>, String> {
    match compression {
        "" => Ok(data.to_vec()),
        "zstd" => zstd::bulk::decompress(data, size).map_err(|e| format!("zstd: {e}")),
        "lz4" => {
            let decoder = lz4::Decoder::new(data).map_err(|e| format!("lz4: {e}"))?;
            let mut out = Vec::with_capacity(size);
            decoder
                .take(size as u64 + 1)
                .read_to_end(&mut out)
                .map_err(|e| format!("lz4: {e}"))?;
            Ok(out)
        }
        other => Err(format!("unsupported chunk compression `{other}`")),
    }
}

/// A chunk record's body decompressed (at most `limit_bytes`, else an
/// error naming `budget`, what the limit is for) and checked against its
/// uncompressed size and CRC. The records inside are not looked at.
pub(crate) fn chunk_data(body: &[u8], limit_bytes: usize, budget: &str) -> Result<Vec<u8>, String> {
    let (header, data) = match parse_record_checked(op::CHUNK, body) {
        Ok(Record::Chunk { header, data }) => (header, data),
        Ok(_) => return Err("not a chunk".into()),
        Err(e) => return Err(format!("chunk header: {e}")),
    };
    let Some(size) = usize::try_from(header.uncompressed_size)
        .ok()
        .filter(|&s| s <= limit_bytes)
    else {
        return Err(format!(
            "chunk declares {} uncompressed bytes, over {budget} of {limit_bytes} bytes",
            header.uncompressed_size
        ));
    };
    let raw = decompress(&header.compression, &data, size)?;
    if raw.len() != size {
        return Err(format!(
            "chunk holds {} uncompressed bytes, its header says {size}",
            raw.len()
        ));
    }
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&raw);
        if crc != header.uncompressed_crc {
            return Err(format!(
                "chunk CRC mismatch (stored {:08x}, computed {crc:08x})",
                header.uncompressed_crc
            ));
        }
    }
    Ok(raw)
}

/// The record framed at `i` in decompressed chunk data: `Ok(Some((opcode,
/// body range)))`, `Ok(None)` at the end, `Err` when a header or a length
/// runs past the chunk.
pub(crate) fn framed_at(
    raw: &[u8],
    i: usize,
) -> Result<Option<(u8, std::ops::Range<usize>)>, String> {
    if i >= raw.len() {
        return Ok(None);
    }
    let Some(head) = raw.get(i..i + 9) else {
        return Err(format!(
            "chunk ends inside a record header at {i} of its bytes"
        ));
    };
    let opcode = head[0];
    let mut len_bytes = [0u8; 8];
    len_bytes.copy_from_slice(&head[1..9]);
    let len = u64::from_le_bytes(len_bytes);
    let Some(end) = usize::try_from(len)
        .ok()
        .and_then(|l| (i + 9).checked_add(l))
        .filter(|&e| e <= raw.len())
    else {
        return Err(format!(
            "record at {i} of the chunk's bytes overruns the chunk"
        ));
    };
    Ok(Some((opcode, i + 9..end)))
}

/// The records of decompressed chunk data, parsed one by one; stops after
/// the first error.
pub(crate) fn chunk_records(raw: &[u8]) -> impl Iterator<Item = Result<Record<'_>, String>> {
    let mut i = 0usize;
    let mut failed = false;
    std::iter::from_fn(move || {
        if failed {
            return None;
        }
        match framed_at(raw, i) {
            Ok(None) => None,
            Ok(Some((opcode, body))) => {
                let start = i;
                i = body.end;
                match parse_record_checked(opcode, &raw[body]) {
                    Ok(r) => Some(Ok(r)),
                    Err(e) => {
                        failed = true;
                        Some(Err(format!("record at {start} of the chunk's bytes: {e}")))
                    }
                }
            }
            Err(e) => {
                failed = true;
                Some(Err(e))
            }
        }
    })
}
