//! The records of a compressed dataset (`frames.zst`): one standard zstd frame per chunk of whole records.
//! Chunks are found without decompressing anything, by reading the zstd frame and block headers
//! (RFC 8878, sections 3.1.1 and 3.1.1.2), so opening a dataset costs a few reads per chunk and a reader
//! can seek to any frame.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use super::DatasetError;

/// zstd level of the chunks: the fastest standard level, since the writer compresses on the thread that
/// renders the echoes (level 3 saves a further 5 % of the default run's bytes at half the speed).
pub(crate) const ZSTD_LEVEL: i32 = 1;
/// Largest decompressed chunk a reader accepts, in bytes (guards against a corrupt content size).
pub(crate) const MAX_CHUNK_BYTES: u64 = 1 << 30;
const ZSTD_MAGIC: u32 = 0xFD2F_B528;

/// One zstd frame of `frames.zst` and the records it holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Chunk {
    /// Byte offset of the zstd frame in the file.
    pub offset: u64,
    /// Bytes of the zstd frame.
    pub compressed_bytes: u64,
    /// Index of its first record.
    pub first_record: u64,
    /// Records it holds.
    pub records: u64,
}

impl Chunk {
    pub fn end(&self) -> u64 {
        self.offset + self.compressed_bytes
    }
}

/// What [`scan`] found after the given start: the whole chunks, and the bytes after the last of them
/// (a chunk still being written, or cut short by a crash).
pub(crate) struct Scan {
    pub chunks: Vec<Chunk>,
    pub trailing_bytes: u64,
}

/// A read of `n` bytes at the scan position, or the end of the file first (an incomplete chunk).
enum Bytes<T> {
    Read(T),
    Incomplete,
}

struct Cursor<'a> {
    reader: BufReader<&'a File>,
    position: u64,
    len: u64,
}

impl Cursor<'_> {
    fn bytes<const N: usize>(&mut self) -> std::io::Result<Bytes<[u8; N]>> {
        if self.position + N as u64 > self.len {
            return Ok(Bytes::Incomplete);
        }
        let mut b = [0u8; N];
        self.reader.read_exact(&mut b)?;
        self.position += N as u64;
        Ok(Bytes::Read(b))
    }

    fn skip(&mut self, n: u64) -> std::io::Result<Bytes<()>> {
        if self.position + n > self.len {
            return Ok(Bytes::Incomplete);
        }
        self.reader.seek_relative(n as i64)?;
        self.position += n;
        Ok(Bytes::Read(()))
    }

    fn uint(&mut self, n: usize) -> std::io::Result<Bytes<u64>> {
        let mut value = 0u64;
        for k in 0..n {
            match self.bytes::<1>()? {
                Bytes::Read([b]) => value |= u64::from(b) << (8 * k),
                Bytes::Incomplete => return Ok(Bytes::Incomplete),
            }
        }
        Ok(Bytes::Read(value))
    }
}

/// Unwraps a [`Bytes::Read`], or returns `Ok(None)` (an incomplete frame) from the enclosing function.
macro_rules! read_or_incomplete {
    ($e:expr) => {
        match $e? {
            Bytes::Read(v) => v,
            Bytes::Incomplete => return Ok(None),
        }
    };
}

/// The content size and length of the zstd frame at the cursor, or `None` when the file ends inside it.
fn frame_at(c: &mut Cursor) -> Result<Option<(u64, u64)>, String> {
    let io = |e: std::io::Error| e.to_string();
    let start = c.position;
    let magic = read_or_incomplete!(c.bytes::<4>().map_err(io));
    if u32::from_le_bytes(magic) != ZSTD_MAGIC {
        return Err(format!("byte {start}: not the start of a zstd frame"));
    }
    let [descriptor] = read_or_incomplete!(c.bytes::<1>().map_err(io));
    let single_segment = descriptor & 0x20 != 0;
    if descriptor & 0x08 != 0 {
        return Err(format!("byte {start}: zstd frame header sets its reserved bit"));
    }
    let checksum = descriptor & 0x04 != 0;
    let dictionary_bytes = [0, 1, 2, 4][usize::from(descriptor & 3)];
    let size_bytes = match descriptor >> 6 {
        0 => usize::from(single_segment),
        1 => 2,
        2 => 4,
        _ => 8,
    };
    if !single_segment {
        read_or_incomplete!(c.skip(1).map_err(io));
    }
    read_or_incomplete!(c.skip(dictionary_bytes).map_err(io));
    if size_bytes == 0 {
        return Err(format!("byte {start}: zstd frame does not state its content size"));
    }
    let mut content = read_or_incomplete!(c.uint(size_bytes).map_err(io));
    if size_bytes == 2 {
        content += 256;
    }
    loop {
        let header = read_or_incomplete!(c.uint(3).map_err(io));
        let last = header & 1 != 0;
        let size = header >> 3;
        let skip = match (header >> 1) & 3 {
            0 | 2 => size,
            1 => 1,
            _ => return Err(format!("byte {}: zstd block of the reserved type", c.position - 3)),
        };
        read_or_incomplete!(c.skip(skip).map_err(io));
        if last {
            break;
        }
    }
    if checksum {
        read_or_incomplete!(c.skip(4).map_err(io));
    }
    Ok(Some((content, c.position - start)))
}

