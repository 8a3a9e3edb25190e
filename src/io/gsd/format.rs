//! The on-disk format: constants of `gsd/gsd.h`, the header and index entry
//! records, chunk element types, the growth rules of the index and the name
//! list, and the layout they produce.

/// `GSD_MAGIC_ID`: the first 8 bytes of every GSD file.
pub(super) const GSD_MAGIC_ID: u64 = 0x65DF_65DF_65DF_65DF;
/// `sizeof(struct gsd_header)`.
pub(super) const HEADER_SIZE: u64 = 256;
/// `sizeof(struct gsd_index_entry)`.
pub(super) const INDEX_ENTRY_SIZE: u64 = 32;
/// `GSD_NAME_SIZE`: the name list is allocated in multiples of this many bytes.
pub(super) const NAME_SIZE: u64 = 64;
/// `GSD_INITIAL_INDEX_SIZE`: index entries allocated by a new file.
const INITIAL_INDEX_SIZE: u64 = 128;
/// `GSD_INITIAL_NAME_BUFFER_SIZE`: name-list bytes allocated by a new file.
const INITIAL_NAME_BUFFER_SIZE: u64 = 1024;
/// `GSD_RESERVED_BYTES`: the zero tail of the header.
const RESERVED_BYTES: usize = 80;
/// Longest application/schema string: the header fields are `char[64]`
/// including the NUL terminator.
pub(super) const MAX_HEADER_STRING: usize = NAME_SIZE as usize - 1;
/// The name list stores ids as `uint16_t`, and `UINT16_MAX` means "not found".
pub(super) const MAX_NAMES: usize = u16::MAX as usize;

/// `gsd_make_version`: major in the high 16 bits, minor in the low 16 bits.
pub(super) const fn make_version(major: u32, minor: u32) -> u32 {
    (major << 16) | minor
}

/// The file layer version written to `gsd_header.gsd_version`. Version 2.0 is
/// the first with the packed name list; 2.1 only adds `GSD_TYPE_CHARACTER`,
/// which this writer does not produce.
pub(super) const GSD_VERSION: u32 = make_version(2, 0);
/// The `hoomd` schema version written to `gsd_header.schema_version`.
pub(super) const HOOMD_SCHEMA_VERSION: u32 = make_version(1, 4);

