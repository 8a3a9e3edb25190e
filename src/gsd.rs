//! A native writer of GSD files (file layer version 2.0) in the HOOMD schema.
//!
//! There is no Rust GSD crate, so this module writes the on-disk layout of the
//! `gsd` project's C library (`gsd/gsd.h`, `gsd/gsd.c` of gsd 5.0.1) directly.
//! All integers and floats are little-endian; GSD itself writes native byte
//! order, which is little-endian on every platform HOOMD supports.
//!
//! # Layout
//!
//! A freshly created file is 5376 bytes, exactly as `gsd_initialize_file`
//! lays it out:
//!
//! | offset | bytes | content                                                 |
//! |-------:|------:|---------------------------------------------------------|
//! |      0 |   256 | `struct gsd_header`                                     |
//! |    256 |  4096 | index: `GSD_INITIAL_INDEX_SIZE` = 128 zeroed entries    |
//! |   4352 |  1024 | name list: `GSD_INITIAL_NAME_BUFFER_SIZE` zeroed bytes  |
//!
//! Chunk data is appended at the end of the file. An index entry
//! (`struct gsd_index_entry`, 32 bytes) is in use when its `location` is
//! non-zero; the reader finds the used prefix by binary search, requires
//! `frame` to be non-decreasing, and `gsd_find_chunk` binary-searches entries
//! sorted by `(frame, id)`. The version-2 name list holds the chunk names
//! back to back, each ending in one NUL; the first empty name ends the list,
//! and an entry's `id` is the position of its name in that list. When the index
//! or the name list is full, a larger copy is written at the end of the file
//! and the header is then rewritten to point at it (`gsd_expand_file_index`,
//! `gsd_flush_name_buffer`).
//!
//! # Crash safety
//!
//! The writer issues its writes in the order of `gsd_write_chunk` +
//! `gsd_end_frame` + `gsd_flush`. For frame `k` that is:
//!
//! 1. [`GsdWriter::write_chunk`], per chunk: one write of its data at the end
//!    of the file.
//! 2. [`GsdWriter::end_frame`]:
//!    1. if the frame uses new names: one write of them into the zero tail of
//!       the name list; or, when they do not fit, one write of the whole,
//!       larger list at the end of the file, a sync, and one 256-byte write of
//!       the header (new `namelist_location`, `namelist_allocated_entries`);
//!    2. a sync, so that the data is on disk before any entry points at it;
//!    3. if the index is full: the file is extended with a zeroed, larger
//!       index, the committed entries are written into it, a sync, one
//!       256-byte write of the header (new `index_location`,
//!       `index_allocated_entries`), a sync;
//!    4. one write of all of the frame's index entries, sorted by `id`, into
//!       the zero slots after the committed entries; a sync.
//!
//! A process killed at any point leaves a file that `gsd.fl.open` and
//! `gsd.hoomd.open` read with frames `0..k` complete (the file is cut, so to
//! speak, after any write of that sequence, or in the middle of a data or
//! name-list write):
//!
//! * Anywhere in 1 to 2.3, frame `k` is absent. Data writes land past the end
//!   of the file, outside anything the header points at, and the file only
//!   grows, so every committed entry still passes the reader's
//!   `location + size <= file_size` check. Names written in place into the
//!   zero tail only add names (possibly a torn one) that no entry refers to;
//!   the list still ends with an empty name and a NUL last byte. A relocated
//!   index or name list is complete and synced before the header points at
//!   it; until then the reader uses the old block, which still holds all
//!   committed content.
//! * Once the write of 2.4 has completed, frame `k` is present and complete,
//!   even if the kill comes before the final sync or before `end_frame`
//!   returns.
//!
//! The syncs (`fsync`, as `gsd_fsync`) extend this to an operating-system
//! crash or power loss: a frame is durable once `end_frame` returns.
//!
//! Not safe, in GSD as here:
//!
//! * A torn write 2.4: a frame's entries are one write of `32 * chunks` bytes
//!   which may straddle a page boundary, where a `write(2)` interrupted by
//!   SIGKILL can stop (after a power loss the unit is the device's atomic
//!   write size). Frame `k` can then be visible with only some of its chunks;
//!   `gsd.hoomd` would fill the missing ones from frame 0. The 256-byte header
//!   writes lie within the first page and cannot be torn by SIGKILL.
//! * A kill inside [`GsdWriter::create`]: the file may be empty, or zeros
//!   without the header, and is not yet a GSD file (no frame was complete).
//! * Cutting bytes off the end of a *finished* file (a truncated copy, a full
//!   disk that lost the tail) is not a crash state: the committed entries near
//!   the start of the file then point past the new end, and `gsd_open` rejects
//!   the whole file as corrupt.
//!
//! The tests replay every prefix of the recorded write sequence, and the first
//! half of every write, and check these properties.
//!
//! # Resuming
//!
//! [`GsdWriter::open_append`]`(path, k)` restores the file, and the writer,
//! to their state when frame `k - 1`'s `end_frame` returned, so that writing
//! the same frames `k, k + 1, ...` again gives the file a run never
//! interrupted would have written, byte for byte. It relies on this:
//!
//! * The layout (where the index and the name list are, how full they are,
//!   the file size) after any frame depends only on the frames' chunk sizes,
//!   names and write order, all in the index: a frame's data is contiguous at
//!   the end of the file, in write order; its new names take the next ids, in
//!   write order; then the growth rules above. `open_append` replays them
//!   over frames `0..k` and checks the file against the result.
//! * After frame `k - 1`, the writer changes only bytes at or past that
//!   layout's file size `F`, except: the header; the index the layout points
//!   at, past its `k`-frame entries (zero until then); and the name list the
//!   layout points at, past its names (zero until then). A relocated index or
//!   name list is a copy at the end of the file (so past `F`); the block it
//!   replaces stays in place, its committed part unchanged.
//!
//! So the old layout's blocks are still in the file even when the header now
//! points at later copies, and the restore is: zero those two tails, rewrite
//! the header, truncate the file to `F`. The writes are ordered so that a kill
//! (or a torn write) anywhere leaves a valid file whose index holds all of the
//! first `k` frames, possibly with some of the later ones, and running
//! `open_append` again finishes the job:
//!
//! 1. if the index to restore is the one in use and has later entries: a copy
//!    of its first `k` frames' entries, in a zeroed block of the same size,
//!    is appended past the end of the file; a sync; the header is pointed at
//!    it; a sync (zeroing entries in the index a reader uses could tear);
//! 2. the tail of the index to restore is zeroed, no longer in use; a sync;
//! 3. the header is pointed at that index; a sync;
//! 4. the tail of the name list to restore is zeroed; a sync (no visible
//!    entry uses those names; a torn zeroing ends the list early, after the
//!    names still used);
//! 5. the header is pointed at that name list; a sync;
//! 6. the file is truncated to `F`; a sync.
//!
//! Each step is skipped when there is nothing to change, so resuming a file
//! that ends with frame `k - 1` writes nothing.

use std::collections::HashMap;
use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::path::Path;

use anyhow::{anyhow, bail, ensure, Context, Result};

/// `GSD_MAGIC_ID`: the first 8 bytes of every GSD file.
const GSD_MAGIC_ID: u64 = 0x65DF_65DF_65DF_65DF;
/// `sizeof(struct gsd_header)`.
const HEADER_SIZE: u64 = 256;
/// `sizeof(struct gsd_index_entry)`.
const INDEX_ENTRY_SIZE: u64 = 32;
/// `GSD_NAME_SIZE`: the name list is allocated in multiples of this many bytes.
const NAME_SIZE: u64 = 64;
/// `GSD_INITIAL_INDEX_SIZE`: index entries allocated by a new file.
const INITIAL_INDEX_SIZE: u64 = 128;
/// `GSD_INITIAL_NAME_BUFFER_SIZE`: name-list bytes allocated by a new file.
const INITIAL_NAME_BUFFER_SIZE: u64 = 1024;
/// `GSD_RESERVED_BYTES`: the zero tail of the header.
const RESERVED_BYTES: usize = 80;
/// Longest application/schema string: the header fields are `char[64]`
/// including the NUL terminator.
const MAX_HEADER_STRING: usize = NAME_SIZE as usize - 1;
/// The name list stores ids as `uint16_t`, and `UINT16_MAX` means "not found".
const MAX_NAMES: usize = u16::MAX as usize;

/// `gsd_make_version`: major in the high 16 bits, minor in the low 16 bits.
const fn make_version(major: u32, minor: u32) -> u32 {
    (major << 16) | minor
}

/// The file layer version written to `gsd_header.gsd_version`. Version 2.0 is
/// the first with the packed name list; 2.1 only adds `GSD_TYPE_CHARACTER`,
/// which this writer does not produce.
const GSD_VERSION: u32 = make_version(2, 0);
/// The `hoomd` schema version written to `gsd_header.schema_version`.
const HOOMD_SCHEMA_VERSION: u32 = make_version(1, 4);

