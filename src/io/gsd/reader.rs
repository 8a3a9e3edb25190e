//! [`GsdReader`]: reads back files as this module writes them, and survives
//! any other input.
//!
//! Everything is read into memory and every position, size and count taken
//! from the file is checked against its length, with checked arithmetic,
//! before anything is sliced; nothing is allocated but the file itself and
//! the chunks asked for. So any byte string gives a reader or an error, never
//! a panic ([`fuzz_read`] is the entry point for fuzzing that).

use std::fmt::Display;
use std::ops::Range;
use std::path::Path;

use anyhow::{anyhow, bail, ensure, Context, Result};

use super::format::{
    block, header_field, le_u64, names, IndexEntry, GSD_MAGIC_ID, HEADER_SIZE, INDEX_ENTRY_SIZE,
    NAME_SIZE, TYPE_F32, TYPE_F64, TYPE_U32,
};

/// A reader of GSD files as this module writes them (file layer 2.x, little-endian), for
/// `foam movie`: the whole file is read into memory and its committed index entries
/// (those with a non-zero location, GSD's own rule) are parsed. A chunk absent from a
/// frame falls back to frame 0, as the HOOMD schema says.
pub struct GsdReader {
    bytes: Vec<u8>,
    /// The name-list block, inside `bytes`.
    names: Range<usize>,
    /// The committed index entries, inside `bytes`: a whole number of them.
    index: Range<usize>,
}

impl GsdReader {
    /// Reads the file at `path` and parses its header, name list and index.
    ///
    /// Errors, naming the path: the file cannot be read, has no GSD header,
    /// or its name list or committed index entries lie (partly) outside it.
    /// Chunk data is only checked when read.
    pub fn open(path: &Path) -> Result<GsdReader> {
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::from_bytes(bytes, &path.display())
    }

    /// [`Self::open`] on the file's contents; `shown` names the file in errors.
    ///
    /// The committed entries are those from `index_location` on, up to
    /// `index_allocated_entries` of them, before the first with location 0
    /// (GSD's rule). Neither their order nor their data is checked here, so
    /// files that read before still read, except that the last entry's frame
    /// must leave room for [`Self::frames`] to count it.
    pub(super) fn from_bytes(bytes: Vec<u8>, shown: &dyn Display) -> Result<GsdReader> {
        let bad = |what: &str| anyhow!("{shown}: not a readable GSD file ({what})");
        let len = bytes.len() as u64;
        if len < HEADER_SIZE || le_u64(&bytes, header_field::MAGIC) != GSD_MAGIC_ID {
            return Err(bad("no GSD header"));
        }
        let field = |at| le_u64(&bytes, at);
        // namelist_allocated_entries counts 64-byte units
        let names = block(
            len,
            field(header_field::NAMELIST_LOCATION),
            field(header_field::NAMELIST_ALLOCATED_ENTRIES),
            NAME_SIZE,
        )
        .ok_or_else(|| bad("name list outside the file"))?;
        let index_at = field(header_field::INDEX_LOCATION);
        let allocated = field(header_field::INDEX_ALLOCATED_ENTRIES);
        // Each entry examined lies inside the file, so this loop runs at most
        // len / 32 times whatever `allocated` claims.
        let mut used = 0;
        while used < allocated {
            let (at, _) = block(len, index_at, used + 1, INDEX_ENTRY_SIZE)
                .ok_or_else(|| bad("index outside the file"))?;
            let entry = at as usize + used as usize * INDEX_ENTRY_SIZE as usize;
            if le_u64(&bytes[entry..], 16) == 0 {
                break;
            }
            used += 1;
        }
        // An index with no entry in use may point anywhere, as it always could.
        let index = match block(len, index_at, used, INDEX_ENTRY_SIZE) {
            Some(span) if used > 0 => to_range(span),
            _ => 0..0,
        };
        let reader = GsdReader {
            names: to_range(names),
            index,
            bytes,
        };
        if let Some(last) = reader.entries().last() {
            ensure!(
                last.frame < u64::MAX,
                "{shown}: not a readable GSD file (frame number {} out of range)",
                last.frame
            );
        }
        Ok(reader)
    }

    /// Number of complete frames.
    pub fn frames(&self) -> u64 {
        // `from_bytes` rejects a last frame of u64::MAX.
        self.entries().last().map_or(0, |e| e.frame + 1)
    }

