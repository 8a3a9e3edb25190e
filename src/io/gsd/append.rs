//! [`GsdWriter::open_append`]: resuming a file after its first `keep` frames
//! (see "Resuming" in the module documentation).
//!
//! The steps, each a function below: read and check the header
//! ([`read_header`]); read the committed index entries
//! ([`committed_entries`]) and the name list; replay the writer's layout over
//! the kept frames, checking each against the file ([`Replay`]); check that
//! the header's blocks are where that layout allows ([`check_blocks`]); find
//! what differs from the layout's file ([`Restore::plan`]); and write the
//! difference back in crash-safe order ([`Restore::run`]). Everything read
//! from the file is checked against its length before it sizes a read or an
//! allocation, so any file gives a writer or an error.

use std::collections::HashMap;
use std::fs::OpenOptions;
use std::io;
use std::path::Path;

use anyhow::{anyhow, ensure, Context, Result};

use super::format::{
    block, header_field, le_u32, le_u64, names, type_width, Header, IndexEntry, Layout,
    GSD_MAGIC_ID, GSD_VERSION, HEADER_SIZE, HOOMD_SCHEMA_VERSION, INDEX_ENTRY_SIZE,
    MAX_HEADER_STRING, NAME_SIZE,
};
use super::storage::Storage;
use super::writer::GsdWriter;

impl GsdWriter {
    /// Opens an existing file written by this writer for appending, keeping its first `keep`
    /// frames and discarding any later (complete or partial) frames, so a resumed run
    /// continues exactly where its checkpoint was taken.
    ///
    /// The file is put back into the state it had when frame `keep - 1`'s
    /// [`Self::end_frame`] returned, byte for byte, and so is the writer: after
    /// writing the same frames `keep, keep + 1, ...` the file is identical to
    /// one written without interruption. `keep = 0` is allowed and gives the
    /// file `create` made, with the application name of the file; a file that
    /// is not (yet) a GSD file, which is what a kill inside `create` leaves,
    /// is an error (create it again instead). The application name is kept
    /// from the file (see [`Self::application`]).
    ///
    /// Errors, naming the path: the file cannot be opened, is not a GSD file,
    /// is not laid out as this writer writes (another GSD version, schema or
    /// writer), or has fewer than `keep` complete frames. A kill while it runs
    /// leaves a valid GSD file holding at least the first `keep` frames (see
    /// the module documentation, "Resuming"), and calling it again completes
    /// the job.
    pub fn open_append(path: &Path, keep: u64) -> Result<GsdWriter> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .with_context(|| format!("opening GSD file {} to append", path.display()))?;
        Self::resume(Box::new(file), keep).with_context(|| {
            format!(
                "resuming GSD file {} after its first {keep} frames",
                path.display()
            )
        })
    }

    /// [`Self::open_append`] on `storage`.
    ///
    /// Invariants relied on (all checked, except the first):
    /// * The first `keep` frames are the same frames the writer wrote then,
    ///   so the layout after each of them is [`Layout::end_frame`] replayed
    ///   from [`Layout::INITIAL`] over the committed index entries: a frame's
    ///   chunk data is contiguous at the layout's `file_size`, in write order;
    ///   its new names have the next ids, in write order.
    /// * Everything written after frame `keep - 1` lies at or past that
    ///   layout's `file_size`, except three regions: the header, the zero tail
    ///   (past `index_entries`) of the index the layout points at, and the
    ///   zero tail (past `namelist_used`) of its name list. A block relocated
    ///   later is a copy at the end of the file; the old one stays in place.
    /// * So zeroing those two tails, rewriting the header and truncating to
    ///   `file_size` restores the file exactly.
    pub(super) fn resume(mut storage: Box<dyn Storage>, keep: u64) -> Result<GsdWriter> {
        let len = storage.size().context("reading the file length")?;
        let mut header = read_header(&mut *storage, len)?;
        let index = read_block(
            &mut *storage,
            len,
            header.index_location,
            header.index_allocated_entries,
            INDEX_ENTRY_SIZE,
            "index",
        )?;
        let entries = committed_entries(&index)?;
        let frames = entries.last().map_or(0, |e| e.frame + 1);
        ensure!(
            frames >= keep,
            "the file has {frames} complete frames, fewer than the {keep} to keep"
        );
        let names_block = read_block(
            &mut *storage,
            len,
            header.namelist_location,
            header.namelist_allocated_entries,
            NAME_SIZE,
            "name list",
        )?;
        ensure!(
            names_block.last() == Some(&0),
            "GSD name list does not end in NUL"
        );
        let mut replay = Replay::new(&names_block);
        replay.frames(&entries, keep, len)?;
        let layout = replay.layout;
        check_blocks(&header, &layout, len, keep)?;
        let blocks = (&index[..], &names_block[..]);
        let restore = Restore::plan(&mut *storage, len, &header, layout, blocks, keep)?;
        restore
            .run(&mut *storage, &mut header)
            .context("discarding the frames after the kept ones")?;
        Ok(GsdWriter::at_layout(
            storage,
            header,
            &layout,
            replay.name_ids,
            keep,
            replay.hoomd_log_names,
        ))
    }
}