/// One chunk's elements; each variant is written with its `gsd_type` id.
#[derive(Clone, Copy, Debug)]
pub enum ChunkData<'a> {
    /// `GSD_TYPE_UINT8` = 1.
    U8(&'a [u8]),
    /// `GSD_TYPE_UINT32` = 3.
    U32(&'a [u32]),
    /// `GSD_TYPE_INT32` = 7.
    I32(&'a [i32]),
    /// `GSD_TYPE_FLOAT` = 9.
    F32(&'a [f32]),
    /// `GSD_TYPE_DOUBLE` = 10.
    F64(&'a [f64]),
    /// `GSD_TYPE_UINT64` = 4.
    U64(&'a [u64]),
    /// `GSD_TYPE_INT8` = 5.
    I8(&'a [i8]),
}

impl ChunkData<'_> {
    /// The `gsd_type` enumerator stored in `gsd_index_entry.type`.
    fn type_id(&self) -> u8 {
        match self {
            ChunkData::U8(_) => 1,
            ChunkData::U32(_) => 3,
            ChunkData::U64(_) => 4,
            ChunkData::I8(_) => 5,
            ChunkData::I32(_) => 7,
            ChunkData::F32(_) => 9,
            ChunkData::F64(_) => 10,
        }
    }

    fn element_count(&self) -> usize {
        match self {
            ChunkData::U8(v) => v.len(),
            ChunkData::U32(v) => v.len(),
            ChunkData::I32(v) => v.len(),
            ChunkData::F32(v) => v.len(),
            ChunkData::F64(v) => v.len(),
            ChunkData::U64(v) => v.len(),
            ChunkData::I8(v) => v.len(),
        }
    }

    /// The elements in row-major order, each little-endian.
    fn to_le_bytes(self) -> Vec<u8> {
        fn flat<T: Copy, const W: usize>(v: &[T], f: fn(T) -> [u8; W]) -> Vec<u8> {
            v.iter().flat_map(|&x| f(x)).collect()
        }
        match self {
            ChunkData::U8(v) => v.to_vec(),
            ChunkData::U32(v) => flat(v, u32::to_le_bytes),
            ChunkData::I32(v) => flat(v, i32::to_le_bytes),
            ChunkData::F32(v) => flat(v, f32::to_le_bytes),
            ChunkData::F64(v) => flat(v, f64::to_le_bytes),
            ChunkData::U64(v) => flat(v, u64::to_le_bytes),
            ChunkData::I8(v) => flat(v, i8::to_le_bytes),
        }
    }
}

/// The positioned-I/O primitives the writer needs. The file implements it; the
/// tests substitute a recorder to replay every crash state.
trait Storage: Send {
    fn write_at(&mut self, offset: u64, bytes: &[u8]) -> io::Result<()>;
    fn read_at(&mut self, offset: u64, buf: &mut [u8]) -> io::Result<()>;
    /// Extends the file with zeros, like `ftruncate` in `gsd_expand_file_index`.
    fn extend_to(&mut self, len: u64) -> io::Result<()>;
    /// Cuts the file to `len` bytes ([`GsdWriter::open_append`] only).
    fn truncate(&mut self, len: u64) -> io::Result<()>;
    /// The current length of the file.
    fn size(&mut self) -> io::Result<u64>;
    /// `gsd_fsync`.
    fn sync(&mut self) -> io::Result<()>;
}

impl Storage for File {
    fn write_at(&mut self, offset: u64, bytes: &[u8]) -> io::Result<()> {
        self.seek(SeekFrom::Start(offset))?;
        self.write_all(bytes)
    }

    fn read_at(&mut self, offset: u64, buf: &mut [u8]) -> io::Result<()> {
        self.seek(SeekFrom::Start(offset))?;
        self.read_exact(buf)
    }

    fn extend_to(&mut self, len: u64) -> io::Result<()> {
        self.set_len(len)
    }

    fn truncate(&mut self, len: u64) -> io::Result<()> {
        self.set_len(len)
    }

    fn size(&mut self) -> io::Result<u64> {
        Ok(self.metadata()?.len())
    }

    fn sync(&mut self) -> io::Result<()> {
        self.sync_all()
    }
}

/// The fields of `struct gsd_header` that change while writing, plus the
/// application name.
#[derive(Clone, Debug, PartialEq)]
struct Header {
    index_location: u64,
    index_allocated_entries: u64,
    namelist_location: u64,
    namelist_allocated_entries: u64,
    application: String,
}

impl Header {
    /// `struct gsd_header`: `magic`, `index_location`,
    /// `index_allocated_entries`, `namelist_location`,
    /// `namelist_allocated_entries` (u64 each), `schema_version`,
    /// `gsd_version` (u32 each), `application[64]`, `schema[64]` (NUL-padded)
    /// and `reserved[80]` (zero): 256 bytes.
    fn to_bytes(&self) -> [u8; HEADER_SIZE as usize] {
        let mut b = Vec::with_capacity(HEADER_SIZE as usize);
        for v in [
            GSD_MAGIC_ID,
            self.index_location,
            self.index_allocated_entries,
            self.namelist_location,
            self.namelist_allocated_entries,
        ] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&HOOMD_SCHEMA_VERSION.to_le_bytes());
        b.extend_from_slice(&GSD_VERSION.to_le_bytes());
        for s in [self.application.as_str(), "hoomd"] {
            let mut field = [0u8; NAME_SIZE as usize];
            field[..s.len()].copy_from_slice(s.as_bytes());
            b.extend_from_slice(&field);
        }
        b.extend_from_slice(&[0u8; RESERVED_BYTES]);
        b.try_into().expect("the header fields add up to 256 bytes")
    }
}

/// `struct gsd_index_entry`.
#[derive(Clone, Debug, PartialEq)]
struct IndexEntry {
    frame: u64,
    n: u64,
    location: u64,
    m: u32,
    id: u16,
    type_id: u8,
}

impl IndexEntry {
    /// `frame` (u64), `N` (u64), `location` (i64), `M` (u32), `id` (u16),
    /// `type` (u8), `flags` (u8, always 0): 32 bytes.
    fn to_bytes(&self) -> [u8; INDEX_ENTRY_SIZE as usize] {
        let mut b = [0u8; INDEX_ENTRY_SIZE as usize];
        b[0..8].copy_from_slice(&self.frame.to_le_bytes());
        b[8..16].copy_from_slice(&self.n.to_le_bytes());
        b[16..24].copy_from_slice(&self.location.to_le_bytes());
        b[24..28].copy_from_slice(&self.m.to_le_bytes());
        b[28..30].copy_from_slice(&self.id.to_le_bytes());
        b[30] = self.type_id;
        b
    }

    /// The inverse of [`Self::to_bytes`] (ignoring `flags`) for a 32-byte slice.
    fn from_bytes(b: &[u8]) -> IndexEntry {
        IndexEntry {
            frame: le_u64(b, 0),
            n: le_u64(b, 8),
            location: le_u64(b, 16),
            m: le_u32(b, 24),
            id: u16::from_le_bytes([b[28], b[29]]),
            type_id: b[30],
        }
    }
}

fn le_u64(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

/// `gsd_sizeof_type` for the types this writer produces.
fn type_width(type_id: u8) -> Option<u64> {
    match type_id {
        1 | 5 => Some(1),
        3 | 7 | 9 => Some(4),
        4 | 10 => Some(8),
        _ => None,
    }
}

/// The growth rule of `gsd_byte_buffer_append` for the name list: `None` when
/// `used` bytes fit in `allocated`, else the doubled allocation; the strict
/// `>=` leaves at least one NUL after the last name.
fn grown_namelist(allocated: u64, used: u64) -> Option<u64> {
    if used <= allocated {
        return None;
    }
    let mut grown = allocated * 2;
    while used >= grown {
        grown *= 2;
    }
    Some(grown)
}

/// The growth rule of `gsd_expand_file_index`: `None` when `required`
/// entries fit in `allocated`, else twice the size, doubled until larger than
/// `required`.
fn grown_index(allocated: u64, required: u64) -> Option<u64> {
    if required <= allocated {
        return None;
    }
    let mut grown = allocated * 2;
    while grown <= required {
        grown *= 2;
    }
    Some(grown)
}

/// Where the writer's blocks are, and how full they are, between frames. The
/// layout of a file is a function of the sizes, names and write order of its
/// frames' chunks alone, so [`GsdWriter::open_append`] recomputes it for any
/// frame from the index with [`Self::end_frame`], which mirrors
/// [`GsdWriter::end_frame`].
#[derive(Clone, Copy, Debug, PartialEq)]
struct Layout {
    index_location: u64,
    index_allocated_entries: u64,
    namelist_location: u64,
    namelist_allocated_entries: u64,
    /// [`GsdWriter::file_size`].
    file_size: u64,
    /// [`GsdWriter::index_entries`].
    index_entries: u64,
    /// [`GsdWriter::namelist_used`].
    namelist_used: u64,
}

impl Layout {
    /// `gsd_initialize_file`: the 128-entry index and the 1024-byte name list
    /// after the header.
    const INITIAL: Layout = Layout {
        index_location: HEADER_SIZE,
        index_allocated_entries: INITIAL_INDEX_SIZE,
        namelist_location: HEADER_SIZE + INITIAL_INDEX_SIZE * INDEX_ENTRY_SIZE,
        namelist_allocated_entries: INITIAL_NAME_BUFFER_SIZE / NAME_SIZE,
        file_size: HEADER_SIZE + INITIAL_INDEX_SIZE * INDEX_ENTRY_SIZE + INITIAL_NAME_BUFFER_SIZE,
        index_entries: 0,
        namelist_used: 0,
    };

    /// One frame of `chunks` chunks with `data` bytes of chunk data and
    /// `new_names` bytes of new names (NULs included): the data is appended,
    /// then the name list and the index relocated to the end of the file when
    /// they do not fit, as [`GsdWriter::flush_names`] and
    /// [`GsdWriter::reserve_index`] do.
    fn end_frame(&mut self, data: u64, new_names: u64, chunks: u64) {
        self.file_size += data;
        if new_names > 0 {
            let used = self.namelist_used + new_names;
            let allocated = self.namelist_allocated_entries * NAME_SIZE;
            if let Some(grown) = grown_namelist(allocated, used) {
                self.namelist_location = self.file_size;
                self.namelist_allocated_entries = grown / NAME_SIZE;
                self.file_size += grown;
            }
            self.namelist_used = used;
        }
        let required = self.index_entries + chunks;
        if let Some(grown) = grown_index(self.index_allocated_entries, required) {
            self.index_location = self.file_size;
            self.index_allocated_entries = grown;
            self.file_size += grown * INDEX_ENTRY_SIZE;
        }
        self.index_entries = required;
    }
}

/// Writes a GSD file frame by frame; see the module documentation for the
/// layout and the crash-safety guarantees.
pub struct GsdWriter {
    storage: Box<dyn Storage>,
    header: Header,
    /// Bytes in the file; chunk data and relocated blocks are appended here.
    file_size: u64,
    /// Index entries already in the file (committed frames).
    index_entries: u64,
    /// Name -> id for every name, including those first used in this frame.
    name_ids: HashMap<String, u16>,
    /// Bytes of the name list already in the file.
    namelist_used: u64,
    /// Names first used in the current frame, each NUL-terminated.
    new_names: Vec<u8>,
    /// Entries of the current frame, written at `end_frame`.
    pending: Vec<IndexEntry>,
    /// Completed frames; also the `frame` field of pending entries.
    frames: u64,
    /// Log names of frame 0, which `gsd.hoomd` falls back on for later frames.
    hoomd_log_names: Vec<String>,
    /// Set by a failed write: the writer's view of the file may then be wrong.
    poisoned: bool,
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
    fn with_storage(mut storage: Box<dyn Storage>, application: &str) -> Result<GsdWriter> {
        let initial = Layout::INITIAL;
        let header = Header {
            index_location: initial.index_location,
            index_allocated_entries: initial.index_allocated_entries,
            namelist_location: initial.namelist_location,
            namelist_allocated_entries: initial.namelist_allocated_entries,
            application: application.to_owned(),
        };
        let file_size = initial.file_size;
        // The zeroed index and name list exist before the header that points
        // at them, so no prefix of these writes is a GSD file with dangling
        // blocks.
        storage.extend_to(file_size)?;
        storage.write_at(0, &header.to_bytes())?;
        storage.sync()?;
        Ok(GsdWriter {
            storage,
            header,
            file_size,
            index_entries: 0,
            name_ids: HashMap::new(),
            namelist_used: 0,
            new_names: Vec::new(),
            pending: Vec::new(),
            frames: 0,
            hoomd_log_names: Vec::new(),
            poisoned: false,
        })
    }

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

    /// The application name in the file's header.
    pub fn application(&self) -> &str {
        &self.header.application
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
    fn resume(mut storage: Box<dyn Storage>, keep: u64) -> Result<GsdWriter> {
        let len = storage.size().context("reading the file length")?;
        ensure!(
            len >= HEADER_SIZE,
            "not a GSD file ({len} bytes, shorter than a GSD header)"
        );
        let mut raw = [0u8; HEADER_SIZE as usize];
        storage.read_at(0, &mut raw).context("reading the header")?;
        ensure!(
            le_u64(&raw, 0) == GSD_MAGIC_ID,
            "not a GSD file (no GSD magic number)"
        );
        let version = le_u32(&raw, 44);
        ensure!(
            version == GSD_VERSION,
            "GSD file layer version {}.{}, but this writer writes (and appends to) only 2.0",
            version >> 16,
            version & 0xFFFF
        );
        let c_string =
            |field: &[u8]| -> Vec<u8> { field.iter().copied().take_while(|&b| b != 0).collect() };
        let schema = String::from_utf8_lossy(&c_string(&raw[112..176])).into_owned();
        let schema_version = le_u32(&raw, 40);
        ensure!(
            schema == "hoomd" && schema_version == HOOMD_SCHEMA_VERSION,
            "GSD schema {schema:?} version {}.{}, not the hoomd 1.4 this writer writes",
            schema_version >> 16,
            schema_version & 0xFFFF
        );
        let application = String::from_utf8(c_string(&raw[48..112])).map_err(|_| {
            anyhow!("GSD application name is not UTF-8: not written by this writer")
        })?;
        let mut header = Header {
            index_location: le_u64(&raw, 8),
            index_allocated_entries: le_u64(&raw, 16),
            namelist_location: le_u64(&raw, 24),
            namelist_allocated_entries: le_u64(&raw, 32),
            application,
        };
        ensure!(
            header.application.len() <= MAX_HEADER_STRING && header.to_bytes() == raw,
            "GSD header (application {:?}) is not laid out as this writer writes it",
            header.application
        );

        let index = read_block(
            &mut *storage,
            len,
            header.index_location,
            header.index_allocated_entries,
            INDEX_ENTRY_SIZE,
            "index",
        )?;
        let mut entries: Vec<IndexEntry> = Vec::new();
        for raw_entry in index.chunks_exact(INDEX_ENTRY_SIZE as usize) {
            let e = IndexEntry::from_bytes(raw_entry);
            if e.location == 0 {
                break;
            }
            ensure!(
                e.to_bytes() == raw_entry,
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
        let names: Vec<&[u8]> = names_block
            .split(|&b| b == 0)
            .take_while(|n| !n.is_empty())
            .collect();

        // Replay the layout over the kept frames, checking that the file is
        // laid out as this writer lays it out.
        let mut layout = Layout::INITIAL;
        let mut name_ids = HashMap::new();
        let mut hoomd_log_names = Vec::new();
        let mut rest = &entries[..];
        for frame in 0..keep {
            let count = rest.iter().take_while(|e| e.frame == frame).count();
            let (this, tail) = rest.split_at(count);
            rest = tail;
            let mut spans = Vec::with_capacity(count);
            let mut new_names = 0;
            for e in this {
                let outside = || anyhow!("GSD frame {frame}: chunk {} lies outside the file", e.id);
                let width = type_width(e.type_id).ok_or_else(|| {
                    anyhow!(
                        "GSD frame {frame}: chunk type {} is not one this writer writes",
                        e.type_id
                    )
                })?;
                let size =
                    e.n.checked_mul(u64::from(e.m))
                        .and_then(|s| s.checked_mul(width))
                        .ok_or_else(outside)?;
                ensure!(
                    e.location.checked_add(size).is_some_and(|end| end <= len),
                    outside()
                );
                spans.push((e.location, size));
                let id = usize::from(e.id);
                let name = names.get(id).ok_or_else(|| {
                    anyhow!("GSD frame {frame}: chunk id {id} has no name in the name list")
                })?;
                let name = std::str::from_utf8(name).map_err(|_| {
                    anyhow!("GSD chunk name {id} is not UTF-8: not written by this writer")
                })?;
                if id >= name_ids.len() {
                    // Entries are sorted by id, so the new ids come in order.
                    ensure!(
                        id == name_ids.len(),
                        "GSD frame {frame}: name id {id} skips ids, unlike this writer"
                    );
                    name_ids.insert(name.to_owned(), e.id);
                    new_names += name.len() as u64 + 1;
                }
                if frame == 0 {
                    if let Some(log) = name.strip_prefix("log/") {
                        hoomd_log_names.push(log.to_owned());
                    }
                }
            }
            // Write order is location order; a zero-size chunk sits at the
            // location of the chunk written after it, so it sorts first.
            spans.sort_unstable();
            let mut at = layout.file_size;
            for (location, size) in spans {
                ensure!(
                    location == at,
                    "GSD frame {frame}: chunk data at {location}, where this writer would have put it at {at}"
                );
                at += size;
            }
            layout.end_frame(at - layout.file_size, new_names, count as u64);
        }
        let s = layout;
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

        // The blocks as they were after frame keep - 1: their committed parts
        // must still be intact, their tails may hold later frames' data.
        let committed = (s.index_entries * INDEX_ENTRY_SIZE) as usize;
        let kept_index = if header.index_location == s.index_location {
            index.clone()
        } else {
            read_block(
                &mut *storage,
                len,
                s.index_location,
                s.index_allocated_entries,
                INDEX_ENTRY_SIZE,
                "index",
            )?
        };
        let used = s.namelist_used as usize;
        let kept_names = if header.namelist_location == s.namelist_location {
            names_block.clone()
        } else {
            read_block(
                &mut *storage,
                len,
                s.namelist_location,
                s.namelist_allocated_entries,
                NAME_SIZE,
                "name list",
            )?
        };
        ensure!(
            kept_index[..committed] == index[..committed]
                && kept_names[..used] == names_block[..used],
            "GSD file's earlier index or name list does not hold the first {keep} frames"
        );
        let index_dirty = kept_index[committed..].iter().any(|&b| b != 0);
        let names_dirty = kept_names[used..].iter().any(|&b| b != 0);

        // Every state between these writes is a valid file with at least the
        // first `keep` frames: a reader only ever sees an index holding all of
        // them (possibly with later frames), and zeros go only into blocks the
        // header does not point at, or into a name-list tail that no visible
        // entry uses.
        fn write_header(storage: &mut dyn Storage, header: &Header) -> io::Result<()> {
            storage.write_at(0, &header.to_bytes())?;
            storage.sync()
        }
        (|| -> io::Result<()> {
            let index_bytes = s.index_allocated_entries * INDEX_ENTRY_SIZE;
            if index_dirty && header.index_location == s.index_location {
                // Zeroing the current index in place could tear; point the
                // header at a copy of the kept entries past the end first.
                storage.extend_to(len + index_bytes)?;
                storage.write_at(len, &index[..committed])?;
                storage.sync()?;
                header.index_location = len;
                header.index_allocated_entries = s.index_allocated_entries;
                write_header(&mut *storage, &header)?;
            }
            if index_dirty {
                let zeros = vec![0u8; kept_index.len() - committed];
                storage.write_at(s.index_location + committed as u64, &zeros)?;
                storage.sync()?;
            }
            if (header.index_location, header.index_allocated_entries)
                != (s.index_location, s.index_allocated_entries)
            {
                header.index_location = s.index_location;
                header.index_allocated_entries = s.index_allocated_entries;
                write_header(&mut *storage, &header)?;
            }
            if names_dirty {
                let zeros = vec![0u8; kept_names.len() - used];
                storage.write_at(s.namelist_location + used as u64, &zeros)?;
                storage.sync()?;
            }
            if (header.namelist_location, header.namelist_allocated_entries)
                != (s.namelist_location, s.namelist_allocated_entries)
            {
                header.namelist_location = s.namelist_location;
                header.namelist_allocated_entries = s.namelist_allocated_entries;
                write_header(&mut *storage, &header)?;
            }
            if storage.size()? != s.file_size {
                storage.truncate(s.file_size)?;
                storage.sync()?;
            }
            Ok(())
        })()
        .context("discarding the frames after the kept ones")?;

        Ok(GsdWriter {
            storage,
            header,
            file_size: s.file_size,
            index_entries: s.index_entries,
            name_ids,
            namelist_used: s.namelist_used,
            new_names: Vec::new(),
            pending: Vec::new(),
            frames: keep,
            hoomd_log_names,
            poisoned: false,
        })
    }

    /// Completed frames: those a reader of the file sees.
    pub fn frames(&self) -> u64 {
        self.frames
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
        let id = match self.name_ids.get(name) {
            Some(&id) => {
                ensure!(
                    !self.pending.iter().any(|e| e.id == id),
                    "GSD chunk {name} written twice in frame {}",
                    self.frames
                );
                id
            }
            None => {
                ensure!(
                    self.name_ids.len() < MAX_NAMES,
                    "GSD name list is full ({MAX_NAMES} names)"
                );
                let id = self.name_ids.len() as u16;
                self.name_ids.insert(name.to_owned(), id);
                self.new_names.extend_from_slice(name.as_bytes());
                self.new_names.push(0);
                id
            }
        };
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

    /// Writes one frame in the HOOMD schema (`gsd/hoomd.py`) and ends it.
    ///
    /// Every frame gets `configuration/step` (uint64, 1x1),
    /// `configuration/box` (float32, 6x1: `[Lx, Ly, 1, 0, 0, 0]`),
    /// `particles/N` (uint32, 1x1), `particles/position` (float32, Nx3),
    /// `particles/diameter` (float32, Nx1), `particles/typeid` (uint32, Nx1),
    /// `particles/image` (int32, Nx3) and one `log/<name>` (float64, 1x1) per
    /// log entry. Frame 0 also gets `configuration/dimensions` (uint8, 1x1 = 2)
    /// and `particles/types` (uint8, `types.len()` x (longest + 1), NUL-padded
    /// names); `gsd.hoomd` takes both from frame 0 for later frames. Later
    /// frames may only log names that frame 0 logged, because `gsd.hoomd`
    /// fills a name absent from a frame with frame 0's value and fails if
    /// frame 0 lacks it.
    pub fn write_hoomd_frame(&mut self, f: &HoomdFrame) -> Result<()> {
        let n = f.positions.len();
        ensure!(
            f.diameters.len() == n && f.typeid.len() == n && f.image.len() == n,
            "HOOMD frame: {n} positions but {} diameters, {} typeids, {} images",
            f.diameters.len(),
            f.typeid.len(),
            f.image.len()
        );
        let n_u32 = u32::try_from(n).context("HOOMD particles/N must fit in uint32")?;
        if let Some(&bad) = f.typeid.iter().find(|&&t| t as usize >= f.types.len()) {
            bail!("HOOMD frame: typeid {bad} but only {} types", f.types.len());
        }
        for (name, _) in f.log {
            ensure!(
                !name.is_empty() && !name.contains('\0'),
                "HOOMD log name {name:?} must be non-empty and contain no NUL"
            );
        }
        let first = self.frames == 0;
        if first {
            ensure!(
                f.types.iter().all(|t| !t.contains('\0')),
                "HOOMD type names must not contain NUL"
            );
        } else if let Some((name, _)) = f
            .log
            .iter()
            .find(|(name, _)| !self.hoomd_log_names.iter().any(|k| k == name))
        {
            bail!("HOOMD log/{name} was not logged in frame 0, so gsd.hoomd could not read it");
        }
        let rows = n as u64;
        if first {
            self.write_chunk("configuration/dimensions", 1, 1, ChunkData::U8(&[2]))?;
        }
        self.write_chunk("configuration/step", 1, 1, ChunkData::U64(&[f.step]))?;
        let box_ = [f.box_lx, f.box_ly, 0.0, 0.0, 0.0, 0.0];
        self.write_chunk("configuration/box", 6, 1, ChunkData::F32(&box_))?;
        self.write_chunk("particles/N", 1, 1, ChunkData::U32(&[n_u32]))?;
        if first {
            let (count, width, table) = type_table(f.types);
            self.write_chunk("particles/types", count, width, ChunkData::U8(&table))?;
        }
        let positions = ChunkData::F32(f.positions.as_flattened());
        self.write_chunk("particles/position", rows, 3, positions)?;
        self.write_chunk("particles/diameter", rows, 1, ChunkData::F32(f.diameters))?;
        self.write_chunk("particles/typeid", rows, 1, ChunkData::U32(f.typeid))?;
        let image = ChunkData::I32(f.image.as_flattened());
        self.write_chunk("particles/image", rows, 3, image)?;
        for (name, value) in f.log {
            self.write_chunk(&format!("log/{name}"), 1, 1, ChunkData::F64(&[*value]))?;
        }
        self.end_frame()?;
        if first {
            self.hoomd_log_names = f.log.iter().map(|(k, _)| k.to_string()).collect();
        }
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

/// Reads the `count * unit` bytes of a block at `at`, which must lie inside
/// the file of `len` bytes.
fn read_block(
    storage: &mut dyn Storage,
    len: u64,
    at: u64,
    count: u64,
    unit: u64,
    what: &str,
) -> Result<Vec<u8>> {
    let bytes = count
        .checked_mul(unit)
        .filter(|&b| at.checked_add(b).is_some_and(|end| end <= len) && at >= HEADER_SIZE)
        .ok_or_else(|| {
            anyhow!("GSD {what} at {at} ({count} x {unit} bytes) lies outside the file")
        })?;
    let mut block = vec![0u8; bytes as usize];
    storage
        .read_at(at, &mut block)
        .with_context(|| format!("reading the GSD {what}"))?;
    Ok(block)
}

/// The `particles/types` table: one row per type, each the UTF-8 name padded
/// with NULs to the longest name plus one, as `HOOMDTrajectory.append` does.
/// Returns (rows, columns, row-major bytes).
fn type_table(types: &[&str]) -> (u64, u32, Vec<u8>) {
    let width = types.iter().map(|t| t.len()).max().unwrap_or(0) + 1;
    let mut table = Vec::with_capacity(types.len() * width);
    for t in types {
        table.extend_from_slice(t.as_bytes());
        table.resize(table.len() + width - t.len(), 0);
    }
    (types.len() as u64, width as u32, table)
}

/// One frame in HOOMD schema for a 2D system.
pub struct HoomdFrame<'a> {
    /// `configuration/step`.
    pub step: u64,
    /// `configuration/box` is `[box_lx, box_ly, 0, 0, 0, 0]` (Lz = 0: a 2D box, as HOOMD v3+ writes it).
    pub box_lx: f32,
    /// See [`Self::box_lx`].
    pub box_ly: f32,
    /// `particles/position`: z = 0, centred box coordinates in [-L/2, L/2).
    pub positions: &'a [[f32; 3]],
    /// `particles/diameter`.
    pub diameters: &'a [f32],
    /// `particles/typeid`: indices into `types`.
    pub typeid: &'a [u32],
    /// `particles/image`.
    pub image: &'a [[i32; 3]],
    /// `particles/types`, written only in frame 0 (later frames ignore it).
    pub types: &'a [&'a str],
    /// Each as `log/<name>`, a 1x1 float64 chunk.
    pub log: &'a [(&'a str, f64)],
}

/// A reader of GSD files as this module writes them (file layer 2.x, little-endian), for
/// `foam movie`: the whole file is read into memory and its committed index entries
/// (those with a non-zero location, GSD's own rule) are parsed. A chunk absent from a
/// frame falls back to frame 0, as the HOOMD schema says.
pub struct GsdReader {
    bytes: Vec<u8>,
    names: Vec<String>,
    /// `(frame, name id, N, M, type, location)`.
    entries: Vec<(u64, u16, u64, u32, u8, u64)>,
}

impl GsdReader {
    pub fn open(path: &Path) -> Result<GsdReader> {
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        let bad = |what: &str| anyhow!("{}: not a readable GSD file ({what})", path.display());
        let u64_at = |b: &[u8], at: usize| -> Option<u64> {
            Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
        };
        if bytes.len() < HEADER_SIZE as usize || u64_at(&bytes, 0) != Some(GSD_MAGIC_ID) {
            return Err(bad("no GSD header"));
        }
        let index_at = u64_at(&bytes, 8).ok_or_else(|| bad("header"))? as usize;
        let index_len = u64_at(&bytes, 16).ok_or_else(|| bad("header"))? as usize;
        let names_at = u64_at(&bytes, 24).ok_or_else(|| bad("header"))? as usize;
        // namelist_allocated_entries counts 64-byte units
        let names_len =
            u64_at(&bytes, 32).ok_or_else(|| bad("header"))? as usize * NAME_SIZE as usize;
        let name_block = bytes
            .get(names_at..names_at.saturating_add(names_len))
            .ok_or_else(|| bad("name list outside the file"))?;
        let names = name_block
            .split(|&b| b == 0)
            .take_while(|n| !n.is_empty())
            .map(|n| String::from_utf8_lossy(n).into_owned())
            .collect();
        let mut entries = Vec::new();
        for k in 0..index_len {
            let at = index_at + k * INDEX_ENTRY_SIZE as usize;
            let e = bytes
                .get(at..at + INDEX_ENTRY_SIZE as usize)
                .ok_or_else(|| bad("index outside the file"))?;
            let location = u64_at(e, 16).unwrap_or(0);
            if location == 0 {
                break;
            }
            entries.push((
                u64_at(e, 0).unwrap_or(0),
                u16::from_le_bytes([e[28], e[29]]),
                u64_at(e, 8).unwrap_or(0),
                u32::from_le_bytes([e[24], e[25], e[26], e[27]]),
                e[30],
                location,
            ));
        }
        Ok(GsdReader {
            bytes,
            names,
            entries,
        })
    }

    /// Number of complete frames.
    pub fn frames(&self) -> u64 {
        self.entries.last().map_or(0, |e| e.0 + 1)
    }

    fn find(&self, frame: u64, name: &str) -> Option<&(u64, u16, u64, u32, u8, u64)> {
        let id = self.names.iter().position(|n| n == name)? as u16;
        let lookup = |f: u64| self.entries.iter().find(|e| e.0 == f && e.1 == id);
        lookup(frame).or_else(|| lookup(0))
    }

    /// A float32 or float64 chunk of `frame`, as f64, row-major.
    pub fn read_f64(&self, frame: u64, name: &str) -> Result<Vec<f64>> {
        let &(_, _, n, m, ty, at) = self
            .find(frame, name)
            .ok_or_else(|| anyhow!("frame {frame} has no chunk {name}"))?;
        let count = (n * m as u64) as usize;
        let width = match ty {
            9 => 4,
            10 => 8,
            _ => bail!("chunk {name} is not floating point (type {ty})"),
        };
        let data = self
            .bytes
            .get(at as usize..at as usize + count * width)
            .ok_or_else(|| anyhow!("chunk {name} of frame {frame} lies outside the file"))?;
        Ok(data
            .chunks_exact(width)
            .map(|c| {
                if width == 4 {
                    f32::from_le_bytes(c.try_into().expect("4 bytes")) as f64
                } else {
                    f64::from_le_bytes(c.try_into().expect("8 bytes"))
                }
            })
            .collect())
    }

    /// A uint32 chunk of `frame`.
    pub fn read_u32(&self, frame: u64, name: &str) -> Result<Vec<u32>> {
        let &(_, _, n, m, ty, at) = self
            .find(frame, name)
            .ok_or_else(|| anyhow!("frame {frame} has no chunk {name}"))?;
        ensure!(ty == 3, "chunk {name} is not uint32 (type {ty})");
        let count = (n * m as u64) as usize;
        let data = self
            .bytes
            .get(at as usize..at as usize + 4 * count)
            .ok_or_else(|| anyhow!("chunk {name} of frame {frame} lies outside the file"))?;
        Ok(data
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;
    use std::sync::{Arc, Mutex};

    /// A scratch path unique to this process and test.
    fn scratch(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("foam-gsd-{}-{name}", std::process::id()))
    }

    /// A fresh file for a storage wrapper, opened like `GsdWriter::create`.
    fn open_rw(path: &Path) -> File {
        let mut options = OpenOptions::new();
        options.read(true).write(true).create(true).truncate(true);
        options.open(path).unwrap()
    }

    fn u64_at(b: &[u8], at: usize) -> u64 {
        u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
    }

    fn u32_at(b: &[u8], at: usize) -> u32 {
        u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
    }

    /// (frame, N, location, M, id, type) of a used index entry.
    type Entry = (u64, u64, u64, u32, u16, u8);

    /// What the reader would see in a file image.
    #[derive(Debug)]
    struct Parsed {
        names: Vec<String>,
        entries: Vec<Entry>,
        frames: u64,
        index_allocated: u64,
    }

    /// Opens an image the way `gsd_initialize_handle` and
    /// `gsd_index_buffer_map` do, but checks every index entry rather than the
    /// binary-search samples, and additionally requires the entries to be
    /// strictly sorted by (frame, id), frames to start at 0 without gaps, and
    /// every slot after the used ones to be all zero.
    fn parse(b: &[u8]) -> std::result::Result<Parsed, String> {
        parse_with(b, true)
    }

    /// [`parse`], optionally (`zero_tail` false) accepting, as GSD does,
    /// non-zero bytes in slots after the first entry with location 0.
    fn parse_with(b: &[u8], zero_tail: bool) -> std::result::Result<Parsed, String> {
        let size = b.len() as u64;
        if size < HEADER_SIZE || u64_at(b, 0) != GSD_MAGIC_ID {
            return Err("not a GSD file".into());
        }
        let gsd_version = u32_at(b, 44);
        if gsd_version != make_version(2, 0) || u32_at(b, 40) != HOOMD_SCHEMA_VERSION {
            return Err(format!("versions {gsd_version:#x} {:#x}", u32_at(b, 40)));
        }
        if &b[112..118] != b"hoomd\0" || b[176..256].iter().any(|&x| x != 0) {
            return Err("schema or reserved bytes".into());
        }
        let (index_location, index_allocated) = (u64_at(b, 8), u64_at(b, 16));
        let (names_location, names_allocated) = (u64_at(b, 24), u64_at(b, 32));
        if names_location + names_allocated * NAME_SIZE > size {
            return Err("name list outside the file".into());
        }
        let list =
            &b[names_location as usize..(names_location + names_allocated * NAME_SIZE) as usize];
        if list.last() != Some(&0) {
            return Err("name list does not end in NUL".into());
        }
        let names: Vec<String> = list
            .split(|&c| c == 0)
            .take_while(|s| !s.is_empty())
            .map(|s| String::from_utf8(s.to_vec()).unwrap())
            .collect();
        if index_location + index_allocated * INDEX_ENTRY_SIZE > size {
            return Err("index outside the file".into());
        }
        let mut entries: Vec<Entry> = Vec::new();
        let mut in_use = true;
        for k in 0..index_allocated {
            let e = &b[(index_location + k * INDEX_ENTRY_SIZE) as usize..][..32];
            let location = u64_at(e, 16);
            if location == 0 {
                in_use = false;
            }
            if !in_use {
                if zero_tail && e.iter().any(|&x| x != 0) {
                    return Err(format!("non-zero slot {k} after the used entries"));
                }
                continue;
            }
            let (frame, n, m) = (u64_at(e, 0), u64_at(e, 8), u32_at(e, 24));
            let (id, type_id) = (u16::from_le_bytes([e[28], e[29]]), e[30]);
            let Some(width) = type_width(type_id) else {
                return Err(format!("entry {k}: type {type_id}"));
            };
            if location + n * u64::from(m) * width > size
                || frame >= index_allocated
                || usize::from(id) >= names.len()
                || e[31] != 0
            {
                return Err(format!("entry {k} invalid"));
            }
            if let Some(&(pf, .., pid, _)) = entries.last() {
                if (frame, id) <= (pf, pid) || frame > pf + 1 {
                    return Err(format!("entry {k} out of order"));
                }
            } else if frame != 0 {
                return Err("first entry is not frame 0".into());
            }
            entries.push((frame, n, location, m, id, type_id));
        }
        let frames = entries.last().map_or(0, |e| e.0 + 1);
        Ok(Parsed {
            names,
            entries,
            frames,
            index_allocated,
        })
    }

    /// The bytes of chunk `name` in `frame`, as `gsd_find_chunk` +
    /// `gsd_read_chunk` would return them.
    fn chunk<'b>(b: &'b [u8], p: &Parsed, frame: u64, name: &str) -> Option<&'b [u8]> {
        let id = p.names.iter().position(|n| n == name)? as u16;
        let &(_, n, location, m, _, t) = p.entries.iter().find(|e| e.0 == frame && e.4 == id)?;
        let width = type_width(t)?;
        Some(&b[location as usize..][..(n * u64::from(m) * width) as usize])
    }

    /// Frame `k` of a deterministic test trajectory of `n` particles.
    struct Sample {
        positions: Vec<[f32; 3]>,
        diameters: Vec<f32>,
        typeid: Vec<u32>,
        image: Vec<[i32; 3]>,
    }

    fn sample(k: u64, n: usize) -> Sample {
        let x = |i: usize, c: f32| ((i as f32 * 0.37 + k as f32 * 0.11 + c) % 4.0) - 2.0;
        Sample {
            positions: (0..n).map(|i| [x(i, 0.0), x(i, 1.3), 0.0]).collect(),
            diameters: (0..n).map(|i| 0.8 + 0.01 * i as f32).collect(),
            typeid: (0..n).map(|i| (i % 2) as u32).collect(),
            image: (0..n).map(|i| [i as i32 - 1, -(k as i32), 0]).collect(),
        }
    }

    const TYPES: [&str; 2] = ["small", "B"];

    fn write_sample(w: &mut GsdWriter, k: u64, n: usize, logs: &[&str]) -> Result<()> {
        let s = sample(k, n);
        let log: Vec<(&str, f64)> = logs
            .iter()
            .enumerate()
            .map(|(j, name)| (*name, k as f64 + 0.25 * j as f64))
            .collect();
        w.write_hoomd_frame(&HoomdFrame {
            step: 1000 * k,
            box_lx: 4.0,
            box_ly: 4.0 + k as f32,
            positions: &s.positions,
            diameters: &s.diameters,
            typeid: &s.typeid,
            image: &s.image,
            types: &TYPES,
            log: &log,
        })
    }

    fn f32s(b: &[u8]) -> Vec<f32> {
        b.chunks(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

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
    fn invalid_input_is_rejected() {
        let path = scratch("invalid.gsd");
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
        let frame = |typeid: &'static [u32], log: &'static [(&'static str, f64)]| HoomdFrame {
            step: 0,
            box_lx: 1.0,
            box_ly: 1.0,
            positions: &[[0.0; 3]; 2],
            diameters: &[1.0; 2],
            typeid,
            image: &[[0; 3]; 2],
            types: &["A"],
            log,
        };
        // Frame 1 of this file; the hoomd checks do not depend on the frame.
        assert!(w.write_hoomd_frame(&frame(&[0, 1], &[])).is_err(), "typeid");
        assert_eq!(w.frames(), 1);
        drop(w);

        let mut w = GsdWriter::create(&path, "foam-test").unwrap();
        w.write_hoomd_frame(&frame(&[0, 0], &[("e", 1.0)])).unwrap();
        assert!(w.write_hoomd_frame(&frame(&[0, 0], &[("f", 1.0)])).is_err());
        w.write_hoomd_frame(&frame(&[0, 0], &[])).unwrap();
        assert_eq!(w.frames(), 2);
        drop(w);
        let b = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(parse(&b).unwrap().frames, 2);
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

    enum Op {
        Write(u64, Vec<u8>),
        /// `set_len`: an extension with zeros, or a truncation.
        SetLen(u64),
        Sync,
    }

    /// Records every operation, in order, so that tests can rebuild the file
    /// as it would be after a kill between (or inside) any two of them.
    struct Recorder {
        file: File,
        ops: Arc<Mutex<Vec<Op>>>,
    }

    impl Storage for Recorder {
        fn write_at(&mut self, offset: u64, bytes: &[u8]) -> io::Result<()> {
            self.ops
                .lock()
                .unwrap()
                .push(Op::Write(offset, bytes.to_vec()));
            Storage::write_at(&mut self.file, offset, bytes)
        }

        fn read_at(&mut self, offset: u64, buf: &mut [u8]) -> io::Result<()> {
            Storage::read_at(&mut self.file, offset, buf)
        }

        fn extend_to(&mut self, len: u64) -> io::Result<()> {
            self.ops.lock().unwrap().push(Op::SetLen(len));
            self.file.extend_to(len)
        }

        fn truncate(&mut self, len: u64) -> io::Result<()> {
            self.ops.lock().unwrap().push(Op::SetLen(len));
            Storage::truncate(&mut self.file, len)
        }

        fn size(&mut self) -> io::Result<u64> {
            self.file.size()
        }

        fn sync(&mut self) -> io::Result<()> {
            self.ops.lock().unwrap().push(Op::Sync);
            Ok(())
        }
    }

    /// The file after `ops[..done]` and the first `torn` bytes of `ops[done]`.
    fn replay(ops: &[Op], done: usize, torn: usize) -> Vec<u8> {
        replay_from(Vec::new(), ops, done, torn)
    }

    /// [`replay`] on a file that held `b` before `ops`.
    fn replay_from(mut b: Vec<u8>, ops: &[Op], done: usize, torn: usize) -> Vec<u8> {
        let apply = |b: &mut Vec<u8>, op: &Op, limit: usize| match op {
            Op::Write(at, bytes) => {
                let bytes = &bytes[..limit.min(bytes.len())];
                let end = *at as usize + bytes.len();
                if b.len() < end {
                    b.resize(end, 0);
                }
                b[*at as usize..end].copy_from_slice(bytes);
            }
            Op::SetLen(len) => b.resize(*len as usize, 0),
            Op::Sync => {}
        };
        for op in &ops[..done] {
            apply(&mut b, op, usize::MAX);
        }
        if torn > 0 {
            apply(&mut b, &ops[done], torn);
        }
        b
    }

    /// Minimal JSON of what `tests/python/check_gsd.py` should find in a file
    /// holding the first `frames` frames of the crash-test trajectory.
    fn expected_json(frames: u64, n: usize, logs: &[&str]) -> String {
        let frame = |k: u64| {
            let s = sample(k, n);
            let log: Vec<String> = logs
                .iter()
                .enumerate()
                .map(|(j, name)| format!("\"{name}\": {:?}", k as f64 + 0.25 * j as f64))
                .collect();
            format!(
                "{{\"step\": {}, \"box\": [4.0, {:?}, 0.0, 0.0, 0.0, 0.0], \"position\": {:?}, \
                 \"diameter\": {:?}, \"typeid\": {:?}, \"image\": {:?}, \"log\": {{{}}}}}",
                1000 * k,
                4.0 + k as f32,
                s.positions,
                s.diameters,
                s.typeid,
                s.image,
                log.join(", ")
            )
        };
        let mut json = format!("{{\"frames\": {frames}, \"N\": {n}, \"types\": {TYPES:?}");
        if frames > 0 {
            json += &format!(", \"first\": {}, \"last\": {}", frame(0), frame(frames - 1));
        }
        json + "}"
    }

    /// Replays every prefix of the writes of a trajectory whose frames grow
    /// the name list and the index, plus the first half of every write, and
    /// checks that each image is a valid file holding exactly the frames whose
    /// index write it contains, the last of them intact. A torn write of a
    /// frame's index entries, the documented exception, must still open and
    /// show either the previous or the new frame count.
    ///
    /// With `FOAM_GSD_CRASH_DIR` set, every image checked exactly (all but
    /// the torn index writes and the non-GSD states inside `create`) is also
    /// written there with its expected content, for
    /// `tests/python/check_gsd.py`.
    #[test]
    fn every_crash_state_holds_exactly_the_completed_frames() {
        let path = scratch("crash.gsd");
        let ops = Arc::new(Mutex::new(Vec::new()));
        let recorder = Recorder {
            file: open_rw(&path),
            ops: Arc::clone(&ops),
        };
        let mut w = GsdWriter::with_storage(Box::new(recorder), "foam-test").unwrap();
        let created = ops.lock().unwrap().len();
        // Frame 0's 33 names fill 751 of the 1024 name-list bytes; each later
        // frame adds a 79-byte name (ignored by gsd.hoomd), so the list is
        // appended in place, relocated in frame 4, and appended in place again.
        // 33 chunks in frame 0 and 32 in later ones outgrow the 128- and
        // 256-entry index in frames 3 and 7.
        let logs: Vec<String> = (0..24).map(|j| format!("observable_number_{j}")).collect();
        let logs: Vec<&str> = logs.iter().map(String::as_str).collect();
        let (n, frames) = (4, 8);
        // Index of the op that makes each frame visible: `end_frame` ends
        // with the write of the frame's index entries and a sync.
        let mut commits = Vec::new();
        for k in 0..frames {
            if k > 0 {
                let extra = format!("extra/{k}/{}", "x".repeat(70));
                w.write_chunk(&extra, 1, 1, ChunkData::U64(&[k])).unwrap();
            }
            write_sample(&mut w, k, n, &logs).unwrap();
            commits.push(ops.lock().unwrap().len() - 2);
        }
        drop(w);
        std::fs::remove_file(&path).unwrap();
        let ops = ops.lock().unwrap();
        for &c in &commits {
            assert!(matches!((&ops[c], &ops[c + 1]), (Op::Write(..), Op::Sync)));
        }
        let final_image = replay(&ops, ops.len(), 0);
        let grown = parse(&final_image).unwrap();
        assert_eq!(u64_at(&final_image, 16), 512, "index grown twice");
        assert_eq!(u64_at(&final_image, 32), 32, "name list grown once");
        assert_eq!(grown.frames, frames);

        let dump = std::env::var_os("FOAM_GSD_CRASH_DIR").map(PathBuf::from);
        // Frames whose index write is among the first `done` ops.
        let visible = |done: usize| commits.iter().filter(|&&c| c < done).count() as u64;
        for done in 0..=ops.len() {
            let halves = match ops.get(done) {
                Some(Op::Write(_, bytes)) if bytes.len() > 1 => vec![0, bytes.len() / 2],
                _ => vec![0],
            };
            for torn in halves {
                let image = replay(&ops, done, torn);
                let before = visible(done);
                if torn > 0 && commits.contains(&done) {
                    // The documented exception: a torn index write may show
                    // the frame with only some of its chunks, but the file
                    // still opens.
                    let p = parse_with(&image, false).unwrap();
                    assert!(p.frames == before || p.frames == before + 1);
                    continue;
                }
                let p = match parse(&image) {
                    Ok(p) => p,
                    // The documented exception: a kill inside `create`.
                    Err(_) if done < created => continue,
                    Err(e) => panic!("op {done}+{torn}: {e}"),
                };
                assert_eq!(p.frames, before, "op {done}+{torn}");
                if before > 0 {
                    let pos = f32s(chunk(&image, &p, before - 1, "particles/position").unwrap());
                    assert_eq!(pos, sample(before - 1, n).positions.as_flattened());
                }
                if let Some(dir) = &dump {
                    std::fs::create_dir_all(dir).unwrap();
                    let stem = dir.join(format!("crash-{done:04}-{torn}"));
                    std::fs::write(stem.with_extension("gsd"), &image).unwrap();
                    let json = expected_json(before, n, &logs);
                    std::fs::write(stem.with_extension("json"), json).unwrap();
                }
            }
        }
    }

    #[test]
    fn reader_reads_back_what_the_writer_wrote() {
        let path = scratch("reader_round_trip");
        let mut w = GsdWriter::create(&path, "test").unwrap();
        for k in 0..3u64 {
            let pos: Vec<[f32; 3]> = (0..5).map(|i| [i as f32 + k as f32, -1.5, 0.0]).collect();
            w.write_hoomd_frame(&HoomdFrame {
                step: k,
                box_lx: 10.0,
                box_ly: 8.0,
                positions: &pos,
                diameters: &[1.0, 2.0, 1.5, 0.5, 1.0],
                typeid: &[0, 1, 2, 0, 0],
                image: &[[0; 3]; 5],
                types: &["interior", "bottom", "top"],
                log: &[("foam/strain", 0.5 * k as f64)],
            })
            .unwrap();
        }
        let r = GsdReader::open(&path).unwrap();
        assert_eq!(r.frames(), 3);
        let p = r.read_f64(2, "particles/position").unwrap();
        assert_eq!(&p[..3], &[2.0, -1.5, 0.0]);
        assert_eq!(r.read_f64(1, "log/foam/strain").unwrap(), vec![0.5]);
        assert_eq!(
            r.read_u32(2, "particles/typeid").unwrap(),
            vec![0, 1, 2, 0, 0]
        );
        assert_eq!(
            r.read_f64(0, "configuration/box").unwrap()[..2],
            [10.0, 8.0]
        );
        assert!(r.read_f64(0, "particles/nothing").is_err());
        assert!(GsdReader::open(Path::new("/nonexistent.gsd")).is_err());
    }

    /// An in-memory file; records its operations when `ops` is set.
    struct Mem {
        bytes: Arc<Mutex<Vec<u8>>>,
        ops: Option<Arc<Mutex<Vec<Op>>>>,
    }

    impl Mem {
        fn record(&self, op: Op) {
            if let Some(ops) = &self.ops {
                ops.lock().unwrap().push(op);
            }
        }

        fn set_len(&mut self, len: u64) -> io::Result<()> {
            self.record(Op::SetLen(len));
            self.bytes.lock().unwrap().resize(len as usize, 0);
            Ok(())
        }
    }

    impl Storage for Mem {
        fn write_at(&mut self, offset: u64, bytes: &[u8]) -> io::Result<()> {
            self.record(Op::Write(offset, bytes.to_vec()));
            let mut b = self.bytes.lock().unwrap();
            let end = offset as usize + bytes.len();
            if b.len() < end {
                b.resize(end, 0);
            }
            b[offset as usize..end].copy_from_slice(bytes);
            Ok(())
        }

        fn read_at(&mut self, offset: u64, buf: &mut [u8]) -> io::Result<()> {
            let b = self.bytes.lock().unwrap();
            let src = b
                .get(offset as usize..offset as usize + buf.len())
                .ok_or_else(|| io::Error::from(io::ErrorKind::UnexpectedEof))?;
            buf.copy_from_slice(src);
            Ok(())
        }

        fn extend_to(&mut self, len: u64) -> io::Result<()> {
            self.set_len(len)
        }

        fn truncate(&mut self, len: u64) -> io::Result<()> {
            self.set_len(len)
        }

        fn size(&mut self) -> io::Result<u64> {
            Ok(self.bytes.lock().unwrap().len() as u64)
        }

        fn sync(&mut self) -> io::Result<()> {
            self.record(Op::Sync);
            Ok(())
        }
    }

    const RESUME_LOGS: [&str; 3] = ["energy", "pressure", "strain"];

    /// Frame `k` of the resume tests' trajectory: 12 chunks in frame 0, 10 in
    /// later even frames, and 11 in odd ones, whose extra chunk has a new
    /// 100-byte name (ignored by `gsd.hoomd`). The 128 entries are full after
    /// frame 11 and the 256 after frame 23, so the index grows in frames 12
    /// and 24; frame 0's 196 bytes of names and 100 per odd frame outgrow the
    /// 1024-byte name list in frame 17.
    fn write_resume_frame(w: &mut GsdWriter, k: u64) -> Result<()> {
        if k % 2 == 1 {
            let name = format!("extra/{k:02}/{}", "y".repeat(90));
            w.write_chunk(&name, 1, 1, ChunkData::U64(&[k]))?;
        }
        write_sample(w, k, 3, &RESUME_LOGS)
    }

    /// A run of the resume trajectory written in one go, in memory.
    struct Run {
        ops: Vec<Op>,
        /// `ends[k]`: the number of ops once frames `0..k` are written
        /// (`ends[0]`: once `create` returned).
        ends: Vec<usize>,
        /// Frames whose `end_frame` relocated the index.
        index_growth: Vec<u64>,
        /// Frames whose `end_frame` relocated the name list.
        names_growth: Vec<u64>,
    }

    impl Run {
        /// The file after its first `k` frames: a file of exactly `k` frames.
        fn image(&self, k: u64) -> Vec<u8> {
            replay(&self.ops, self.ends[k as usize], 0)
        }

        /// Frames whose index write is among the first `done` ops.
        fn visible(&self, done: usize) -> u64 {
            // Each `end_frame` ends with the write of the entries and a sync.
            self.ends[1..].iter().filter(|&&e| e - 2 < done).count() as u64
        }

        /// `keep` values worth testing for a file showing `visible` frames:
        /// 0, the last few, and both sides of every growth.
        fn keeps(&self, visible: u64) -> Vec<u64> {
            let mut keeps = vec![
                0,
                visible,
                visible.saturating_sub(1),
                visible.saturating_sub(3),
            ];
            for &g in self.index_growth.iter().chain(&self.names_growth) {
                keeps.extend([g, g + 1]);
            }
            keeps.retain(|&k| k <= visible);
            keeps.sort_unstable();
            keeps.dedup();
            keeps
        }
    }

    fn uninterrupted(frames: u64) -> Run {
        let ops = Arc::new(Mutex::new(Vec::new()));
        let mem = Mem {
            bytes: Arc::new(Mutex::new(Vec::new())),
            ops: Some(Arc::clone(&ops)),
        };
        let mut w = GsdWriter::with_storage(Box::new(mem), "foam-test").unwrap();
        let mut ends = vec![ops.lock().unwrap().len()];
        let (mut index_growth, mut names_growth) = (Vec::new(), Vec::new());
        for k in 0..frames {
            let before = w.header.clone();
            write_resume_frame(&mut w, k).unwrap();
            if w.header.index_location != before.index_location {
                index_growth.push(k);
            }
            if w.header.namelist_location != before.namelist_location {
                names_growth.push(k);
            }
            ends.push(ops.lock().unwrap().len());
        }
        drop(w);
        let ops = std::mem::take(&mut *ops.lock().unwrap());
        Run {
            ops,
            ends,
            index_growth,
            names_growth,
        }
    }

    /// Resumes `image` after `keep` frames (in memory) and writes the
    /// trajectory's frames `keep..frames`; returns the file.
    fn resume_and_finish(image: Vec<u8>, keep: u64, frames: u64) -> Result<Vec<u8>> {
        let bytes = Arc::new(Mutex::new(image));
        let mem = Mem {
            bytes: Arc::clone(&bytes),
            ops: None,
        };
        let mut w = GsdWriter::resume(Box::new(mem), keep)?;
        assert_eq!((w.frames(), w.application()), (keep, "foam-test"));
        for k in keep..frames {
            write_resume_frame(&mut w, k)?;
        }
        drop(w);
        let b = std::mem::take(&mut *bytes.lock().unwrap());
        Ok(b)
    }

    #[test]
    fn resume_trajectory_grows_the_index_and_the_name_list() {
        let run = uninterrupted(30);
        assert_eq!(run.index_growth, [12, 24]);
        assert_eq!(run.names_growth, [17]);
        let p = parse(&run.image(30)).unwrap();
        assert_eq!((p.frames, p.index_allocated), (30, 512));
    }

    /// Through the file API: a run killed after its checkpoint at frame `k`
    /// (with 0 to 3 further frames, the last possibly unfinished) and resumed
    /// from it ends with the same file as a run never interrupted.
    #[test]
    fn open_append_continues_a_file_byte_for_byte() {
        let frames = 26;
        let run = uninterrupted(frames);
        let a = scratch("resume-a.gsd");
        let mut w = GsdWriter::create(&a, "foam-test").unwrap();
        for k in 0..frames {
            write_resume_frame(&mut w, k).unwrap();
        }
        drop(w);
        let a_bytes = std::fs::read(&a).unwrap();
        std::fs::remove_file(&a).unwrap();
        assert!(
            a_bytes == run.image(frames),
            "file and memory writers agree"
        );

        let b = scratch("resume-b.gsd");
        let mut keeps = vec![0, 1, frames];
        for &g in run.index_growth.iter().chain(&run.names_growth) {
            keeps.extend([g - 1, g, g + 1]);
        }
        for keep in keeps {
            for (extra, unfinished) in [(0, false), (0, true), (3, true)] {
                let mut w = GsdWriter::create(&b, "foam-test").unwrap();
                for k in 0..keep + extra {
                    write_resume_frame(&mut w, k).unwrap();
                }
                if unfinished {
                    w.write_chunk("unfinished/frame", 1, 1, ChunkData::U8(&[1]))
                        .unwrap();
                    w.write_chunk("configuration/step", 1, 1, ChunkData::U64(&[7]))
                        .unwrap();
                }
                drop(w);
                let mut w = GsdWriter::open_append(&b, keep).unwrap();
                assert_eq!(w.frames(), keep);
                for k in keep..frames {
                    write_resume_frame(&mut w, k).unwrap();
                }
                drop(w);
                let b_bytes = std::fs::read(&b).unwrap();
                assert!(
                    b_bytes == a_bytes,
                    "keep {keep}, {extra} extra frames, unfinished {unfinished}"
                );
            }
        }
        std::fs::remove_file(&b).unwrap();
    }

    /// A run killed anywhere after its checkpoint (every prefix of the
    /// uninterrupted run's writes, and the first half of every write,
    /// including those that relocate the index or the name list) and resumed
    /// from any checkpoint it had passed ends with the uninterrupted file.
    #[test]
    fn open_append_resumes_from_every_crash_state() {
        let frames = 26;
        let run = uninterrupted(frames);
        let full = run.image(frames);
        let mut resumed = 0;
        for done in run.ends[0]..=run.ops.len() {
            let halves = match run.ops.get(done) {
                Some(Op::Write(_, bytes)) if bytes.len() > 1 => vec![0, bytes.len() / 2],
                _ => vec![0],
            };
            for torn in halves {
                let image = replay(&run.ops, done, torn);
                // A checkpoint is taken after `end_frame` returned, so a torn
                // index write is never kept.
                for keep in run.keeps(run.visible(done)) {
                    let out = resume_and_finish(image.clone(), keep, frames)
                        .unwrap_or_else(|e| panic!("op {done}+{torn}, keep {keep}: {e:#}"));
                    assert!(out == full, "op {done}+{torn}, keep {keep}");
                    resumed += 1;
                }
            }
        }
        assert!(resumed > 1000, "{resumed}");
    }

    /// Every prefix of `open_append`'s own writes, and the first half of
    /// each, is a valid file holding at least the kept frames, intact; and
    /// `open_append` on it gives the file of exactly the kept frames.
    ///
    /// With `FOAM_GSD_CRASH_DIR` set, every such image is also written there
    /// (`resume-*.gsd`) with its expected content, for
    /// `tests/python/check_gsd.py`.
    #[test]
    fn a_kill_inside_open_append_keeps_the_kept_frames() {
        let frames = 26;
        let run = uninterrupted(frames);
        let dump = std::env::var_os("FOAM_GSD_CRASH_DIR").map(PathBuf::from);
        // Files killed after their checkpoint: between any two writes of the
        // frames that grow the index or the name list, and after the last.
        let mut sources = vec![run.ops.len()];
        for &g in run.index_growth.iter().chain(&run.names_growth) {
            sources.extend(run.ends[g as usize]..run.ends[g as usize + 1]);
        }
        let mut checked = 0;
        for done in sources {
            let source = replay(&run.ops, done, 0);
            let original = parse(&source).unwrap();
            for keep in run.keeps(run.visible(done)) {
                let target = run.image(keep);
                let ops = Arc::new(Mutex::new(Vec::new()));
                let bytes = Arc::new(Mutex::new(source.clone()));
                let mem = Mem {
                    bytes: Arc::clone(&bytes),
                    ops: Some(Arc::clone(&ops)),
                };
                let w = GsdWriter::resume(Box::new(mem), keep).unwrap();
                drop(w);
                assert!(*bytes.lock().unwrap() == target, "op {done}, keep {keep}");
                let ops = ops.lock().unwrap();
                if source == target {
                    assert!(ops.is_empty(), "an intact file is not written");
                }
                let kept = original.entries.iter().filter(|e| e.0 < keep).count();
                for done2 in 0..=ops.len() {
                    let halves = match ops.get(done2) {
                        Some(Op::Write(_, bytes)) if bytes.len() > 1 => vec![0, bytes.len() / 2],
                        _ => vec![0],
                    };
                    for torn in halves {
                        let image = replay_from(source.clone(), &ops, done2, torn);
                        let at = format!("op {done}, keep {keep}, op {done2}+{torn}");
                        let p = parse(&image).unwrap_or_else(|e| panic!("{at}: {e}"));
                        assert!(keep <= p.frames && p.frames <= original.frames, "{at}");
                        assert_eq!(p.entries[..kept], original.entries[..kept], "{at}");
                        for &(_, n, location, m, _, t) in &p.entries[..kept] {
                            let span = location as usize
                                ..(location + n * u64::from(m) * type_width(t).unwrap()) as usize;
                            assert!(image[span.clone()] == source[span], "{at}");
                        }
                        if let Some(dir) = &dump {
                            std::fs::create_dir_all(dir).unwrap();
                            let name = format!("resume-{done:04}-{keep:02}-{done2:02}-{torn}");
                            let stem = dir.join(name);
                            std::fs::write(stem.with_extension("gsd"), &image).unwrap();
                            let json = expected_json(p.frames, 3, &RESUME_LOGS);
                            std::fs::write(stem.with_extension("json"), json).unwrap();
                        }
                        let again = resume_and_finish(image, keep, keep).unwrap();
                        assert!(again == target, "{at}: resumed again");
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 500, "{checked}");
    }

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
}
