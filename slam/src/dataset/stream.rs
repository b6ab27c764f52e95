//! Frames over a byte stream (pipe, socket): how a live process feeds frames to a reader.
//!
//! The stream is `STREAM_MAGIC` (8 bytes), the header JSON length as u64 little-endian, the header
//! JSON (exactly the content of `header.json`, `record_layout` included), then one record per frame in
//! the same format as `frames.bin`.

use std::io::{ErrorKind, Read, Write};

use super::header_file::{header_from_json, header_to_json};
use super::layout::RecordCodec;
use super::{DatasetError, DatasetHeader, Frame, FrameOrder, RecordLayout};

/// The first 8 bytes of a frame stream.
pub const STREAM_MAGIC: [u8; 8] = *b"ECHOSLM1";
/// Largest header JSON a decoder accepts, in bytes.
pub const MAX_STREAM_HEADER_BYTES: u64 = 64 << 20;

const STREAM: &str = "<stream>";

fn stream_io(e: std::io::Error) -> DatasetError {
    DatasetError::Io {
        path: STREAM.to_string(),
        source: e,
    }
}

fn stream_invalid(message: impl Into<String>) -> DatasetError {
    DatasetError::Invalid {
        path: STREAM.to_string(),
        message: message.into(),
    }
}

/// Writes frames to a stream; each frame is validated like [`super::DatasetWriter::append`] and flushed.
#[derive(Debug)]
pub struct FrameEncoder<W: Write> {
    writer: W,
    codec: RecordCodec,
    frame_order: FrameOrder,
    record: Vec<u8>,
}

impl<W: Write> FrameEncoder<W> {
    /// Writes the stream header (magic, length, header JSON) and flushes. A stream carries its records
    /// uncompressed: a compressed header's `storage.zstd_chunk_frames` becomes 0 in the stream header.
    pub fn new(mut writer: W, header: &DatasetHeader) -> Result<Self, DatasetError> {
        header.validate()?;
        let mut header = header.clone();
        header.storage.zstd_chunk_frames = 0;
        let codec = RecordCodec::new(header)
            .map_err(|(field, message)| stream_invalid(format!("field `{field}`: {message}")))?;
        let json = header_to_json(&codec)
            .map_err(|e| stream_invalid(format!("cannot serialise header: {e}")))?;
        writer.write_all(&STREAM_MAGIC).map_err(stream_io)?;
        writer
            .write_all(&(json.len() as u64).to_le_bytes())
            .map_err(stream_io)?;
        writer.write_all(json.as_bytes()).map_err(stream_io)?;
        writer.flush().map_err(stream_io)?;
        Ok(Self {
            writer,
            codec,
            frame_order: FrameOrder::default(),
            record: Vec::new(),
        })
    }

    /// Validates and writes one frame's record, then flushes.
    pub fn encode(&mut self, frame: &Frame) -> Result<(), DatasetError> {
        self.frame_order.check(frame)?;
        self.codec.encode(frame, &mut self.record)?;
        self.writer
            .write_all(&self.record)
            .and_then(|_| self.writer.flush())
            .map_err(stream_io)?;
        self.frame_order.advance(frame);
        Ok(())
    }

    /// Frames written so far.
    pub fn len(&self) -> u64 {
        self.frame_order.count()
    }

    /// True before the first frame.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The underlying writer.
    pub fn into_inner(self) -> W {
        self.writer
    }
}

/// Reads frames from a stream written by [`FrameEncoder`] (or any program writing the same bytes).
#[derive(Debug)]
pub struct FrameDecoder<R: Read> {
    reader: R,
    codec: RecordCodec,
    next_index: u64,
    record: Vec<u8>,
    failed: bool,
}

/// Reads as many bytes as are available up to `buf.len()`; returns how many (less only at end of stream).
fn read_full(reader: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match reader.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

impl<R: Read> FrameDecoder<R> {
    /// Reads and validates the stream header.
    pub fn new(mut reader: R) -> Result<Self, DatasetError> {
        let mut magic = [0u8; 8];
        let n = read_full(&mut reader, &mut magic).map_err(stream_io)?;
        if n < 8 || magic != STREAM_MAGIC {
            return Err(stream_invalid(format!(
                "does not start with the frame-stream magic {:?}",
                String::from_utf8_lossy(&STREAM_MAGIC)
            )));
        }
        let mut len = [0u8; 8];
        if read_full(&mut reader, &mut len).map_err(stream_io)? < 8 {
            return Err(stream_invalid("ended inside the header length"));
        }
        let len = u64::from_le_bytes(len);
        if len > MAX_STREAM_HEADER_BYTES {
            return Err(stream_invalid(format!(
                "header length {len} bytes exceeds the limit of {MAX_STREAM_HEADER_BYTES}"
            )));
        }
        // The limit above keeps this conversion and allocation bounded.
        let mut json = vec![0u8; len as usize];
        if read_full(&mut reader, &mut json).map_err(stream_io)? < json.len() {
            return Err(stream_invalid("ended inside the header JSON"));
        }
        let text = String::from_utf8(json)
            .map_err(|e| stream_invalid(format!("header is not UTF-8: {e}")))?;
        let codec = header_from_json(&text, STREAM)?;
        if codec.header.storage.compressed() {
            return Err(stream_invalid(
                "field `storage.zstd_chunk_frames`: a stream carries its records uncompressed (must be 0)",
            ));
        }
        let record = vec![0u8; codec.record_bytes()];
        Ok(Self {
            reader,
            codec,
            next_index: 0,
            record,
            failed: false,
        })
    }

    /// The stream's header.
    pub fn header(&self) -> &DatasetHeader {
        &self.codec.header
    }

    /// The stream's record layout.
    pub fn layout(&self) -> &RecordLayout {
        &self.codec.layout
    }

    /// The next frame; `Ok(None)` at a clean end of stream (between records). A stream that ends inside
    /// a record is an error saying how many bytes of which frame arrived.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, DatasetError> {
        if self.failed {
            return Ok(None);
        }
        let n = read_full(&mut self.reader, &mut self.record).map_err(|e| {
            self.failed = true;
            stream_io(e)
        })?;
        if n == 0 {
            return Ok(None);
        }
        if n < self.record.len() {
            self.failed = true;
            return Err(DatasetError::BadFrame {
                index: self.next_index,
                message: format!(
                    "stream ended {n} bytes into a {}-byte record (interrupted write)",
                    self.record.len()
                ),
            });
        }
        match self.codec.decode(&self.record, self.next_index) {
            Ok(frame) => {
                self.next_index += 1;
                Ok(Some(frame))
            }
            Err(e) => {
                self.failed = true;
                Err(e)
            }
        }
    }
}

impl<R: Read> Iterator for FrameDecoder<R> {
    type Item = Result<Frame, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_frame().transpose()
    }
}