/// Reads the header and checks that this writer could have written it:
/// the file is long enough to hold one, has the GSD magic number, file layer
/// 2.0, schema hoomd 1.4 and a UTF-8 application name, and re-encoding the
/// fields gives the same 256 bytes (so the reserved bytes are zero and the
/// strings NUL-padded). Anything else is another writer's file, which a
/// byte-for-byte resume cannot promise to continue.
fn read_header(storage: &mut dyn Storage, len: u64) -> Result<Header> {
    ensure!(
        len >= HEADER_SIZE,
        "not a GSD file ({len} bytes, shorter than a GSD header)"
    );
    let mut raw = [0u8; HEADER_SIZE as usize];
    storage.read_at(0, &mut raw).context("reading the header")?;
    ensure!(
        le_u64(&raw, header_field::MAGIC) == GSD_MAGIC_ID,
        "not a GSD file (no GSD magic number)"
    );
    let version = le_u32(&raw, header_field::GSD_VERSION);
    ensure!(
        version == GSD_VERSION,
        "GSD file layer version {}.{}, but this writer writes (and appends to) only 2.0",
        version >> 16,
        version & 0xFFFF
    );
    let c_string =
        |field: &[u8]| -> Vec<u8> { field.iter().copied().take_while(|&b| b != 0).collect() };
    let schema = String::from_utf8_lossy(&c_string(&raw[header_field::SCHEMA])).into_owned();
    let schema_version = le_u32(&raw, header_field::SCHEMA_VERSION);
    ensure!(
        schema == "hoomd" && schema_version == HOOMD_SCHEMA_VERSION,
        "GSD schema {schema:?} version {}.{}, not the hoomd 1.4 this writer writes",
        schema_version >> 16,
        schema_version & 0xFFFF
    );
    let application = String::from_utf8(c_string(&raw[header_field::APPLICATION]))
        .map_err(|_| anyhow!("GSD application name is not UTF-8: not written by this writer"))?;
    let header = Header {
        index_location: le_u64(&raw, header_field::INDEX_LOCATION),
        index_allocated_entries: le_u64(&raw, header_field::INDEX_ALLOCATED_ENTRIES),
        namelist_location: le_u64(&raw, header_field::NAMELIST_LOCATION),
        namelist_allocated_entries: le_u64(&raw, header_field::NAMELIST_ALLOCATED_ENTRIES),
        application,
    };
    // The length test comes first: `to_bytes` needs a name that fits.
    ensure!(
        header.application.len() <= MAX_HEADER_STRING && header.to_bytes() == raw,
        "GSD header (application {:?}) is not laid out as this writer writes it",
        header.application
    );
    Ok(header)
}