    /// The committed index entries, in file order.
    fn entries(&self) -> impl DoubleEndedIterator<Item = IndexEntry> + '_ {
        let index = self.bytes.get(self.index.clone()).unwrap_or_default();
        let (entries, _) = index.as_chunks::<{ INDEX_ENTRY_SIZE as usize }>();
        entries.iter().map(IndexEntry::from_bytes)
    }

    /// The names of the name list, in id order.
    fn names(&self) -> impl Iterator<Item = &[u8]> + '_ {
        names(self.bytes.get(self.names.clone()).unwrap_or_default())
    }

    /// The entry of chunk `name` in `frame`, else in frame 0: the first
    /// entry with the id of the first name equal to `name` (names are
    /// compared as `String::from_utf8_lossy` shows them). Ids are 16 bits, so
    /// names past the 65536th have no chunks.
    fn find(&self, frame: u64, name: &str) -> Option<IndexEntry> {
        let id = self.names().position(|n| lossy_eq(n, name))?;
        let id = u16::try_from(id).ok()?;
        let lookup = |f: u64| self.entries().find(|e| e.frame == f && e.id == id);
        lookup(frame).or_else(|| lookup(0))
    }

    /// The `N * M` elements of `e`, each `width` bytes, if they lie inside the
    /// file.
    fn data(&self, e: &IndexEntry, width: u64) -> Option<&[u8]> {
        let count = e.n.checked_mul(u64::from(e.m))?;
        let span = block(self.bytes.len() as u64, e.location, count, width)?;
        self.bytes.get(to_range(span))
    }

    /// A float32 or float64 chunk of `frame`, as f64, row-major.
    ///
    /// A float32 chunk comes back widened, so the result may take twice the
    /// chunk's bytes; that is the only allocation larger than a chunk.
    pub fn read_f64(&self, frame: u64, name: &str) -> Result<Vec<f64>> {
        let e = self
            .find(frame, name)
            .ok_or_else(|| anyhow!("frame {frame} has no chunk {name}"))?;
        let width = match e.type_id {
            TYPE_F32 => 4,
            TYPE_F64 => 8,
            ty => bail!("chunk {name} is not floating point (type {ty})"),
        };
        let data = self
            .data(&e, width)
            .ok_or_else(|| anyhow!("chunk {name} of frame {frame} lies outside the file"))?;
        Ok(if width == 4 {
            let (values, _) = data.as_chunks::<4>();
            values
                .iter()
                .map(|&c| f32::from_le_bytes(c).into())
                .collect()
        } else {
            let (values, _) = data.as_chunks::<8>();
            values.iter().map(|&c| f64::from_le_bytes(c)).collect()
        })
    }

    /// A uint32 chunk of `frame`.
    pub fn read_u32(&self, frame: u64, name: &str) -> Result<Vec<u32>> {
        let e = self
            .find(frame, name)
            .ok_or_else(|| anyhow!("frame {frame} has no chunk {name}"))?;
        ensure!(
            e.type_id == TYPE_U32,
            "chunk {name} is not uint32 (type {})",
            e.type_id
        );
        let data = self
            .data(&e, 4)
            .ok_or_else(|| anyhow!("chunk {name} of frame {frame} lies outside the file"))?;
        let (values, _) = data.as_chunks::<4>();
        Ok(values.iter().map(|&c| u32::from_le_bytes(c)).collect())
    }
}

/// A `(start, length)` block that [`block`] found inside a file held in
/// memory, as a range of that file's bytes. Such a block fits in memory, so
/// the conversions cannot fail; a range that matches nothing would only turn
/// later lookups into "not found".
fn to_range((at, bytes): (u64, u64)) -> Range<usize> {
    let at = usize::try_from(at).unwrap_or(usize::MAX);
    at..at.saturating_add(usize::try_from(bytes).unwrap_or(usize::MAX))
}

/// Whether `String::from_utf8_lossy(raw) == name`, without allocating: the
/// reader used to keep the names in that form, and lookups must still match
/// the same names.
fn lossy_eq(raw: &[u8], name: &str) -> bool {
    let mut rest = name.as_bytes();
    for chunk in raw.utf8_chunks() {
        let Some(r) = rest.strip_prefix(chunk.valid().as_bytes()) else {
            return false;
        };
        rest = r;
        if !chunk.invalid().is_empty() {
            let Some(r) = rest.strip_prefix("\u{FFFD}".as_bytes()) else {
                return false;
            };
            rest = r;
        }
    }
    rest.is_empty()
}

