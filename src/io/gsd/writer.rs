//! [`GsdWriter`]: creating a file, writing chunks and ending frames in the
//! order that keeps every crash state readable (see the module documentation).

use std::collections::HashMap;
use std::fs::OpenOptions;
use std::io;
use std::path::Path;

use anyhow::{ensure, Context, Result};

use super::format::{
    grown_index, grown_namelist, ChunkData, Header, IndexEntry, Layout, INDEX_ENTRY_SIZE,
    MAX_HEADER_STRING, MAX_NAMES, NAME_SIZE,
};
use super::storage::Storage;

/// Writes a GSD file frame by frame; see the module documentation for the
/// layout and the crash-safety guarantees.
pub struct GsdWriter {
    pub(super) storage: Box<dyn Storage>,
    pub(super) header: Header,
    /// Bytes in the file; chunk data and relocated blocks are appended here.
    pub(super) file_size: u64,
    /// Index entries already in the file (committed frames).
    pub(super) index_entries: u64,
    /// Name -> id for every name, including those first used in this frame.
    pub(super) name_ids: HashMap<String, u16>,
    /// Bytes of the name list already in the file.
    pub(super) namelist_used: u64,
    /// Names first used in the current frame, each NUL-terminated.
    pub(super) new_names: Vec<u8>,
    /// Entries of the current frame, written at `end_frame`.
    pub(super) pending: Vec<IndexEntry>,
    /// Completed frames; also the `frame` field of pending entries.
    pub(super) frames: u64,
    /// Log names of frame 0, which `gsd.hoomd` falls back on for later frames.
    pub(super) hoomd_log_names: Vec<String>,
    /// Set by a failed write: the writer's view of the file may then be wrong.
    pub(super) poisoned: bool,
}

impl GsdWriter {
    /// Creates (truncates) a file with application name, schema "hoomd", schema version 1.4.
    ///
    /// Writes the initial layout of `gsd_initialize_file`: a `gsd_header` with
    /// `gsd_version` 2.0, `index_location` 256, `index_allocated_entries` 128,
    /// `namelist_location` 4352 and `namelist_allocated_entries` 16, followed by
    /// the zeroed index and name list. The application name must fit in the
    /// header's `application[64]` field (at most 63 bytes, no NUL).
    pub fn create(path: &Path, application: &str) -> Result<GsdWriter> {
        // Checked before the file is truncated.
        ensure!(
            application.len() <= MAX_HEADER_STRING && !application.contains('\0'),
            "GSD application name {application:?} must be at most {MAX_HEADER_STRING} bytes without NUL"
        );
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(path)
            .with_context(|| format!("creating GSD file {}", path.display()))?;
        Self::with_storage(Box::new(file), application)
            .with_context(|| format!("initialising GSD file {}", path.display()))
    }

    /// Initialises a new file on `storage`; `application` was checked by
    /// [`Self::create`].
    pub(super) fn with_storage(
        mut storage: Box<dyn Storage>,
        application: &str,
    ) -> Result<GsdWriter> {
        let initial = Layout::INITIAL;
        let header = Header {
            index_location: initial.index_location,
            index_allocated_entries: initial.index_allocated_entries,
            namelist_location: initial.namelist_location,
            namelist_allocated_entries: initial.namelist_allocated_entries,
            application: application.to_owned(),
        };
        // The zeroed index and name list exist before the header that points
        // at them, so no prefix of these writes is a GSD file with dangling
        // blocks.
        storage.extend_to(initial.file_size)?;
        storage.write_at(0, &header.to_bytes())?;
        storage.sync()?;
        Ok(Self::at_layout(
            storage,
            header,
            &initial,
            HashMap::new(),
            0,
            Vec::new(),
        ))
    }

    /// A writer between frames: `frames` frames committed, the file as
    /// `layout` describes it, the header `header`. Shared by
    /// [`Self::with_storage`] and [`Self::open_append`], so that a resumed
    /// writer is in exactly the state of one that wrote those frames.
    pub(super) fn at_layout(
        storage: Box<dyn Storage>,
        header: Header,
        layout: &Layout,
        name_ids: HashMap<String, u16>,
        frames: u64,
        hoomd_log_names: Vec<String>,
    ) -> GsdWriter {
        GsdWriter {
            storage,
            header,
            file_size: layout.file_size,
            index_entries: layout.index_entries,
            name_ids,
            namelist_used: layout.namelist_used,
            new_names: Vec::new(),
            pending: Vec::new(),
            frames,
            hoomd_log_names,
            poisoned: false,
        }
    }

    /// The application name in the file's header.
    pub fn application(&self) -> &str {
        &self.header.application
    }