/// Reads the `count * unit` bytes of a block at `at`, which must lie inside
/// the file of `len` bytes and past the header. Checking before reading
/// keeps a corrupt count from sizing the allocation.
fn read_block(
    storage: &mut dyn Storage,
    len: u64,
    at: u64,
    count: u64,
    unit: u64,
    what: &str,
) -> Result<Vec<u8>> {
    let (_, bytes) = block(len, at, count, unit)
        .filter(|_| at >= HEADER_SIZE)
        .ok_or_else(|| {
            anyhow!("GSD {what} at {at} ({count} x {unit} bytes) lies outside the file")
        })?;
    // `bytes <= len`, and the file's length is that of something on disk or
    // in memory, so this allocation is no larger than the file.
    let mut block = vec![0u8; bytes as usize];
    storage
        .read_at(at, &mut block)
        .with_context(|| format!("reading the GSD {what}"))?;
    Ok(block)
}

/// The committed entries of `index` (those before the first with location
/// 0), checked to be as this writer writes them: no flags, sorted by
/// `(frame, id)` with ids strictly increasing within a frame, and frames
/// numbered from 0 without gaps. So the number of frames is the last
/// entry's frame plus one, and can be no more than the number of entries.
fn committed_entries(index: &[u8]) -> Result<Vec<IndexEntry>> {
    let (raw_entries, _) = index.as_chunks::<{ INDEX_ENTRY_SIZE as usize }>();
    let used = raw_entries
        .iter()
        .take_while(|e| IndexEntry::from_bytes(e).location != 0)
        .count();
    let mut entries: Vec<IndexEntry> = Vec::with_capacity(used);
    for raw_entry in &raw_entries[..used] {
        let e = IndexEntry::from_bytes(raw_entry);
        ensure!(
            e.to_bytes() == *raw_entry,
            "GSD index entry {} has flags set: not written by this writer",
            entries.len()
        );
        let ordered = match entries.last() {
            None => e.frame == 0,
            Some(p) => (e.frame == p.frame && e.id > p.id) || e.frame == p.frame + 1,
        };
        ensure!(
            ordered,
            "GSD index entry {} (frame {}) is out of order",
            entries.len(),
            e.frame
        );
        entries.push(e);
    }
    Ok(entries)
}

/// The writer's state, replayed frame by frame over the kept frames' entries.
struct Replay<'a> {
    /// The layout after the frames replayed so far.
    layout: Layout,
    /// Names by id, for the ids assigned so far: ids are assigned in order,
    /// so these are the first names of the name list.
    by_id: Vec<&'a str>,
    /// The names of the name list not yet assigned an id.
    unassigned: Box<dyn Iterator<Item = &'a [u8]> + 'a>,
    name_ids: HashMap<String, u16>,
    hoomd_log_names: Vec<String>,
}

