//! A structural check of an MCAP file's records before the `mcap` crate parses them.
//!
//! `mcap` 0.26 sizes a string's buffer from its 32-bit length prefix before reading it, so a
//! corrupt prefix inside a small record asks for up to 4 GiB and aborts the process (an
//! allocation failure cannot be caught). This walk reads each top-level record's opcode and
//! length (the length is bounded by [`MAX_RECORD_BYTES`] before the body is read) and checks
//! every length-prefixed string, string map and byte field of the record kinds that have them
//! against the bytes that remain in the record. Records inside chunks are covered by the chunk
//! CRC, which the reader verifies before it parses them; so a chunk must carry one.
//!
//! Layouts follow the MCAP specification (<https://mcap.dev/spec>): little-endian integers,
//! strings as `u32` length + UTF-8 bytes, maps as `u32` byte length + entries.

use super::DatasetError;
use std::io::Read;
use std::path::Path;

/// The largest record (or chunk, compressed or not) a reader accepts, bytes: 30 times the
/// chunk size, and room for a cloud of a million points.
pub const MAX_RECORD_BYTES: usize = 32 << 20;

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// The fields of one record, consumed front to back.
struct Fields<'a> {
    body: &'a [u8],
    record: usize,
    opcode: u8,
}

impl<'a> Fields<'a> {
    fn fail(&self, field: &str, message: String) -> String {
        format!(
            "record {} (opcode {:#04x}) field `{field}`: {message}; the file is corrupt or not MCAP",
            self.record, self.opcode
        )
    }

    fn take(&mut self, field: &str, n: usize) -> Result<&'a [u8], String> {
        if n > self.body.len() {
            return Err(self.fail(
                field,
                format!(
                    "needs {n} bytes, only {} remain in the record",
                    self.body.len()
                ),
            ));
        }
        let (head, rest) = self.body.split_at(n);
        self.body = rest;
        Ok(head)
    }

    fn u32(&mut self, field: &str) -> Result<u32, String> {
        let b = self.take(field, 4)?;
        Ok(u32::from_le_bytes(b.try_into().expect("4 bytes")))
    }

    fn skip(&mut self, field: &str, n: usize) -> Result<(), String> {
        self.take(field, n).map(drop)
    }

    fn string(&mut self, field: &str) -> Result<(), String> {
        let n = self.u32(field)? as usize;
        let bytes = self.take(field, n)?;
        std::str::from_utf8(bytes)
            .map(drop)
            .map_err(|_| self.fail(field, "not UTF-8".into()))
    }

    /// A map of strings to strings: its byte length, then (key, value) pairs filling it.
    fn string_map(&mut self, field: &str) -> Result<(), String> {
        let n = self.u32(field)? as usize;
        let inner = self.take(field, n)?;
        let mut map = Fields {
            body: inner,
            record: self.record,
            opcode: self.opcode,
        };
        while !map.body.is_empty() {
            map.string(field)?;
            map.string(field)?;
        }
        Ok(())
    }

    /// A map or array of fixed-size entries: only its byte length is checked.
    fn sized_map(&mut self, field: &str) -> Result<(), String> {
        let n = self.u32(field)? as usize;
        self.skip(field, n)
    }
}

/// Checks one record body by its opcode.
fn check_body(fields: &mut Fields) -> Result<(), String> {
    match fields.opcode {
        // Header: profile, library.
        0x01 => {
            fields.string("profile")?;
            fields.string("library")
        }
        // Schema: id, name, encoding (data is checked by the crate).
        0x03 => {
            fields.skip("id", 2)?;
            fields.string("name")?;
            fields.string("encoding")
        }
        // Channel: id, schema id, topic, message encoding, metadata.
        0x04 => {
            fields.skip("id", 4)?;
            fields.string("topic")?;
            fields.string("message_encoding")?;
            fields.string_map("metadata")
        }
        // Chunk: start, end, uncompressed size, CRC, compression.
        0x06 => {
            fields.skip("message_times", 16)?;
            let size = fields.take("uncompressed_size", 8)?;
            let size = u64::from_le_bytes(size.try_into().expect("8 bytes"));
            if size > MAX_RECORD_BYTES as u64 {
                return Err(fields.fail(
                    "uncompressed_size",
                    format!("{size} bytes, over the limit of {MAX_RECORD_BYTES}"),
                ));
            }
            if fields.u32("uncompressed_crc")? == 0 {
                return Err(fields.fail(
                    "uncompressed_crc",
                    "0 (no CRC): a dataset's chunks carry one, so their records can be trusted"
                        .into(),
                ));
            }
            fields.string("compression")
        }
        // Message index: channel id, then (time, offset) pairs.
        0x07 => {
            fields.skip("channel_id", 2)?;
            fields.sized_map("records")
        }
        // Chunk index: times, offset, length, message index offsets, index length, compression.
        0x08 => {
            fields.skip("chunk_position", 32)?;
            fields.sized_map("message_index_offsets")?;
            fields.skip("message_index_length", 8)?;
            fields.string("compression")
        }
        // Attachment: times, name, media type (data is checked by the crate).
        0x09 => {
            fields.skip("times", 16)?;
            fields.string("name")?;
            fields.string("media_type")
        }
        // Attachment index: offset, length, times, data size, name, media type.
        0x0a => {
            fields.skip("position", 40)?;
            fields.string("name")?;
            fields.string("media_type")
        }
        // Statistics: counts, times, then the per-channel message counts.
        0x0b => {
            fields.skip("counts", 42)?;
            fields.sized_map("channel_message_counts")
        }
        // Metadata: name, map.
        0x0c => {
            fields.string("name")?;
            fields.string_map("metadata")
        }
        // Metadata index: offset, length, name.
        0x0d => {
            fields.skip("position", 16)?;
            fields.string("name")
        }
        _ => Ok(()),
    }
}

/// Walks the records of an MCAP stream up to its footer (module docs). An error names the
/// record, its opcode and the field; a stream that ends early is left to the reader.
pub fn check_records(mut reader: impl Read, path: &Path) -> Result<(), DatasetError> {
    let invalid = |message: String| DatasetError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let io = |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut magic = [0u8; 8];
    if read_full(&mut reader, &mut magic).map_err(io)? < 8 || &magic != MAGIC {
        return Err(invalid("does not start with the MCAP magic bytes".into()));
    }
    let mut body = Vec::new();
    for record in 0.. {
        let mut head = [0u8; 9];
        if read_full(&mut reader, &mut head).map_err(io)? < 9 {
            return Ok(());
        }
        let opcode = head[0];
        let length = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
        if length > MAX_RECORD_BYTES as u64 {
            return Err(invalid(format!(
                "record {record} (opcode {opcode:#04x}) claims {length} bytes, over the limit of \
                 {MAX_RECORD_BYTES}; the file is corrupt"
            )));
        }
        body.resize(length as usize, 0);
        if read_full(&mut reader, &mut body).map_err(io)? < body.len() {
            return Ok(());
        }
        let mut fields = Fields {
            body: &body,
            record,
            opcode,
        };
        check_body(&mut fields).map_err(invalid)?;
        if opcode == 0x02 {
            return Ok(());
        }
    }
    Ok(())
}

/// Reads until `buf` is full or the stream ends; returns the bytes read.
fn read_full(reader: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match reader.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}
