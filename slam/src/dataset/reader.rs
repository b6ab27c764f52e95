//! Reading a dataset back: opening and checking the header, the records (plain or zstd) streamed frame
//! by frame and checked against the chunk checksums; a whole dataset in memory for the batch paths.

use super::*;

/// Reads a dataset directory; another process may be appending to it at the same time (see
/// [`refresh`](Self::refresh)).
#[derive(Debug)]
pub struct DatasetReader {
    frames_path: PathBuf,
    codec: RecordCodec,
    file: Mutex<File>,
    len: u64,
    truncated_bytes: u64,
    /// The zstd chunks of a compressed dataset, in order (empty for `frames.bin`).
    chunks: Vec<Chunk>,
    /// `closed.json`, when the writer finished (checked against the records at `open`).
    closed: Option<ClosedDataset>,
}

impl DatasetReader {
    /// Opens the dataset in `dir`: parses and validates `header.json` (format, version, every field, and
    /// that `record_layout` matches the sensors and mounts) and counts the whole records of `frames.bin`
    /// (or the whole chunks of `frames.zst`).
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, DatasetError> {
        let dir = dir.as_ref();
        let header_path = dir.join(HEADER_FILE);
        let text =
            echoslam_numerics::input::read_to_string(&header_path).map_err(|e| DatasetError::io(&header_path, e))?;
        let codec = header_from_json(&text, &header_path.display().to_string())?;
        let frames_path = dir.join(frames_file(&codec.header));
        let file = File::open(&frames_path).map_err(|e| DatasetError::io(&frames_path, e))?;
        let closed_path = dir.join(CLOSED_FILE);
        let closed = match fs::read_to_string(&closed_path) {
            Ok(text) => Some(
                serde_json::from_str::<ClosedDataset>(&text)
                    .map_err(|e| DatasetError::invalid(&closed_path, format!("not a closing record: {e}")))?,
            ),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(DatasetError::io(&closed_path, e)),
        };
        let mut reader = Self {
            frames_path,
            codec,
            file: Mutex::new(file),
            len: 0,
            truncated_bytes: 0,
            chunks: Vec::new(),
            closed,
        };
        reader.refresh()?;
        if let Some(closed) = &reader.closed {
            let expected_chunks = closed.frames.div_ceil(closed.chunk_frames.max(1));
            if closed.chunk_frames == 0 || closed.crc32.len() as u64 != expected_chunks {
                return Err(DatasetError::invalid(
                    &closed_path,
                    format!(
                        "{} checksums of {} frames each for {} frames: the closing record is damaged",
                        closed.crc32.len(),
                        closed.chunk_frames,
                        closed.frames
                    ),
                ));
            }
            if closed.frames != reader.len || reader.truncated_bytes != 0 {
                return Err(DatasetError::invalid(
                    &reader.frames_path,
                    format!(
                        "holds {} whole frames and {} bytes more, but {CLOSED_FILE} says {} frames were written: \
                         the records changed after the dataset was closed",
                        reader.len, reader.truncated_bytes, closed.frames
                    ),
                ));
            }
        }
        Ok(reader)
    }

    /// The closing record, when the writer finished.
    pub fn closed(&self) -> Option<&ClosedDataset> {
        self.closed.as_ref()
    }

    /// The user-facing note about a dataset its writer never closed (interrupted, or still writing).
    pub fn unfinished_notice(&self) -> Option<String> {
        self.closed.is_none().then(|| {
            format!(
                "dataset was not closed (no {CLOSED_FILE}: its writer was interrupted or is still writing); \
                 its {} whole frames are read unchecked",
                self.len
            )
        })
    }

    /// Re-reads the size of `frames.bin` (a writer may have appended; for `frames.zst`, the chunks after
    /// the last one known) and returns the number of whole records.
    pub fn refresh(&mut self) -> Result<u64, DatasetError> {
        if self.codec.header.storage.compressed() {
            let (offset, first) = self.chunks.last().map_or((0, 0), |c| (c.end(), c.first_record + c.records));
            let file = self.file.get_mut().map_err(|_| DatasetError::invalid(&self.frames_path, "file handle lock poisoned"))?;
            let scan = chunks::scan(
                file,
                &self.frames_path,
                offset,
                first,
                self.codec.record_bytes() as u64,
                self.codec.header.storage.zstd_chunk_frames,
            )?;
            self.chunks.extend(scan.chunks);
            self.len = self.chunks.last().map_or(0, |c| c.first_record + c.records);
            self.truncated_bytes = scan.trailing_bytes;
            return Ok(self.len);
        }
        let size = fs::metadata(&self.frames_path)
            .map_err(|e| DatasetError::io(&self.frames_path, e))?
            .len();
        let record = self.codec.record_bytes() as u64;
        self.len = size / record;
        self.truncated_bytes = size % record;
        Ok(self.len)
    }