impl<'a> Replay<'a> {
    /// The state of a new file whose name list (block) is `names_block`.
    fn new(names_block: &'a [u8]) -> Replay<'a> {
        Replay {
            layout: Layout::INITIAL,
            by_id: Vec::new(),
            unassigned: Box::new(names(names_block)),
            name_ids: HashMap::new(),
            hoomd_log_names: Vec::new(),
        }
    }

    /// Replays frames `0..keep` of `entries` (committed, so sorted by frame),
    /// in a file of `len` bytes.
    fn frames(&mut self, entries: &[IndexEntry], keep: u64, len: u64) -> Result<()> {
        let mut rest = entries;
        for frame in 0..keep {
            let count = rest.iter().take_while(|e| e.frame == frame).count();
            let (this, tail) = rest.split_at(count);
            rest = tail;
            self.frame(frame, this, len)?;
        }
        Ok(())
    }

    /// Replays one frame: checks each chunk's data lies in the file and its
    /// name is where this writer would have put it, then that the data is
    /// contiguous at the end of the previous frame's file, and advances the
    /// layout as `end_frame` did.
    fn frame(&mut self, frame: u64, entries: &[IndexEntry], len: u64) -> Result<()> {
        let mut spans = Vec::with_capacity(entries.len());
        let mut new_names = 0;
        for e in entries {
            spans.push(chunk_span(frame, e, len)?);
            new_names += self.name(frame, e)?;
        }
        let data = contiguous_data(frame, spans, self.layout.file_size)?;
        self.layout.end_frame(data, new_names, entries.len() as u64);
        Ok(())
    }

    /// Checks the name of `e`'s id and returns the bytes it adds to the name
    /// list (0 for a name used before). The writer gives a new name the next
    /// id, so a new id must be the next one, naming a UTF-8 name not already
    /// in use; a repeated name would make the resumed writer give two names
    /// one id. Frame 0's `log/` names are collected for `write_hoomd_frame`.
    fn name(&mut self, frame: u64, e: &IndexEntry) -> Result<u64> {
        let id = usize::from(e.id);
        let (name, added) = match self.by_id.get(id) {
            Some(&name) => (name, 0),
            None => {
                let raw = self.unassigned.nth(id - self.by_id.len()).ok_or_else(|| {
                    anyhow!("GSD frame {frame}: chunk id {id} has no name in the name list")
                })?;
                let name = std::str::from_utf8(raw).map_err(|_| {
                    anyhow!("GSD chunk name {id} is not UTF-8: not written by this writer")
                })?;
                ensure!(
                    id == self.by_id.len(),
                    "GSD frame {frame}: name id {id} skips ids, unlike this writer"
                );
                ensure!(
                    self.name_ids.insert(name.to_owned(), e.id).is_none(),
                    "GSD name list repeats the name {name:?}: not written by this writer"
                );
                self.by_id.push(name);
                (name, name.len() as u64 + 1)
            }
        };
        if frame == 0 {
            if let Some(log) = name.strip_prefix("log/") {
                self.hoomd_log_names.push(log.to_owned());
            }
        }
        Ok(added)
    }
}

/// `(location, size)` of `e`'s data, checked to be of a type this writer
/// writes and to lie inside the file of `len` bytes.
fn chunk_span(frame: u64, e: &IndexEntry, len: u64) -> Result<(u64, u64)> {
    let outside = || anyhow!("GSD frame {frame}: chunk {} lies outside the file", e.id);
    if type_width(e.type_id).is_none() {
        return Err(anyhow!(
            "GSD frame {frame}: chunk type {} is not one this writer writes",
            e.type_id
        ));
    }
    let size = e.data_size().ok_or_else(outside)?;
    let (location, size) = block(len, e.location, 1, size).ok_or_else(outside)?;
    Ok((location, size))
}

/// Checks that a frame's chunk data, `spans`, is one contiguous run starting
/// at `start`, the previous frame's file size, as the writer appends it, and
/// returns its length.
fn contiguous_data(frame: u64, mut spans: Vec<(u64, u64)>, start: u64) -> Result<u64> {
    // Write order is location order; a zero-size chunk sits at the location
    // of the chunk written after it, so it sorts first.
    spans.sort_unstable();
    let mut at = start;
    for (location, size) in spans {
        ensure!(
            location == at,
            "GSD frame {frame}: chunk data at {location}, where this writer would have put it at {at}"
        );
        // Cannot overflow: `chunk_span` checked `location + size <= len`.
        at += size;
    }
    Ok(at - start)
}

/// Checks that the header's index and name list are the blocks of the kept
/// layout `s`, or later copies: a block that moved since lies past the kept
/// file and is at least as large. Also that the kept file fits in the file.
fn check_blocks(header: &Header, s: &Layout, len: u64, keep: u64) -> Result<()> {
    let index_ok = if header.index_location == s.index_location {
        header.index_allocated_entries == s.index_allocated_entries
    } else {
        header.index_location >= s.file_size
            && header.index_allocated_entries >= s.index_allocated_entries
    };
    let names_ok = if header.namelist_location == s.namelist_location {
        header.namelist_allocated_entries == s.namelist_allocated_entries
    } else {
        header.namelist_location >= s.file_size
            && header.namelist_allocated_entries >= s.namelist_allocated_entries
    };
    ensure!(
        index_ok && names_ok && s.file_size <= len,
        "GSD file is not laid out as this writer lays out its first {keep} frames"
    );
    Ok(())
}

/// What separates the file from the kept layout's file, found by
/// [`Self::plan`] and undone by [`Self::run`].
struct Restore<'a> {
    /// The kept layout.
    s: Layout,
    /// The file's length before the restore.
    len: u64,
    /// The kept frames' index entries.
    committed: &'a [u8],
    /// The kept index holds later entries (it is `s.index_location`).
    index_dirty: bool,
    /// The kept name list holds later names (it is `s.namelist_location`).
    names_dirty: bool,
}

