//! MCAP record framing without the `mcap` crate's copying readers: walks `opcode u8, length
//! u64, body` records in a mapped file or a decompressed chunk, parses chunk and message
//! headers in place, and decompresses chunks (whole, or as much as a cut-off one still gives).

use super::ChunkFault;
use std::io::Read;

pub(crate) const OP_HEADER: u8 = 0x01;
pub(crate) const OP_FOOTER: u8 = 0x02;
pub(crate) const OP_SCHEMA: u8 = 0x03;
pub(crate) const OP_CHANNEL: u8 = 0x04;
pub(crate) const OP_MESSAGE: u8 = 0x05;
pub(crate) const OP_CHUNK: u8 = 0x06;
pub(crate) const OP_DATA_END: u8 = 0x0F;

/// Largest decompressed chunk accepted (a bad header must not make us allocate terabytes).
pub(crate) const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// One record: its opcode, body, and where the record starts in the buffer walked.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RawRecord<'a> {
    pub offset: usize,
    pub opcode: u8,
    pub body: &'a [u8],
}

/// The outcome of reading the record at some position.
pub(crate) enum Next<'a> {
    Record(RawRecord<'a>),
    /// The buffer ends exactly here.
    End,
    /// A record starts here but the buffer ends inside it; `body` is what is there.
    Truncated {
        opcode: Option<u8>,
        body: &'a [u8],
    },
}

/// Reads the record at `pos` of `buf`.
pub(crate) fn next_record(buf: &[u8], pos: usize) -> Next<'_> {
    let rest = buf.get(pos..).unwrap_or(&[]);
    if rest.is_empty() {
        return Next::End;
    }
    if rest.len() < 9 {
        return Next::Truncated {
            opcode: Some(rest[0]),
            body: &[],
        };
    }
    let opcode = rest[0];
    let len = u64::from_le_bytes(le8(&rest[1..9]));
    let avail = (rest.len() - 9) as u64;
    if len > avail {
        return Next::Truncated {
            opcode: Some(opcode),
            body: &rest[9..],
        };
    }
    Next::Record(RawRecord {
        offset: pos,
        opcode,
        body: &rest[9..9 + len as usize],
    })
}

fn le8(b: &[u8]) -> [u8; 8] {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    a
}

fn le4(b: &[u8]) -> [u8; 4] {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[..4]);
    a
}

/// Little-endian reads that fail (`None`) instead of running past the slice.
struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let s = self.buf.get(self.pos..end)?;
        self.pos = end;
        Some(s)
    }
    fn u16(&mut self) -> Option<u16> {
        self.take(2).map(|b| u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self) -> Option<u32> {
        self.take(4).map(|b| u32::from_le_bytes(le4(b)))
    }
    fn u64(&mut self) -> Option<u64> {
        self.take(8).map(|b| u64::from_le_bytes(le8(b)))
    }
    fn string(&mut self) -> Option<&'a str> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.take(n)?).ok()
    }
}

/// The fixed part of a Message record and where its payload lies in the walked buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct MsgRef {
    pub log_time: u64,
    pub publish_time: u64,
    pub sequence: u32,
    pub channel_id: u16,
    /// Payload range in the buffer the record was read from.
    pub start: usize,
    pub end: usize,
}

/// Parses a Message record found at `rec` (its body lies in the same buffer).
pub(crate) fn parse_message(rec: &RawRecord<'_>) -> Option<MsgRef> {
    let mut c = Cursor {
        buf: rec.body,
        pos: 0,
    };
    let channel_id = c.u16()?;
    let sequence = c.u32()?;
    let log_time = c.u64()?;
    let publish_time = c.u64()?;
    let start = rec.offset + 9 + c.pos;
    Some(MsgRef {
        log_time,
        publish_time,
        sequence,
        channel_id,
        start,
        end: rec.offset + 9 + rec.body.len(),
    })
}

/// A chunk record's header and its (possibly cut-off) compressed records.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ChunkHead<'a> {
    pub start_time: u64,
    pub uncompressed_size: u64,
    pub uncompressed_crc: u32,
    pub compression: &'a str,
    pub compressed_size: u64,
    /// The compressed bytes present (shorter than `compressed_size` when cut off).
    pub data: &'a [u8],
}

impl ChunkHead<'_> {
    /// Whether all `compressed_size` bytes are present.
    pub fn complete(&self) -> bool {
        self.data.len() as u64 == self.compressed_size
    }
}

/// Parses a chunk body. A cut-off body (from a truncated record) gives a head whose `data`
/// is short; a body too short for the header itself is `None`.
pub(crate) fn parse_chunk(body: &[u8]) -> Option<ChunkHead<'_>> {
    let mut c = Cursor { buf: body, pos: 0 };
    let start_time = c.u64()?;
    let _end_time = c.u64()?;
    let uncompressed_size = c.u64()?;
    let uncompressed_crc = c.u32()?;
    let compression = c.string()?;
    let compressed_size = c.u64()?;
    let rest = &body[c.pos..];
    let n = rest
        .len()
        .min(usize::try_from(compressed_size).unwrap_or(usize::MAX));
    Some(ChunkHead {
        start_time,
        uncompressed_size,
        uncompressed_crc,
        compression,
        compressed_size,
        data: &rest[..n],
    })
}

/// Reusable decompression state (a zstd context is worth keeping between chunks).
pub(crate) struct Decompressor {
    zstd: Option<zstd::bulk::Decompressor<'static>>,
}

impl Decompressor {
    pub fn new() -> Self {
        Self { zstd: None }
    }