    /// The header.
    pub fn header(&self) -> &DatasetHeader {
        &self.codec.header
    }

    /// The record layout.
    pub fn layout(&self) -> &RecordLayout {
        &self.codec.layout
    }

    /// Number of whole records (as of the last `open` / `refresh`).
    pub fn len(&self) -> u64 {
        self.len
    }

    /// True when there is no whole record.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bytes of a trailing partial record or chunk (an interrupted write), which readers ignore.
    pub fn truncated_bytes(&self) -> u64 {
        self.truncated_bytes
    }

    /// The user-facing note about a trailing partial record, when there is one.
    pub fn truncation_notice(&self) -> Option<String> {
        (self.truncated_bytes > 0).then(|| {
            format!(
                "dataset has {} whole frames; a trailing partial {} of {} bytes (interrupted write) is ignored",
                self.len,
                if self.chunks.is_empty() && !self.codec.header.storage.compressed() { "frame" } else { "chunk" },
                self.truncated_bytes
            )
        })
    }

    /// Frame `i` (0-based), validated. A single frame is not checked against `closed.json` (its checksum
    /// covers 256 records); [`frames`](Self::frames) and [`read_all`](Self::read_all) check every chunk.
    pub fn frame(&self, i: u64) -> Result<Frame, DatasetError> {
        self.frame_through(i, &mut None)
    }

    /// The frames at `indices` (each below [`len`](Self::len)), one at a time and validated like
    /// [`frame`](Self::frame): a chunk is decompressed once for the run of indices that fall in it, so
    /// picking frames spread along a run costs no more than reading their chunks.
    pub fn frames_at<'a>(&'a self, indices: impl IntoIterator<Item = u64> + 'a) -> impl Iterator<Item = Result<Frame, DatasetError>> + 'a {
        let mut last_chunk = None;
        indices.into_iter().map(move |i| self.frame_through(i, &mut last_chunk))
    }

    /// Frame `i`, with the last chunk decompressed (its index and records) kept in `last_chunk`.
    fn frame_through(&self, i: u64, last_chunk: &mut Option<(usize, Vec<u8>)>) -> Result<Frame, DatasetError> {
        if i >= self.len {
            return Err(DatasetError::invalid(
                &self.frames_path,
                format!(
                    "frame {i} requested, but the dataset has {} whole frames",
                    self.len
                ),
            ));
        }
        let record = self.codec.record_bytes();
        let mut file = self
            .file
            .lock()
            .map_err(|_| DatasetError::invalid(&self.frames_path, "file handle lock poisoned"))?;
        if !self.chunks.is_empty() {
            let c = self.chunks.partition_point(|c| c.first_record + c.records <= i);
            let chunk = &self.chunks[c];
            if last_chunk.as_ref().is_none_or(|(held, _)| *held != c) {
                *last_chunk = Some((c, chunks::read_chunk(&mut file, &self.frames_path, chunk, record as u64)?));
            }
            drop(file);
            let records = &last_chunk.as_ref().expect("chunk just read").1;
            let start = (i - chunk.first_record) as usize * record;
            return self.codec.decode(&records[start..start + record], i);
        }
        let mut bytes = vec![0u8; record];
        file.seek(SeekFrom::Start(i * record as u64))
            .and_then(|_| file.read_exact(&mut bytes))
            .map_err(|e| DatasetError::io(&self.frames_path, e))?;
        drop(file);
        self.codec.decode(&bytes, i)
    }

    /// All whole frames in order, read sequentially through a buffer of their own.
    pub fn frames(&self) -> Frames<'_> {
        let compressed = self.codec.header.storage.compressed();
        let file = File::open(&self.frames_path)
            .map(|f| match compressed {
                false => RecordSource::Plain(BufReader::with_capacity(1 << 20, f)),
                true => RecordSource::Chunks { file: f, chunk: 0, records: Vec::new(), position: 0 },
            })
            .map_err(|e| DatasetError::io(&self.frames_path, e));
        Frames {
            reader: self,
            file: Some(file),
            next: 0,
            record: vec![0u8; self.codec.record_bytes()],
            chunk_crc: crc32fast::Hasher::new(),
        }
    }

    /// The whole dataset (all whole frames) in memory.
    pub fn read_all(&self) -> Result<Dataset, DatasetError> {
        let frames = self.frames().collect::<Result<Vec<_>, _>>()?;
        Ok(Dataset {
            header: self.codec.header.clone(),
            frames,
        })
    }
}

