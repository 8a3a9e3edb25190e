//! A native writer and reader of GSD files (file layer version 2.0) in the
//! HOOMD schema.
//!
//! There is no Rust GSD crate, so this module writes the on-disk layout of the
//! `gsd` project's C library (`gsd/gsd.h`, `gsd/gsd.c` of gsd 5.0.1) directly.
//! All integers and floats are little-endian; GSD itself writes native byte
//! order, which is little-endian on every platform HOOMD supports.
//!
//! | file          | content                                                  |
//! |---------------|----------------------------------------------------------|
//! | `format.rs`   | constants, header and index records, growth rules        |
//! | `storage.rs`  | the positioned I/O the writer does (file, memory)        |
//! | `writer.rs`   | [`GsdWriter`]: create, chunks, frames                    |
//! | `hoomd.rs`    | [`HoomdFrame`] and [`GsdWriter::write_hoomd_frame`]      |
//! | `append.rs`   | [`GsdWriter::open_append`]: resuming after a checkpoint  |
//! | `reader.rs`   | [`GsdReader`], safe on arbitrary input                   |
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
//!       256-byte write of the header, a sync;
//!    4. one write of all of the frame's index entries, sorted by `id`, into
//!       the zero slots after the committed entries; a sync.
//!
//! A process killed at any point (after any write of that sequence, or in the
//! middle of a data or name-list write) leaves a file that `gsd.fl.open` and
//! `gsd.hoomd.open` read with frames `0..k` complete:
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
//! So the restore is: zero those two tails, rewrite the header, truncate the
//! file to `F`. The writes are ordered so that a kill (or a torn write)
//! anywhere leaves a valid file whose index holds all of the first `k`
//! frames, possibly with some of the later ones, and running `open_append`
//! again finishes the job:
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
//!
//! # Untrusted input
//!
//! [`GsdReader::open`] and [`GsdWriter::open_append`] take any byte string:
//! every position, size and count read from a file is checked against the
//! file's length (with checked arithmetic) before it sizes a slice or an
//! allocation, so the result is a value or an error, never a panic.
//! `fuzz_read` and `fuzz_append` (hidden from the documentation) are entry
//! points for a fuzzer such as `cargo fuzz`.

mod append;
mod format;
mod hoomd;
mod reader;
mod storage;
mod writer;

#[cfg(test)]
mod tests;

#[doc(hidden)]
pub use append::fuzz_append;
pub use format::ChunkData;
pub use hoomd::HoomdFrame;
#[doc(hidden)]
pub use reader::fuzz_read;
pub use reader::GsdReader;
pub use writer::GsdWriter;