impl<'a> Restore<'a> {
    /// Reads the kept layout's index and name list (the header's own, when
    /// the header still points at them) and checks that their committed
    /// parts are those the header's blocks hold: a later copy must copy them,
    /// and no later write touches them. Their tails may hold later frames'
    /// entries and names.
    fn plan(
        storage: &mut dyn Storage,
        len: u64,
        header: &Header,
        s: Layout,
        (index, names_block): (&'a [u8], &[u8]),
        keep: u64,
    ) -> Result<Restore<'a>> {
        let moved_index = if header.index_location != s.index_location {
            let (at, n) = (s.index_location, s.index_allocated_entries);
            Some(read_block(storage, len, at, n, INDEX_ENTRY_SIZE, "index")?)
        } else {
            None
        };
        let moved_names = if header.namelist_location != s.namelist_location {
            let (at, n) = (s.namelist_location, s.namelist_allocated_entries);
            Some(read_block(storage, len, at, n, NAME_SIZE, "name list")?)
        } else {
            None
        };
        let kept_index = moved_index.as_deref().unwrap_or(index);
        let kept_names = moved_names.as_deref().unwrap_or(names_block);
        // Both slicings fit: the layout keeps its used parts within its
        // allocations, and `check_blocks` made the header's blocks at least
        // as large as the layout's.
        let committed = (s.index_entries * INDEX_ENTRY_SIZE) as usize;
        let used = s.namelist_used as usize;
        ensure!(
            kept_index[..committed] == index[..committed]
                && kept_names[..used] == names_block[..used],
            "GSD file's earlier index or name list does not hold the first {keep} frames"
        );
        Ok(Restore {
            s,
            len,
            committed: &index[..committed],
            index_dirty: kept_index[committed..].iter().any(|&b| b != 0),
            names_dirty: kept_names[used..].iter().any(|&b| b != 0),
        })
    }

    /// Restores the file, as "Resuming" in the module documentation lists.
    /// Every state between these writes is a valid file with at least the
    /// kept frames: a reader only ever sees an index holding all of them
    /// (possibly with later frames), and zeros go only into blocks the header
    /// does not point at, or into a name-list tail that no visible entry uses.
    fn run(&self, storage: &mut dyn Storage, header: &mut Header) -> io::Result<()> {
        let s = &self.s;
        if self.index_dirty && header.index_location == s.index_location {
            self.move_index_away(storage, header)?;
        }
        if self.index_dirty {
            let at = s.index_location + self.committed.len() as u64;
            let tail = s.index_allocated_entries * INDEX_ENTRY_SIZE - self.committed.len() as u64;
            zero(storage, at, tail)?;
        }
        if (header.index_location, header.index_allocated_entries)
            != (s.index_location, s.index_allocated_entries)
        {
            header.index_location = s.index_location;
            header.index_allocated_entries = s.index_allocated_entries;
            write_header(storage, header)?;
        }
        if self.names_dirty {
            let tail = s.namelist_allocated_entries * NAME_SIZE - s.namelist_used;
            zero(storage, s.namelist_location + s.namelist_used, tail)?;
        }
        if (header.namelist_location, header.namelist_allocated_entries)
            != (s.namelist_location, s.namelist_allocated_entries)
        {
            header.namelist_location = s.namelist_location;
            header.namelist_allocated_entries = s.namelist_allocated_entries;
            write_header(storage, header)?;
        }
        if storage.size()? != s.file_size {
            storage.truncate(s.file_size)?;
            storage.sync()?;
        }
        Ok(())
    }