/// Iterator over the frames of a [`DatasetReader`]; stops after the first error.
pub struct Frames<'a> {
    reader: &'a DatasetReader,
    file: Option<Result<RecordSource, DatasetError>>,
    next: u64,
    record: Vec<u8>,
    /// CRC-32 of the current chunk's records so far (checked against `closed.json` at its end).
    chunk_crc: crc32fast::Hasher,
}

impl Iterator for Frames<'_> {
    type Item = Result<Frame, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.reader.len {
            return None;
        }
        let file = match self.file.take()? {
            Ok(f) => f,
            Err(e) => return Some(Err(e)),
        };
        let mut file = file;
        if let Err(e) = file.read_record(self.reader, &mut self.record) {
            return Some(Err(e));
        }
        if let Some(closed) = &self.reader.closed {
            self.chunk_crc.update(&self.record);
            let read = self.next + 1;
            if read % closed.chunk_frames == 0 || read == closed.frames {
                let chunk = (self.next / closed.chunk_frames) as usize;
                let found = std::mem::replace(&mut self.chunk_crc, crc32fast::Hasher::new()).finalize();
                if found != closed.crc32[chunk] {
                    let first = chunk as u64 * closed.chunk_frames;
                    return Some(Err(DatasetError::invalid(
                        &self.reader.frames_path,
                        format!(
                            "frames {first}–{}: checksum {found:08x}, {CLOSED_FILE} says {:08x}: the records changed \
                             after they were written",
                            self.next, closed.crc32[chunk]
                        ),
                    )));
                }
            }
        }
        let result = self.reader.codec.decode(&self.record, self.next);
        if result.is_ok() {
            self.file = Some(Ok(file));
            self.next += 1;
        }
        Some(result)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = usize::try_from(self.reader.len.saturating_sub(self.next)).unwrap_or(usize::MAX);
        (0, Some(left))
    }
}

/// Where [`Frames`] reads its records from.
pub(super) enum RecordSource {
    Plain(BufReader<File>),
    /// The chunks of `frames.zst`: the index of the next chunk, and the current one's records with the
    /// byte position of the next record in them.
    Chunks { file: File, chunk: usize, records: Vec<u8>, position: usize },
}

impl RecordSource {
    /// Reads the next record into `out` (one record long).
    fn read_record(&mut self, reader: &DatasetReader, out: &mut [u8]) -> Result<(), DatasetError> {
        match self {
            RecordSource::Plain(file) => file.read_exact(out).map_err(|e| DatasetError::io(&reader.frames_path, e)),
            RecordSource::Chunks { file, chunk, records, position } => {
                if *position >= records.len() {
                    let next = reader.chunks.get(*chunk).ok_or_else(|| {
                        DatasetError::invalid(&reader.frames_path, "fewer chunks than frames (file changed while reading)")
                    })?;
                    *records = chunks::read_chunk(file, &reader.frames_path, next, out.len() as u64)?;
                    *chunk += 1;
                    *position = 0;
                }
                out.copy_from_slice(&records[*position..*position + out.len()]);
                *position += out.len();
                Ok(())
            }
        }
    }
}

impl Dataset {
    /// Reads the dataset in `dir` (whole frames only; use [`DatasetReader`] to learn of a partial one).
    pub fn load(dir: impl AsRef<Path>) -> Result<Self, DatasetError> {
        DatasetReader::open(dir)?.read_all()
    }

    /// Writes the dataset to `dir`; refuses a directory that already holds a dataset.
    pub fn save(&self, dir: impl AsRef<Path>) -> Result<(), DatasetError> {
        let mut w = DatasetWriter::create(dir, &self.header)?;
        self.frames.iter().try_for_each(|f| w.append(f))?;
        w.finish().map(|_| ())
    }

    /// Writes the dataset to `dir`, replacing a dataset already there.
    pub fn save_overwrite(&self, dir: impl AsRef<Path>) -> Result<(), DatasetError> {
        let mut w = DatasetWriter::create_overwrite(dir, &self.header)?;
        self.frames.iter().try_for_each(|f| w.append(f))?;
        w.finish().map(|_| ())
    }

    /// Ground-truth poses with their times, for the frames that have one.
    pub fn ground_truth(&self) -> Vec<crate::eval::StampedPose2> {
        self.frames
            .iter()
            .filter_map(|f| {
                f.ground_truth.map(|pose| crate::eval::StampedPose2 {
                    time_s: f.time_s,
                    pose,
                })
            })
            .collect()
    }
}