/// Finds the whole chunks of `file` from byte `offset` on, the first holding record `first_record`.
/// Every chunk must hold whole records of `record_bytes`, at most `chunk_frames` of them.
pub(crate) fn scan(
    file: &File,
    path: &Path,
    offset: u64,
    first_record: u64,
    record_bytes: u64,
    chunk_frames: u64,
) -> Result<Scan, DatasetError> {
    let invalid = |message: String| DatasetError::Invalid { path: path.display().to_string(), message };
    let len = file.metadata().map_err(|e| DatasetError::io(path, e))?.len();
    let mut reader = BufReader::with_capacity(1 << 12, file);
    reader.seek(SeekFrom::Start(offset)).map_err(|e| DatasetError::io(path, e))?;
    let mut cursor = Cursor { reader, position: offset, len };
    let mut chunks = Vec::new();
    let mut next_record = first_record;
    while cursor.position < len {
        let start = cursor.position;
        let Some((content, compressed_bytes)) = frame_at(&mut cursor).map_err(invalid)? else {
            return Ok(Scan { chunks, trailing_bytes: len - start });
        };
        if content == 0 || content % record_bytes != 0 || content / record_bytes > chunk_frames || content > MAX_CHUNK_BYTES {
            return Err(invalid(format!(
                "byte {start}: a chunk of {content} bytes is not 1–{chunk_frames} records of {record_bytes} bytes"
            )));
        }
        let records = content / record_bytes;
        chunks.push(Chunk { offset: start, compressed_bytes, first_record: next_record, records });
        next_record += records;
    }
    Ok(Scan { chunks, trailing_bytes: 0 })
}

/// The records of `chunk`, decompressed.
pub(crate) fn read_chunk(file: &mut File, path: &Path, chunk: &Chunk, record_bytes: u64) -> Result<Vec<u8>, DatasetError> {
    let mut compressed = vec![0u8; chunk.compressed_bytes as usize];
    file.seek(SeekFrom::Start(chunk.offset))
        .and_then(|_| file.read_exact(&mut compressed))
        .map_err(|e| DatasetError::io(path, e))?;
    let expected = (chunk.records * record_bytes) as usize;
    let records = zstd::bulk::decompress(&compressed, expected).map_err(|e| DatasetError::Invalid {
        path: path.display().to_string(),
        message: format!("the chunk at byte {} (frames {}–{}) does not decompress: {e}", chunk.offset, chunk.first_record, chunk.first_record + chunk.records - 1),
    })?;
    if records.len() != expected {
        return Err(DatasetError::Invalid {
            path: path.display().to_string(),
            message: format!("the chunk at byte {} holds {} bytes, its header says {expected}", chunk.offset, records.len()),
        });
    }
    Ok(records)
}

/// The records of a chunk being written.
#[derive(Debug)]
pub(crate) struct ChunkBuffer {
    records: Vec<u8>,
    count: u64,
    chunk_frames: u64,
}

impl ChunkBuffer {
    pub fn new(chunk_frames: u64) -> Self {
        Self { records: Vec::new(), count: 0, chunk_frames }
    }

    /// Adds a record; returns the compressed chunk when it is full.
    pub fn push(&mut self, record: &[u8]) -> std::io::Result<Option<Vec<u8>>> {
        self.records.extend_from_slice(record);
        self.count += 1;
        if self.count < self.chunk_frames {
            return Ok(None);
        }
        self.flush()
    }

    /// The compressed chunk of the records added since the last one, if any.
    pub fn flush(&mut self) -> std::io::Result<Option<Vec<u8>>> {
        if self.count == 0 {
            return Ok(None);
        }
        let compressed = zstd::bulk::compress(&self.records, ZSTD_LEVEL)?;
        self.records.clear();
        self.count = 0;
        Ok(Some(compressed))
    }
}

#[cfg(test)]
mod tests;