    /// Step 1: zeroing the tail of the index in use could tear and leave a
    /// reader a partial frame, so the kept entries are first copied into a
    /// zeroed block of the same size past the end of the file, and the header
    /// pointed at that copy. The copy lies past the kept file size, so the
    /// final truncation removes it.
    fn move_index_away(&self, storage: &mut dyn Storage, header: &mut Header) -> io::Result<()> {
        let index_bytes = self.s.index_allocated_entries * INDEX_ENTRY_SIZE;
        storage.extend_to(self.len + index_bytes)?;
        storage.write_at(self.len, self.committed)?;
        storage.sync()?;
        header.index_location = self.len;
        header.index_allocated_entries = self.s.index_allocated_entries;
        write_header(storage, header)
    }
}

/// Writes `bytes` zeros at `at`, then syncs, so that the zeros are on disk
/// before the header points at their block.
fn zero(storage: &mut dyn Storage, at: u64, bytes: u64) -> io::Result<()> {
    storage.write_at(at, &vec![0u8; bytes as usize])?;
    storage.sync()
}

/// Writes the header and syncs: each header change is a commit point.
fn write_header(storage: &mut dyn Storage, header: &Header) -> io::Result<()> {
    storage.write_at(0, &header.to_bytes())?;
    storage.sync()
}