    /// Completed frames: those a reader of the file sees.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Whether later HOOMD frames may log `name` (`log/<name>`): frame 0 logged it, or
    /// there is no frame yet.
    pub fn may_log(&self, name: &str) -> bool {
        self.frames == 0 || self.hoomd_log_names.iter().any(|k| k == name)
    }

    /// Writes one chunk of the current frame: `n` rows of `m` columns (data.len() == n*m).
    ///
    /// The `N * M` elements are appended at the end of the file; their
    /// `gsd_index_entry` (`frame`, `N`, `location`, `M`, `id`, `type`) is kept
    /// in memory until [`Self::end_frame`]. A name not used before gets the
    /// next `id` and is added to the name list at `end_frame`. `n` may be 0.
    pub fn write_chunk(&mut self, name: &str, n: u64, m: u32, data: ChunkData) -> Result<()> {
        ensure!(
            !name.is_empty() && !name.contains('\0'),
            "GSD chunk name {name:?} must be non-empty and contain no NUL"
        );
        ensure!(m > 0, "GSD chunk {name}: M must be at least 1");
        let expected = n.checked_mul(u64::from(m));
        ensure!(
            expected == Some(data.element_count() as u64),
            "GSD chunk {name}: {} elements given for {n} x {m}",
            data.element_count()
        );
        let id = self.chunk_id(name)?;
        let entry = IndexEntry {
            frame: self.frames,
            n,
            location: self.file_size,
            m,
            id,
            type_id: data.type_id(),
        };
        let bytes = data.to_le_bytes();
        self.guarded(|w| {
            w.storage.write_at(w.file_size, &bytes)?;
            w.file_size += bytes.len() as u64;
            Ok(())
        })?;
        self.pending.push(entry);
        Ok(())
    }

    /// The id of chunk `name` in the current frame: its existing id, or the
    /// next free one, queued for the name list. Refuses a name already written
    /// in this frame, since `gsd_find_chunk` would see only one of the two.
    fn chunk_id(&mut self, name: &str) -> Result<u16> {
        if let Some(&id) = self.name_ids.get(name) {
            ensure!(
                !self.pending.iter().any(|e| e.id == id),
                "GSD chunk {name} written twice in frame {}",
                self.frames
            );
            return Ok(id);
        }
        ensure!(
            self.name_ids.len() < MAX_NAMES,
            "GSD name list is full ({MAX_NAMES} names)"
        );
        let id = self.name_ids.len() as u16;
        self.name_ids.insert(name.to_owned(), id);
        self.new_names.extend_from_slice(name.as_bytes());
        self.new_names.push(0);
        Ok(id)
    }

    /// Ends the frame: its index entries are written (and flushed) after its data.
    ///
    /// The order is that of `gsd_flush`: the frame's new names go into the
    /// name list (relocated to the end of the file if it is full), the file is
    /// synced, the index is grown if needed, and then the frame's entries,
    /// sorted by `id`, are written in one piece after the committed entries and
    /// synced. A frame must contain at least one chunk: the reader counts
    /// frames from the last index entry, so an empty frame would not exist.
    pub fn end_frame(&mut self) -> Result<()> {
        ensure!(
            !self.pending.is_empty(),
            "GSD frame {} has no chunks",
            self.frames
        );
        self.guarded(|w| {
            w.flush_names()?;
            // The data must be durable before any index entry points at it.
            w.storage.sync()?;
            let count = w.pending.len() as u64;
            w.reserve_index(w.index_entries + count)?;
            // `gsd_find_chunk` binary-searches entries sorted by (frame, id).
            w.pending.sort_by_key(|e| e.id);
            let bytes: Vec<u8> = w.pending.iter().flat_map(|e| e.to_bytes()).collect();
            let at = w.header.index_location + w.index_entries * INDEX_ENTRY_SIZE;
            w.storage.write_at(at, &bytes)?;
            w.storage.sync()?;
            w.index_entries += count;
            Ok(())
        })?;
        self.pending.clear();
        self.frames += 1;
        Ok(())
    }

    /// Runs file I/O; after a failure the in-memory view of the file may be
    /// stale, so every later call is refused rather than risk corrupting the
    /// frames already committed.
    fn guarded(&mut self, op: impl FnOnce(&mut Self) -> io::Result<()>) -> Result<()> {
        ensure!(
            !self.poisoned,
            "GSD writer unusable after an earlier I/O error (completed frames are intact)"
        );
        let result = op(self);
        if result.is_err() {
            self.poisoned = true;
        }
        result.context("writing GSD file")
    }