    /// Decompresses a complete chunk into `out` (cleared first) and checks size and CRC.
    pub fn decompress(
        &mut self,
        head: &ChunkHead<'_>,
        out: &mut Vec<u8>,
    ) -> Result<(), ChunkFault> {
        if !head.complete() {
            return Err(ChunkFault::Truncated);
        }
        if head.uncompressed_size > MAX_CHUNK_BYTES {
            return Err(ChunkFault::TooLarge(head.uncompressed_size));
        }
        let size = head.uncompressed_size as usize;
        out.clear();
        match head.compression {
            "" => out.extend_from_slice(head.data),
            "zstd" => {
                let dec = match &mut self.zstd {
                    Some(d) => d,
                    None => {
                        let d =
                            zstd::bulk::Decompressor::new().map_err(|_| ChunkFault::Decompress)?;
                        self.zstd.insert(d)
                    }
                };
                out.reserve(size);
                dec.decompress_to_buffer(head.data, out)
                    .map_err(|_| ChunkFault::Decompress)?;
            }
            "lz4" => {
                // Reserved, not filled: memory follows what the frame really holds, so a 4 KB
                // chunk that claims 570 MB costs 4 KB (a zero-filled buffer of the claimed size
                // was the bag_reader fuzz target's slow unit). One byte past the claim means
                // the header lied about the size. LZ4 cannot expand more than 255:1, so an
                // honest header never needs more than this reservation.
                out.reserve(size.min(head.data.len().saturating_mul(256)));
                let dec = lz4::Decoder::new(head.data).map_err(|_| ChunkFault::Decompress)?;
                dec.take(head.uncompressed_size + 1)
                    .read_to_end(out)
                    .map_err(|_| ChunkFault::Decompress)?;
            }
            other => return Err(ChunkFault::Compression(other.to_string())),
        }
        if out.len() != size {
            return Err(ChunkFault::SizeMismatch {
                declared: head.uncompressed_size,
                actual: out.len() as u64,
            });
        }
        check_crc(head.uncompressed_crc, out)
    }
}

/// Checks a chunk CRC; 0 means "not computed" in MCAP.
pub(crate) fn check_crc(stored: u32, data: &[u8]) -> Result<(), ChunkFault> {
    if stored == 0 {
        return Ok(());
    }
    let computed = crc32fast::hash(data);
    if computed == stored {
        Ok(())
    } else {
        Err(ChunkFault::Crc { stored, computed })
    }
}

/// Decompresses as much of a (cut-off or damaged) chunk as its bytes give, for recovery.
/// The result holds whole records and possibly a torn one at the end.
pub(crate) fn salvage(head: &ChunkHead<'_>) -> Vec<u8> {
    let cap = head.uncompressed_size.min(MAX_CHUNK_BYTES);
    let mut out = Vec::new();
    match head.compression {
        "" => out.extend_from_slice(&head.data[..head.data.len().min(cap as usize)]),
        "zstd" => {
            if let Ok(dec) = zstd::stream::read::Decoder::new(head.data) {
                read_until_error(dec.take(cap), &mut out);
            }
        }
        "lz4" => {
            if let Ok(dec) = lz4::Decoder::new(head.data) {
                read_until_error(dec.take(cap), &mut out);
            }
        }
        _ => {}
    }
    out
}

fn read_until_error(mut r: impl Read, out: &mut Vec<u8>) {
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        match r.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => out.extend_from_slice(&buf[..n]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn lz4_frame(data: &[u8]) -> Vec<u8> {
        let mut enc = lz4::EncoderBuilder::new()
            .build(Vec::new())
            .expect("lz4 encoder");
        enc.write_all(data).expect("compress");
        let (frame, result) = enc.finish();
        result.expect("finish");
        frame
    }

    fn head<'a>(frame: &'a [u8], uncompressed_size: u64) -> ChunkHead<'a> {
        ChunkHead {
            start_time: 0,
            uncompressed_size,
            uncompressed_crc: 0,
            compression: "lz4",
            compressed_size: frame.len() as u64,
            data: frame,
        }
    }

    #[test]
    fn an_lz4_chunk_decompresses_to_its_declared_size_only() {
        let data: Vec<u8> = (0..10_000u32).map(|i| (i % 251) as u8).collect();
        let frame = lz4_frame(&data);
        let mut out = Vec::new();
        let mut dec = Decompressor::new();
        assert!(
            dec.decompress(&head(&frame, data.len() as u64), &mut out)
                .is_ok()
        );
        assert_eq!(out, data);
        // One byte short of the frame, or one byte more: the header lied.
        for declared in [data.len() as u64 - 1, data.len() as u64 + 1] {
            let fault = dec.decompress(&head(&frame, declared), &mut out);
            assert!(
                matches!(fault, Err(ChunkFault::SizeMismatch { .. })),
                "{declared}"
            );
        }
    }

    /// A small frame that claims half a gigabyte must not cost half a gigabyte (the
    /// bag_reader fuzz target's slow unit: 570 MB resident for a 4 KB input).
    #[test]
    fn a_small_lz4_chunk_claiming_a_huge_size_allocates_little() {
        let frame = lz4_frame(&[7u8; 1000]);
        let mut out = Vec::new();
        let fault = Decompressor::new().decompress(&head(&frame, 500 << 20), &mut out);
        assert!(matches!(
            fault,
            Err(ChunkFault::SizeMismatch { actual: 1000, .. })
        ));
        assert!(
            out.capacity() < 1 << 20,
            "reserved {} bytes",
            out.capacity()
        );
    }
}