/// Runs [`GsdWriter::open_append`]'s work on an in-memory copy of `bytes`
/// for a few `keep` values, and on success writes one more frame, ignoring
/// errors. For fuzzing: it must return, whatever the input, without
/// panicking.
#[doc(hidden)]
pub fn fuzz_append(bytes: &[u8]) {
    for keep in [0, 1, 2, 3, 5, 8] {
        if let Ok(mut w) = GsdWriter::resume(Box::new(bytes.to_vec()), keep) {
            let _ = w.write_chunk("fuzz/chunk", 1, 1, super::ChunkData::U8(&[1]));
            let _ = w.end_frame();
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::{Arc, Mutex};

    use super::super::format::make_version;
    use super::super::tests::{for_each_fuzz_input, largest_allocation, parse};
    use super::super::tests::{scratch, write_resume_frame, Mem};
    use super::super::{ChunkData, GsdReader};
    use super::*;

    #[test]
    fn open_append_rejects_files_it_cannot_resume() {
        let path = scratch("resume-bad.gsd");
        let shown = path.display().to_string();
        let expect_err = |keep: u64, what: &str| {
            let before = std::fs::read(&path).ok();
            let err = match GsdWriter::open_append(&path, keep) {
                Ok(_) => panic!("{what}: opened"),
                Err(e) => format!("{e:#}"),
            };
            assert!(err.contains(&shown) && err.contains(what), "{err}");
            assert_eq!(std::fs::read(&path).ok(), before, "{what}: file changed");
        };
        expect_err(0, "No such file");
        std::fs::write(&path, b"").unwrap();
        expect_err(0, "not a GSD file (0 bytes");
        std::fs::write(&path, [7u8; 6000]).unwrap();
        expect_err(0, "not a GSD file (no GSD magic");

        let mut w = GsdWriter::create(&path, "foam-test").unwrap();
        for k in 0..3 {
            write_resume_frame(&mut w, k).unwrap();
        }
        drop(w);
        let good = std::fs::read(&path).unwrap();
        expect_err(4, "has 3 complete frames, fewer than the 4 to keep");

        let patched = |at: usize, bytes: &[u8]| {
            let mut b = good.clone();
            b[at..at + bytes.len()].copy_from_slice(bytes);
            std::fs::write(&path, b).unwrap();
        };
        patched(112, b"hoomx");
        expect_err(2, "GSD schema \"hoomx\" version 1.4, not the hoomd 1.4");
        patched(40, &make_version(1, 3).to_le_bytes());
        expect_err(2, "version 1.3, not the hoomd 1.4");
        patched(44, &make_version(2, 1).to_le_bytes());
        expect_err(2, "GSD file layer version 2.1");
        patched(48 + 20, b"x");
        expect_err(2, "header (application \"foam-test\") is not laid out");
        // Entry 0 is frame 0's configuration/dimensions, the first chunk.
        patched(256 + 16, &5377u64.to_le_bytes());
        expect_err(
            2,
            "chunk data at 5377, where this writer would have put it at 5376",
        );
        patched(16, &64u64.to_le_bytes());
        expect_err(2, "is not laid out as this writer lays out");
        patched(32, &1000u64.to_le_bytes());
        expect_err(
            2,
            "name list at 4352 (1000 x 64 bytes) lies outside the file",
        );
        std::fs::remove_file(&path).unwrap();
    }

    /// A name list naming two ids alike would leave the resumed writer's
    /// name map one short, so its next new name would reuse an id.
    #[test]
    fn open_append_rejects_a_repeated_name() {
        let path = scratch("resume-repeated.gsd");
        let mut w = GsdWriter::create(&path, "foam-test").unwrap();
        w.write_chunk("a", 1, 1, ChunkData::U8(&[1])).unwrap();
        w.write_chunk("b", 1, 1, ChunkData::U8(&[2])).unwrap();
        w.end_frame().unwrap();
        drop(w);
        let mut b = std::fs::read(&path).unwrap();
        assert_eq!(&b[4352..4356], b"a\0b\0");
        b[4354] = b'a';
        std::fs::write(&path, &b).unwrap();
        let err = format!("{:#}", GsdWriter::open_append(&path, 1).err().unwrap());
        assert!(err.contains("repeats the name \"a\""), "{err}");
        std::fs::remove_file(&path).unwrap();
    }

    /// Resumes `input` in memory after `keep` frames. On success the file
    /// must hold exactly the kept frames, valid, and take one more frame.
    /// Returns whether it resumed.
    fn resume_checked(case: usize, input: &[u8], keep: u64) -> bool {
        // Room for every write the restore makes, so that the storage's own
        // growth is not counted as an allocation of `resume`.
        let mut file = Vec::with_capacity(3 * input.len() + 4096);
        file.extend_from_slice(input);
        let bytes = Arc::new(Mutex::new(file));
        let mem = Mem {
            bytes: Arc::clone(&bytes),
            ops: None,
        };
        let (result, largest) = largest_allocation(|| GsdWriter::resume(Box::new(mem), keep));
        let len = input.len();
        assert!(
            largest <= 3 * len + 4096,
            "case {case}, keep {keep}: an allocation of {largest} bytes for a {len}-byte file"
        );
        let Ok(mut w) = result else {
            return false;
        };
        let at = format!("case {case}, keep {keep}");
        let p = parse(&bytes.lock().unwrap()).unwrap_or_else(|e| panic!("{at}: resumed: {e}"));
        assert_eq!(p.frames, keep, "{at}");
        w.write_chunk("fuzz/next", 1, 1, ChunkData::U8(&[7]))
            .unwrap();
        w.end_frame().unwrap();
        drop(w);
        let p = parse(&bytes.lock().unwrap()).unwrap_or_else(|e| panic!("{at}: appended: {e}"));
        assert_eq!(p.frames, keep + 1, "{at}");
        true
    }

    /// Any byte string as a file gives `open_append` a writer or an error,
    /// never a panic or an allocation beyond a small multiple of the file
    /// (the name map grows with the index); and a file it accepts is left a
    /// valid file of exactly the kept frames that takes further frames.
    #[test]
    fn open_append_survives_arbitrary_bytes() {
        let (mut resumed, mut runs) = (0, 0);
        for_each_fuzz_input(2, |case, input| {
            let frames = GsdReader::from_bytes(input.to_vec(), &"input").map_or(0, |r| r.frames());
            let mut keeps = vec![0, 1, frames.saturating_sub(1), frames];
            keeps.dedup();
            for keep in keeps {
                runs += 1;
                resumed += usize::from(resume_checked(case, input, keep));
            }
            fuzz_append(input);
            if case < 40 {
                // The file path too, on a few inputs: it adds only the open.
                let path = scratch(&format!("fuzz-append-{case}.gsd"));
                std::fs::write(&path, input).unwrap();
                let _ = GsdWriter::open_append(&path, 1);
                std::fs::remove_file(&path).unwrap();
            }
        });
        // The inputs must reach past the checks, not only fail them.
        assert!(resumed > runs / 10 && resumed < runs, "{resumed} of {runs}");
    }
}