/// `GSD_TYPE_UINT32`, the one integer type [`super::GsdReader`] reads.
pub(super) const TYPE_U32: u8 = 3;
/// `GSD_TYPE_FLOAT`.
pub(super) const TYPE_F32: u8 = 9;
/// `GSD_TYPE_DOUBLE`.
pub(super) const TYPE_F64: u8 = 10;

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
    pub(super) fn type_id(&self) -> u8 {
        match self {
            ChunkData::U8(_) => 1,
            ChunkData::U32(_) => TYPE_U32,
            ChunkData::U64(_) => 4,
            ChunkData::I8(_) => 5,
            ChunkData::I32(_) => 7,
            ChunkData::F32(_) => TYPE_F32,
            ChunkData::F64(_) => TYPE_F64,
        }
    }

    /// The number of elements, which must be the chunk's `N * M`.
    pub(super) fn element_count(&self) -> usize {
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
    pub(super) fn to_le_bytes(self) -> Vec<u8> {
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

/// `gsd_sizeof_type` for the types this writer produces.
pub(super) fn type_width(type_id: u8) -> Option<u64> {
    match type_id {
        1 | 5 => Some(1),
        TYPE_U32 | 7 | TYPE_F32 => Some(4),
        4 | TYPE_F64 => Some(8),
        _ => None,
    }
}

/// The fields of `struct gsd_header` that change while writing, plus the
/// application name.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Header {
    pub(super) index_location: u64,
    pub(super) index_allocated_entries: u64,
    pub(super) namelist_location: u64,
    pub(super) namelist_allocated_entries: u64,
    pub(super) application: String,
}

impl Header {
    /// `struct gsd_header`: `magic`, `index_location`,
    /// `index_allocated_entries`, `namelist_location`,
    /// `namelist_allocated_entries` (u64 each), `schema_version`,
    /// `gsd_version` (u32 each), `application[64]`, `schema[64]` (NUL-padded)
    /// and `reserved[80]` (zero): 256 bytes. The application name must be at
    /// most 64 bytes; callers check the stricter [`MAX_HEADER_STRING`].
    pub(super) fn to_bytes(&self) -> [u8; HEADER_SIZE as usize] {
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

/// Byte offsets of the `struct gsd_header` fields that are read back.
pub(super) mod header_field {
    pub(crate) const MAGIC: usize = 0;
    pub(crate) const INDEX_LOCATION: usize = 8;
    pub(crate) const INDEX_ALLOCATED_ENTRIES: usize = 16;
    pub(crate) const NAMELIST_LOCATION: usize = 24;
    pub(crate) const NAMELIST_ALLOCATED_ENTRIES: usize = 32;
    pub(crate) const SCHEMA_VERSION: usize = 40;
    pub(crate) const GSD_VERSION: usize = 44;
    /// `application[64]`.
    pub(crate) const APPLICATION: std::ops::Range<usize> = 48..112;
    /// `schema[64]`.
    pub(crate) const SCHEMA: std::ops::Range<usize> = 112..176;
}

/// `struct gsd_index_entry`.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct IndexEntry {
    pub(super) frame: u64,
    pub(super) n: u64,
    pub(super) location: u64,
    pub(super) m: u32,
    pub(super) id: u16,
    pub(super) type_id: u8,
}

impl IndexEntry {
    /// `frame` (u64), `N` (u64), `location` (i64), `M` (u32), `id` (u16),
    /// `type` (u8), `flags` (u8, always 0): 32 bytes.
    pub(super) fn to_bytes(&self) -> [u8; INDEX_ENTRY_SIZE as usize] {
        let mut b = [0u8; INDEX_ENTRY_SIZE as usize];
        b[0..8].copy_from_slice(&self.frame.to_le_bytes());
        b[8..16].copy_from_slice(&self.n.to_le_bytes());
        b[16..24].copy_from_slice(&self.location.to_le_bytes());
        b[24..28].copy_from_slice(&self.m.to_le_bytes());
        b[28..30].copy_from_slice(&self.id.to_le_bytes());
        b[30] = self.type_id;
        b
    }

    /// The inverse of [`Self::to_bytes`] (ignoring `flags`). Taking an array
    /// rather than a slice makes the field reads infallible.
    pub(super) fn from_bytes(b: &[u8; INDEX_ENTRY_SIZE as usize]) -> IndexEntry {
        IndexEntry {
            frame: le_u64(b, 0),
            n: le_u64(b, 8),
            location: le_u64(b, 16),
            m: le_u32(b, 24),
            id: u16::from_le_bytes([b[28], b[29]]),
            type_id: b[30],
        }
    }

    /// The size of the entry's data in bytes, `N * M * width`; `None` for a
    /// type this module does not know or a size that overflows `u64`.
    pub(super) fn data_size(&self) -> Option<u64> {
        self.n
            .checked_mul(u64::from(self.m))?
            .checked_mul(type_width(self.type_id)?)
    }
}

/// The little-endian `u64` at `at`; callers pass offsets inside `b` (the
/// header and entry field offsets above), so a short slice is a bug here.
pub(super) fn le_u64(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

/// The little-endian `u32` at `at`; see [`le_u64`].
pub(super) fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

/// The `count * unit` bytes at `at` of `file`, or `None` when the block does
/// not lie wholly inside it (overflow included). Every block whose position
/// comes from a file goes through here, so no slice or allocation is ever
/// sized by an unchecked header field.
pub(super) fn block(file_len: u64, at: u64, count: u64, unit: u64) -> Option<(u64, u64)> {
    let bytes = count.checked_mul(unit)?;
    let end = at.checked_add(bytes)?;
    (end <= file_len).then_some((at, bytes))
}

/// The growth rule of `gsd_byte_buffer_append` for the name list: `None` when
/// `used` bytes fit in `allocated`, else the doubled allocation; the strict
/// `>=` leaves at least one NUL after the last name. `allocated` is never 0:
/// it starts at [`INITIAL_NAME_BUFFER_SIZE`] and only doubles.
pub(super) fn grown_namelist(allocated: u64, used: u64) -> Option<u64> {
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
/// `required`. `allocated` is never 0, as for [`grown_namelist`].
pub(super) fn grown_index(allocated: u64, required: u64) -> Option<u64> {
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
/// frames' chunks alone, so [`super::GsdWriter::open_append`] recomputes it
/// for any frame from the index with [`Self::end_frame`], which mirrors
/// [`super::GsdWriter::end_frame`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Layout {
    pub(super) index_location: u64,
    pub(super) index_allocated_entries: u64,
    pub(super) namelist_location: u64,
    pub(super) namelist_allocated_entries: u64,
    /// Bytes in the file.
    pub(super) file_size: u64,
    /// Index entries in the file (committed frames).
    pub(super) index_entries: u64,
    /// Bytes of the name list in use.
    pub(super) namelist_used: u64,
}

impl Layout {
    /// `gsd_initialize_file`: the 128-entry index and the 1024-byte name list
    /// after the header.
    pub(super) const INITIAL: Layout = Layout {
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
    /// they do not fit, as the writer's `flush_names` and `reserve_index` do.
    ///
    /// When replaying a file, every argument is bounded by the file's length,
    /// and so is every field, within a small factor: no overflow.
    pub(super) fn end_frame(&mut self, data: u64, new_names: u64, chunks: u64) {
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

/// The names of a version-2 name list, in id order: back to back, each
/// ending in one NUL, up to the first empty name or the end of the block.
/// Lazy, so that no allocation depends on how many names a file claims.
pub(super) fn names(block: &[u8]) -> impl Iterator<Item = &[u8]> + '_ {
    block.split(|&b| b == 0).take_while(|n| !n.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn growth_rules_double_as_gsd_does() {
        assert_eq!(grown_namelist(1024, 1024), None);
        // 1025 bytes need 2048; 2048 bytes need 4096, leaving a NUL.
        assert_eq!(grown_namelist(1024, 1025), Some(2048));
        assert_eq!(grown_namelist(1024, 2048), Some(4096));
        assert_eq!(grown_index(128, 128), None);
        assert_eq!(grown_index(128, 129), Some(256));
        assert_eq!(grown_index(128, 256), Some(512));
    }

    #[test]
    fn records_round_trip() {
        let e = IndexEntry {
            frame: 3,
            n: 5,
            location: 9000,
            m: 3,
            id: 8,
            type_id: 7,
        };
        assert_eq!(IndexEntry::from_bytes(&e.to_bytes()), e);
        assert_eq!(e.data_size(), Some(60));
        let h = Header {
            index_location: 256,
            index_allocated_entries: 128,
            namelist_location: 4352,
            namelist_allocated_entries: 16,
            application: "x".repeat(MAX_HEADER_STRING),
        };
        let b = h.to_bytes();
        assert_eq!(le_u64(&b, header_field::MAGIC), GSD_MAGIC_ID);
        assert_eq!(le_u32(&b, header_field::GSD_VERSION), GSD_VERSION);
        assert_eq!(b[header_field::APPLICATION][MAX_HEADER_STRING], 0);
    }

    #[test]
    fn blocks_outside_the_file_are_rejected_without_overflow() {
        assert_eq!(block(100, 10, 3, 30), Some((10, 90)));
        assert_eq!(block(100, 10, 3, 31), None);
        assert_eq!(block(100, u64::MAX, 1, 1), None);
        assert_eq!(block(100, 0, u64::MAX, 2), None);
        let huge = IndexEntry {
            frame: 0,
            n: u64::MAX,
            location: 1,
            m: 2,
            id: 0,
            type_id: 10,
        };
        assert_eq!(huge.data_size(), None);
    }

    #[test]
    fn names_stop_at_the_first_empty_name() {
        let list: Vec<&[u8]> = names(b"ab\0c\0\0d\0").collect();
        assert_eq!(list, [&b"ab"[..], b"c"]);
        assert_eq!(names(b"").count(), 0);
        assert_eq!(names(b"x").collect::<Vec<_>>(), [b"x"]);
    }
}