/// Reads everything it can from `bytes` as a GSD file, ignoring errors: every
/// committed chunk under its name (both read paths), and every name in a
/// frame past the end, which falls back to frame 0. For fuzzing: it must
/// return, whatever the input, without panicking. Its work grows as
/// (index entries + names) x (index entries + name bytes), so keep fuzz
/// inputs to a few KiB.
#[doc(hidden)]
pub fn fuzz_read(bytes: &[u8]) {
    let Ok(r) = GsdReader::from_bytes(bytes.to_vec(), &"fuzz input") else {
        return;
    };
    let frames = r.frames();
    let name = |id: u16| {
        let raw = r.names().nth(usize::from(id))?;
        std::str::from_utf8(raw).ok()
    };
    for e in r.entries() {
        if let Some(name) = name(e.id) {
            let _ = r.read_f64(e.frame, name);
            let _ = r.read_u32(e.frame, name);
        }
    }
    for raw in r.names() {
        if let Ok(name) = std::str::from_utf8(raw) {
            let _ = r.read_f64(frames, name);
            let _ = r.read_u32(frames, name);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{for_each_fuzz_input, largest_allocation, scratch};
    use super::super::{GsdWriter, HoomdFrame};
    use super::*;

    #[test]
    fn reader_reads_back_what_the_writer_wrote() {
        let path = scratch("reader_round_trip");
        let mut w = GsdWriter::create(&path, "test").unwrap();
        for k in 0..3u64 {
            let pos: Vec<[f32; 3]> = (0..5).map(|i| [i as f32 + k as f32, -1.5, 0.0]).collect();
            let energy: Vec<f32> = (0..5).map(|i| 0.25 * (i + k) as f32).collect();
            w.write_hoomd_frame(&HoomdFrame {
                step: k,
                box_lx: 10.0,
                box_ly: 8.0,
                box_xy: 0.0,
                positions: &pos,
                diameters: &[1.0, 2.0, 1.5, 0.5, 1.0],
                typeid: &[0, 1, 2, 0, 0],
                image: &[[0; 3]; 5],
                types: &["interior", "bottom", "top"],
                log: &[("foam/strain", 0.5 * k as f64)],
                particle_log: &[("foam/energy", &energy)],
            })
            .unwrap();
        }
        let r = GsdReader::open(&path).unwrap();
        assert_eq!(r.frames(), 3);
        let p = r.read_f64(2, "particles/position").unwrap();
        assert_eq!(&p[..3], &[2.0, -1.5, 0.0]);
        assert_eq!(r.read_f64(1, "log/foam/strain").unwrap(), vec![0.5]);
        assert_eq!(
            r.read_f64(2, "log/particles/foam/energy").unwrap(),
            vec![0.5, 0.75, 1.0, 1.25, 1.5]
        );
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
        std::fs::remove_file(&path).unwrap();
    }

    /// A minimal file: the header, then `index` at 256 and `names` after it.
    fn image(index: &[IndexEntry], allocated: u64, names: &[u8], data: &[u8]) -> Vec<u8> {
        let names_at = 256 + allocated * 32;
        let header = super::super::format::Header {
            index_location: 256,
            index_allocated_entries: allocated,
            namelist_location: names_at,
            namelist_allocated_entries: names.len() as u64 / 64,
            application: "t".into(),
        };
        let mut b = header.to_bytes().to_vec();
        b.resize(names_at as usize, 0);
        for (k, e) in index.iter().enumerate() {
            b[256 + 32 * k..][..32].copy_from_slice(&e.to_bytes());
        }
        b.extend_from_slice(names);
        b.extend_from_slice(data);
        b
    }

    fn entry(frame: u64, n: u64, location: u64, m: u32, type_id: u8) -> IndexEntry {
        IndexEntry {
            frame,
            n,
            location,
            m,
            id: 0,
            type_id,
        }
    }

    /// Inputs that made the reader panic, or size a slice from a header field
    /// in a way that could overflow, are errors.
    #[test]
    fn corrupt_sizes_are_errors_not_panics() {
        let mut names = b"a\0".to_vec();
        names.resize(64, 0);
        let at = 256 + 2 * 32 + 64;
        let err = |b: Vec<u8>| match GsdReader::from_bytes(b, &"f") {
            Ok(_) => panic!("opened"),
            Err(e) => e.to_string(),
        };

        let ok = image(&[entry(0, 1, at, 1, TYPE_F64)], 2, &names, &[0; 8]);
        assert_eq!(GsdReader::from_bytes(ok, &"f").unwrap().frames(), 1);

        // N * M * width overflows u64 (and usize).
        let b = image(&[entry(0, u64::MAX / 2, at, 3, TYPE_F64)], 2, &names, &[]);
        let r = GsdReader::from_bytes(b, &"f").unwrap();
        let e = r.read_f64(0, "a").unwrap_err().to_string();
        assert!(e.contains("lies outside the file"), "{e}");
        let b = image(&[entry(0, 1 << 62, at, 1, TYPE_U32)], 2, &names, &[]);
        let r = GsdReader::from_bytes(b, &"f").unwrap();
        assert!(r.read_u32(0, "a").is_err());
        // location + size overflows.
        let b = image(&[entry(0, 1, u64::MAX - 3, 1, TYPE_F64)], 2, &names, &[]);
        let r = GsdReader::from_bytes(b, &"f").unwrap();
        assert!(r.read_f64(0, "a").is_err());

        // The last frame's number has no successor.
        let b = image(&[entry(u64::MAX, 1, at, 1, TYPE_F64)], 2, &names, &[0; 8]);
        assert!(err(b).contains("frame number"));

        // namelist_allocated_entries * 64 overflows.
        let mut b = image(&[], 2, &names, &[]);
        b[32..40].copy_from_slice(&(u64::MAX / 32).to_le_bytes());
        assert!(err(b).contains("name list outside the file"));
        // index_location + k * 32 overflows; the index claims 2^64 - 1 entries.
        let mut b = image(&[], 2, &names, &[]);
        b[8..16].copy_from_slice(&(u64::MAX - 10).to_le_bytes());
        b[16..24].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(err(b).contains("index outside the file"));
        // A truncated index entry.
        let mut b = image(&[entry(0, 1, at, 1, TYPE_F64)], 2, &names, &[]);
        b.truncate(256 + 20);
        b[24..32].copy_from_slice(&0u64.to_le_bytes());
        assert!(err(b).contains("index outside the file"));
        assert!(err(vec![0xDF; 300]).contains("no GSD header"));
        // An empty index may lie anywhere: no entry of it is read.
        let mut b = image(&[], 0, &names, &[]);
        b[8..16].copy_from_slice(&u64::MAX.to_le_bytes());
        assert_eq!(GsdReader::from_bytes(b, &"f").unwrap().frames(), 0);
    }

    #[test]
    fn names_past_the_last_id_have_no_chunks() {
        // 65537 names: the last one would be id 65536, which wraps to 0.
        let mut names: Vec<u8> = (0..=u16::MAX as u32)
            .flat_map(|i| format!("{i:x}\0").into_bytes())
            .chain(*b"z\0")
            .collect();
        names.resize(names.len().next_multiple_of(64) + 64, 0);
        let at = 256 + 2 * 32 + names.len() as u64;
        let b = image(&[entry(0, 1, at, 1, TYPE_F64)], 2, &names, &[0; 8]);
        let r = GsdReader::from_bytes(b, &"f").unwrap();
        assert_eq!(r.read_f64(0, "0").unwrap(), [0.0]);
        assert!(r.read_f64(0, "z").is_err());
    }

    #[test]
    fn names_compare_as_lossy_utf8() {
        let cases: [&[u8]; 6] = [
            b"abc",
            b"a\xffc",
            b"\xe2\x82",
            b"\xf0\x9f\x98\x80x",
            b"",
            b"\xc3",
        ];
        for raw in cases {
            let shown = String::from_utf8_lossy(raw);
            assert!(lossy_eq(raw, &shown), "{raw:?}");
            for other in ["abc", "a\u{FFFD}c", "\u{FFFD}", "", "\u{FFFD}\u{FFFD}"] {
                assert_eq!(lossy_eq(raw, other), shown == other, "{raw:?} {other:?}");
            }
        }
    }

    /// Any byte string as a file gives a reader or an error, and reading
    /// every chunk of it gives data or errors: never a panic, and no
    /// allocation beyond the file itself and the (float32 widened to f64)
    /// chunks read.
    #[test]
    fn the_reader_survives_arbitrary_bytes() {
        let mut opened = 0;
        for_each_fuzz_input(1, |case, input| {
            let ((), largest) = largest_allocation(|| fuzz_read(input));
            let len = input.len();
            assert!(
                largest <= 2 * len + 4096,
                "case {case}: an allocation of {largest} bytes for a {len}-byte file"
            );
            let in_memory = GsdReader::from_bytes(input.to_vec(), &"input");
            opened += usize::from(in_memory.is_ok());
            if case < 40 {
                // The file path too, on a few inputs: it adds only the read.
                let path = scratch(&format!("fuzz-read-{case}.gsd"));
                std::fs::write(&path, input).unwrap();
                let from_file = GsdReader::open(&path);
                assert_eq!(from_file.is_ok(), in_memory.is_ok(), "case {case}");
                std::fs::remove_file(&path).unwrap();
            }
        });
        // The inputs must reach past the header checks, not only fail them.
        let cases = super::super::tests::FUZZ_CASES;
        assert!(opened > cases / 4 && opened < cases, "{opened} of {cases}");
    }
}