    /// `gsd_flush_name_buffer`: appends the new names in place when they fit
    /// in `namelist_allocated_entries * 64` bytes; otherwise writes the whole
    /// list, zero-padded to a doubled allocation, at the end of the file, syncs,
    /// and rewrites the header's `namelist_location` and
    /// `namelist_allocated_entries`.
    fn flush_names(&mut self) -> io::Result<()> {
        if self.new_names.is_empty() {
            return Ok(());
        }
        let used = self.namelist_used + self.new_names.len() as u64;
        let allocated = self.header.namelist_allocated_entries * NAME_SIZE;
        if let Some(new_allocated) = grown_namelist(allocated, used) {
            let mut block = vec![0u8; self.namelist_used as usize];
            self.storage
                .read_at(self.header.namelist_location, &mut block)?;
            block.extend_from_slice(&self.new_names);
            block.resize(new_allocated as usize, 0);
            let at = self.file_size;
            self.storage.write_at(at, &block)?;
            self.file_size += new_allocated;
            self.storage.sync()?;
            self.header.namelist_location = at;
            self.header.namelist_allocated_entries = new_allocated / NAME_SIZE;
            self.storage.write_at(0, &self.header.to_bytes())?;
        } else {
            // The tail is zero, so the list still ends with an empty name and
            // the block's last byte stays NUL, as the reader requires.
            let at = self.header.namelist_location + self.namelist_used;
            self.storage.write_at(at, &self.new_names)?;
        }
        self.namelist_used = used;
        self.new_names.clear();
        Ok(())
    }

    /// `gsd_expand_file_index`: when `required` entries do not fit, allocates
    /// a zeroed index of twice the size (doubled until larger than `required`)
    /// at the end of the file, copies the committed entries into it, syncs, and
    /// rewrites the header's `index_location` and `index_allocated_entries`.
    fn reserve_index(&mut self, required: u64) -> io::Result<()> {
        let Some(new_allocated) = grown_index(self.header.index_allocated_entries, required) else {
            return Ok(());
        };
        let mut committed = vec![0u8; (self.index_entries * INDEX_ENTRY_SIZE) as usize];
        self.storage
            .read_at(self.header.index_location, &mut committed)?;
        let at = self.file_size;
        self.storage
            .extend_to(at + new_allocated * INDEX_ENTRY_SIZE)?;
        self.storage.write_at(at, &committed)?;
        self.storage.sync()?;
        self.file_size = at + new_allocated * INDEX_ENTRY_SIZE;
        self.header.index_location = at;
        self.header.index_allocated_entries = new_allocated;
        self.storage.write_at(0, &self.header.to_bytes())?;
        self.storage.sync()
    }
}

#[cfg(test)]
mod tests {
    use std::fs::File;
    use std::sync::{Arc, Mutex};

    use super::super::tests::write_sample;
    use super::super::tests::{chunk, f32s, open_rw, parse, sample, scratch, u32_at, u64_at};
    use super::*;

    #[test]
    fn header_index_and_chunks_match_the_gsd_layout() {
        let path = scratch("layout.gsd");
        let mut w = GsdWriter::create(&path, "foam-test").unwrap();
        for k in 0..3 {
            write_sample(&mut w, k, 5, &["energy", "strain"]).unwrap();
        }
        assert_eq!(w.frames(), 3);
        drop(w);
        let b = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();

        assert_eq!(&b[0..8], &[0xDF, 0x65, 0xDF, 0x65, 0xDF, 0x65, 0xDF, 0x65]);
        assert_eq!(u32_at(&b, 44), 0x0002_0000, "gsd_version 2.0");
        assert_eq!(u32_at(&b, 40), 0x0001_0004, "schema_version 1.4");
        assert_eq!(&b[48..58], b"foam-test\0");
        assert_eq!((u64_at(&b, 8), u64_at(&b, 16)), (256, 128));
        assert_eq!((u64_at(&b, 24), u64_at(&b, 32)), (4352, 16));

        let p = parse(&b).unwrap();
        assert_eq!(p.frames, 3);
        // 11 chunks in frame 0 (with dimensions and types), 9 in later frames.
        assert_eq!(p.entries.len(), 11 + 9 + 9);
        assert!(p.entries.windows(2).all(|e| e[0].0 <= e[1].0));
        assert_eq!(p.names[0], "configuration/dimensions");
        assert_eq!(p.names.len(), 11);

        assert_eq!(
            chunk(&b, &p, 0, "configuration/dimensions"),
            Some(&[2u8][..])
        );
        assert_eq!(chunk(&b, &p, 1, "configuration/dimensions"), None);
        assert_eq!(chunk(&b, &p, 1, "particles/types"), None);
        let types = chunk(&b, &p, 0, "particles/types").unwrap();
        assert_eq!(types, b"small\0B\0\0\0\0\0");
        let box_ = f32s(chunk(&b, &p, 2, "configuration/box").unwrap());
        assert_eq!(box_, [4.0, 6.0, 0.0, 0.0, 0.0, 0.0]);
        let pos = f32s(chunk(&b, &p, 2, "particles/position").unwrap());
        assert_eq!(pos, sample(2, 5).positions.as_flattened());
        let step = chunk(&b, &p, 2, "configuration/step").unwrap();
        assert_eq!(step, 2000u64.to_le_bytes());
        let strain = chunk(&b, &p, 1, "log/strain").unwrap();
        assert_eq!(strain, 1.25f64.to_le_bytes());
        let &(_, n, _, m, _, t) = p.entries.iter().find(|e| e.0 == 1 && e.4 == 8).unwrap();
        assert_eq!((p.names[8].as_str(), n, m, t), ("particles/image", 5, 3, 7));
    }

