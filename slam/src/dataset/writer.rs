//! Writing a dataset frame by frame: the header first, records appended and checksummed per chunk,
//! `closed.json` last, each file replaced atomically, so a crash leaves the previous file or a readable
//! prefix; the free disk space is checked against what the run will write.

use super::*;

/// Writes `contents` to `path` atomically: a temporary file in the same directory, fsync, rename,
/// then fsync of the directory (where the platform allows it).
pub(crate) fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), std::io::Error> {
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{file_name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(contents)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result?;
    if let Some(dir) = path.parent() {
        // Directory fsync makes the rename durable on POSIX; not all platforms can open a directory.
        if let Ok(d) = File::open(if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        }) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

/// The file in a dataset directory that holds the records of `header`'s dataset.
pub(super) fn frames_file(header: &DatasetHeader) -> &'static str {
    if header.storage.compressed() {
        COMPRESSED_FRAMES_FILE
    } else {
        FRAMES_FILE
    }
}

/// Bytes free to an unprivileged writer on the disk holding `path`, where the platform tells.
pub(super) fn free_disk_bytes(path: &Path) -> Option<u64> {
    #[cfg(unix)]
    {
        let stat = rustix::fs::statvfs(path).ok()?;
        Some(stat.f_bavail.saturating_mul(stat.f_frsize))
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        None
    }
}

/// Writes a dataset directory frame by frame.
///
/// `create` writes `header.json` atomically and an empty `frames.bin`; each [`append`](Self::append)
/// validates the frame, writes its whole record with one `write_all` and flushes it to the OS, so a
/// crash leaves whole records plus at most one partial record. A compressed dataset (`frames.zst`) is
/// written a whole chunk at a time instead, so a crash loses at most the chunk being filled.
/// [`finish`](Self::finish) writes the last chunk and fsyncs.
#[derive(Debug)]
pub struct DatasetWriter {
    frames_path: PathBuf,
    file: File,
    codec: RecordCodec,
    /// The records of the chunk being filled, for a compressed dataset.
    chunk: Option<ChunkBuffer>,
    frame_order: FrameOrder,
    record: Vec<u8>,
    /// Set when a write failed part-way: later records would be misaligned, so appends are refused.
    poisoned: bool,
    /// CRC-32 of the current chunk's records and of the chunks before it.
    chunk_crc: crc32fast::Hasher,
    crc32: Vec<u32>,
    /// Free disk space an append must leave, bytes, and the setting that asks it (0: not checked).
    disk_reserve: (u64, &'static str),
}

impl DatasetWriter {
    /// Creates a dataset in `dir` (created if missing); refuses a directory that already holds a
    /// `header.json` or `frames.bin`.
    pub fn create(dir: impl AsRef<Path>, header: &DatasetHeader) -> Result<Self, DatasetError> {
        Self::create_impl(dir.as_ref(), header, false)
    }

    /// Like [`create`](Self::create), but replaces an existing dataset in `dir`.
    pub fn create_overwrite(
        dir: impl AsRef<Path>,
        header: &DatasetHeader,
    ) -> Result<Self, DatasetError> {
        Self::create_impl(dir.as_ref(), header, true)
    }

    fn create_impl(
        dir: &Path,
        header: &DatasetHeader,
        overwrite: bool,
    ) -> Result<Self, DatasetError> {
        let header_path = dir.join(HEADER_FILE);
        let frames_path = dir.join(frames_file(header));
        let closed_path = dir.join(CLOSED_FILE);
        let other_frames_path = dir.join(if header.storage.compressed() { FRAMES_FILE } else { COMPRESSED_FRAMES_FILE });
        header.check().map_err(|(field, message)| {
            DatasetError::invalid(&header_path, format!("field `{field}`: {message}"))
        })?;
        let codec = RecordCodec::new(header.clone()).map_err(|(field, message)| {
            DatasetError::invalid(&header_path, format!("field `{field}`: {message}"))
        })?;
        let text = header_to_json(&codec).map_err(|e| {
            DatasetError::invalid(&header_path, format!("cannot serialise header: {e}"))
        })?;
        fs::create_dir_all(dir).map_err(|e| DatasetError::io(dir, e))?;
        if !overwrite {
            for p in [&header_path, &frames_path, &closed_path, &other_frames_path] {
                if p.exists() {
                    return Err(DatasetError::invalid(
                        p,
                        "already exists: the directory holds a dataset (use create_overwrite to replace it)",
                    ));
                }
            }
        } else {
            // Remove the old closing record and records first so a crash never pairs the new header with
            // old records, or new records with the old closing record.
            for p in [&closed_path, &frames_path, &other_frames_path] {
                if p.exists() {
                    fs::remove_file(p).map_err(|e| DatasetError::io(p, e))?;
                }
            }
        }
        write_atomic(&header_path, text.as_bytes())
            .map_err(|e| DatasetError::io(&header_path, e))?;
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&frames_path)
            .map_err(|e| DatasetError::io(&frames_path, e))?;
        let chunk = header.storage.compressed().then(|| ChunkBuffer::new(header.storage.zstd_chunk_frames));
        Ok(Self {
            frames_path,
            file,
            codec,
            chunk,
            frame_order: FrameOrder::default(),
            record: Vec::new(),
            poisoned: false,
            chunk_crc: crc32fast::Hasher::new(),
            crc32: Vec::new(),
            disk_reserve: (0, ""),
        })
    }

    /// Refuses appends that would leave less than `bytes` free on the dataset's disk, naming `setting`
    /// (the config field that asks it) in the error: a run that writes for ever stops before the disk
    /// is full, its frames so far readable. Not checked where free space cannot be read (non-Unix).
    pub fn set_disk_reserve(&mut self, bytes: u64, setting: &'static str) {
        self.disk_reserve = (bytes, setting);
    }

    /// Checks that writing `len` more bytes, the records from frame `first` on, leaves the disk
    /// reserve free.
    fn check_disk_reserve(&self, len: usize, first: u64) -> Result<(), DatasetError> {
        let (reserve, setting) = self.disk_reserve;
        if reserve == 0 || len == 0 {
            return Ok(());
        }
        let Some(free) = free_disk_bytes(&self.frames_path) else { return Ok(()) };
        if free >= reserve.saturating_add(len as u64) {
            return Ok(());
        }
        let gb = |b: u64| b as f64 / 1e9;
        Err(DatasetError::invalid(
            &self.frames_path,
            format!(
                "the disk has {:.2} GB free, less than the {:.2} GB reserve `{setting}` keeps free: frames from {first} on are not written (the {first} before are readable)",
                gb(free),
                gb(reserve),
            ),
        ))
    }

    /// The header being written.
    pub fn header(&self) -> &DatasetHeader {
        &self.codec.header
    }

    /// The record layout being written.
    pub fn layout(&self) -> &RecordLayout {
        &self.codec.layout
    }

    /// Frames written so far.
    pub fn len(&self) -> u64 {
        self.frame_order.count()
    }

    /// True before the first frame.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Validates `frame` (shapes, finite values, index = frames written so far, time not decreasing) and
    /// appends its record. An invalid frame writes nothing and the writer stays usable.
    pub fn append(&mut self, frame: &Frame) -> Result<(), DatasetError> {
        if self.poisoned {
            return Err(DatasetError::invalid(
                &self.frames_path,
                "an earlier write failed part-way; no further frames can be appended",
            ));
        }
        self.frame_order.check(frame)?;
        self.codec.encode(frame, &mut self.record)?;
        if self.chunk.is_none() {
            self.check_disk_reserve(self.record.len(), self.len())?;
        }
        let written = match &mut self.chunk {
            None => self.file.write_all(&self.record).and_then(|_| self.file.flush()),
            Some(chunk) => match chunk.push(&self.record) {
                Ok(Some(compressed)) => {
                    let first = (self.len() + 1).saturating_sub(self.codec.header.storage.zstd_chunk_frames);
                    if let Err(e) = self.check_disk_reserve(compressed.len(), first) {
                        // The chunk's records are gone with it: later records would leave a gap.
                        self.poisoned = true;
                        return Err(e);
                    }
                    self.file.write_all(&compressed).and_then(|_| self.file.flush())
                }
                Ok(None) => Ok(()),
                Err(e) => Err(e),
            },
        };
        if let Err(e) = written {
            self.poisoned = true;
            return Err(DatasetError::io(&self.frames_path, e));
        }
        self.frame_order.advance(frame);
        self.chunk_crc.update(&self.record);
        if self.len() % CHECKSUM_CHUNK_FRAMES == 0 {
            let full = std::mem::replace(&mut self.chunk_crc, crc32fast::Hasher::new());
            self.crc32.push(full.finalize());
        }
        Ok(())
    }

    /// Forces the records written so far to stable storage (fsync).
    pub fn sync(&mut self) -> Result<(), DatasetError> {
        self.file
            .sync_all()
            .map_err(|e| DatasetError::io(&self.frames_path, e))
    }

    /// Syncs the records, then writes `closed.json` (frame count and checksums) atomically; returns the
    /// number of frames written. A writer dropped without it leaves a dataset that readers call unfinished.
    pub fn finish(mut self) -> Result<u64, DatasetError> {
        if self.poisoned {
            return Err(DatasetError::invalid(&self.frames_path, "an earlier write failed part-way; the dataset is left unfinished"));
        }
        if let Some(chunk) = &mut self.chunk {
            let last = chunk.flush().and_then(|compressed| match compressed {
                Some(bytes) => self.file.write_all(&bytes).and_then(|_| self.file.flush()),
                None => Ok(()),
            });
            last.map_err(|e| DatasetError::io(&self.frames_path, e))?;
        }
        self.sync()?;
        let mut crc32 = std::mem::take(&mut self.crc32);
        if self.len() % CHECKSUM_CHUNK_FRAMES != 0 {
            crc32.push(std::mem::replace(&mut self.chunk_crc, crc32fast::Hasher::new()).finalize());
        }
        let closed = ClosedDataset { frames: self.len(), chunk_frames: CHECKSUM_CHUNK_FRAMES, crc32 };
        let path = self.frames_path.with_file_name(CLOSED_FILE);
        let mut text = serde_json::to_string(&closed)
            .map_err(|e| DatasetError::invalid(&path, format!("cannot serialise: {e}")))?;
        text.push('\n');
        write_atomic(&path, text.as_bytes()).map_err(|e| DatasetError::io(&path, e))?;
        Ok(closed.frames)
    }
}

impl Drop for DatasetWriter {
    /// A writer dropped unfinished (its run stopped on an error) still writes the records of the chunk
    /// being filled, so every frame appended is on disk; the dataset stays unclosed. A crash, which runs
    /// no destructor, loses at most that chunk.
    fn drop(&mut self) {
        if self.poisoned {
            return;
        }
        if let Some(chunk) = &mut self.chunk {
            if let Ok(Some(bytes)) = chunk.flush() {
                if self.check_disk_reserve(bytes.len(), 0).is_ok() {
                    let _ = self.file.write_all(&bytes).and_then(|_| self.file.flush());
                }
            }
        }
    }
}