    #[test]
    fn index_and_name_list_grow_at_the_end_of_the_file() {
        let path = scratch("grow.gsd");
        let mut w = GsdWriter::create(&path, "foam-test").unwrap();
        // 60 log names overflow the 1024-byte name list in frame 0; 69 chunks
        // in frame 0 and 67 in later ones overflow the 128- and 256-entry
        // index in frames 1 and 3.
        let logs: Vec<String> = (0..60)
            .map(|j| format!("a_rather_long_observable_{j}"))
            .collect();
        let logs: Vec<&str> = logs.iter().map(String::as_str).collect();
        for k in 0..4 {
            write_sample(&mut w, k, 3, &logs).unwrap();
        }
        drop(w);
        let b = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let p = parse(&b).unwrap();
        assert_eq!(p.frames, 4);
        assert_eq!(p.entries.len(), 69 + 3 * 67);
        assert_eq!((p.index_allocated, p.names.len()), (512, 69));
        assert!(u64_at(&b, 8) > 4352 && u64_at(&b, 24) > 4352);
        assert_eq!(u64_at(&b, 32), 64, "2071 bytes of names need 4096");
        let last = chunk(&b, &p, 3, "log/a_rather_long_observable_59").unwrap();
        assert_eq!(last, (3.0 + 0.25 * 59.0f64).to_le_bytes());
    }

    #[test]
    fn invalid_chunks_are_rejected() {
        let path = scratch("invalid-chunks.gsd");
        assert!(GsdWriter::create(&path, &"x".repeat(64)).is_err());
        let mut w = GsdWriter::create(&path, "foam-test").unwrap();
        assert!(w.end_frame().is_err(), "empty frame");
        assert!(w.write_chunk("a", 2, 2, ChunkData::U8(&[1, 2, 3])).is_err());
        assert!(w.write_chunk("a", 1, 0, ChunkData::U8(&[])).is_err());
        assert!(w.write_chunk("a\0b", 1, 1, ChunkData::U8(&[1])).is_err());
        w.write_chunk("a", 0, 1, ChunkData::U8(&[])).unwrap();
        assert!(
            w.write_chunk("a", 1, 1, ChunkData::U8(&[1])).is_err(),
            "twice"
        );
        w.end_frame().unwrap();
        assert_eq!(w.frames(), 1);
        drop(w);
        let b = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(parse(&b).unwrap().frames, 1);
    }

    /// Fails every write once `fail` is set.
    struct Flaky {
        file: File,
        fail: Arc<Mutex<bool>>,
    }

    impl Storage for Flaky {
        fn write_at(&mut self, offset: u64, bytes: &[u8]) -> io::Result<()> {
            if *self.fail.lock().unwrap() {
                return Err(io::Error::other("disk full"));
            }
            Storage::write_at(&mut self.file, offset, bytes)
        }

        fn read_at(&mut self, offset: u64, buf: &mut [u8]) -> io::Result<()> {
            Storage::read_at(&mut self.file, offset, buf)
        }

        fn extend_to(&mut self, len: u64) -> io::Result<()> {
            self.file.extend_to(len)
        }

        fn truncate(&mut self, len: u64) -> io::Result<()> {
            Storage::truncate(&mut self.file, len)
        }

        fn size(&mut self) -> io::Result<u64> {
            self.file.size()
        }

        fn sync(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn an_io_error_stops_the_writer_and_keeps_completed_frames() {
        let path = scratch("flaky.gsd");
        let fail = Arc::new(Mutex::new(false));
        let flaky = Flaky {
            file: open_rw(&path),
            fail: Arc::clone(&fail),
        };
        let mut w = GsdWriter::with_storage(Box::new(flaky), "foam-test").unwrap();
        write_sample(&mut w, 0, 3, &["e"]).unwrap();
        *fail.lock().unwrap() = true;
        assert!(write_sample(&mut w, 1, 3, &["e"]).is_err());
        *fail.lock().unwrap() = false;
        let err = write_sample(&mut w, 1, 3, &["e"]).unwrap_err();
        assert!(format!("{err:#}").contains("unusable"), "{err:#}");
        assert_eq!(w.frames(), 1);
        drop(w);
        let b = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(parse(&b).unwrap().frames, 1);
    }
}
