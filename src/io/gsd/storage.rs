//! The positioned I/O the writer does, behind a trait so that the tests can
//! record every write and replay each crash state, and fuzzing can run in
//! memory.

use std::fs::File;
use std::io::{self, Read, Seek, SeekFrom, Write};

/// The positioned-I/O primitives the writer needs. The file implements it; the
/// tests substitute recorders, and [`Vec<u8>`] is an in-memory file.
pub(super) trait Storage: Send {
    /// Writes all of `bytes` at `offset`, extending the file if needed.
    fn write_at(&mut self, offset: u64, bytes: &[u8]) -> io::Result<()>;
    /// Fills `buf` from `offset`; an error if the file ends first.
    fn read_at(&mut self, offset: u64, buf: &mut [u8]) -> io::Result<()>;
    /// Extends the file with zeros, like `ftruncate` in `gsd_expand_file_index`.
    fn extend_to(&mut self, len: u64) -> io::Result<()>;
    /// Cuts the file to `len` bytes ([`super::GsdWriter::open_append`] only).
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

/// The byte range `offset..offset + len` as `usize`s, or an error when it does
/// not fit in memory.
fn span(offset: u64, len: usize) -> io::Result<std::ops::Range<usize>> {
    let start = usize::try_from(offset).map_err(|_| io::ErrorKind::InvalidInput)?;
    let end = start.checked_add(len).ok_or(io::ErrorKind::InvalidInput)?;
    Ok(start..end)
}

/// An in-memory file, for running [`super::GsdWriter::open_append`] on
/// arbitrary bytes (fuzzing) without touching the disk.
impl Storage for Vec<u8> {
    fn write_at(&mut self, offset: u64, bytes: &[u8]) -> io::Result<()> {
        let span = span(offset, bytes.len())?;
        if self.len() < span.end {
            self.resize(span.end, 0);
        }
        self[span].copy_from_slice(bytes);
        Ok(())
    }

    fn read_at(&mut self, offset: u64, buf: &mut [u8]) -> io::Result<()> {
        let src = self
            .get(span(offset, buf.len())?)
            .ok_or(io::ErrorKind::UnexpectedEof)?;
        buf.copy_from_slice(src);
        Ok(())
    }

    fn extend_to(&mut self, len: u64) -> io::Result<()> {
        self.resize(span(len, 0)?.start, 0);
        Ok(())
    }

    fn truncate(&mut self, len: u64) -> io::Result<()> {
        self.resize(span(len, 0)?.start, 0);
        Ok(())
    }

    fn size(&mut self) -> io::Result<u64> {
        Ok(self.len() as u64)
    }

    fn sync(&mut self) -> io::Result<()> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_file_behaves_like_a_file() {
        let mut m: Vec<u8> = Vec::new();
        m.write_at(4, b"ab").unwrap();
        assert_eq!(m, b"\0\0\0\0ab");
        let mut buf = [0u8; 2];
        m.read_at(4, &mut buf).unwrap();
        assert_eq!(&buf, b"ab");
        assert!(m.read_at(5, &mut buf).is_err());
        assert!(m.read_at(u64::MAX, &mut buf).is_err());
        m.extend_to(8).unwrap();
        assert_eq!(m.size().unwrap(), 8);
        Storage::truncate(&mut m, 5).unwrap();
        assert_eq!(m, b"\0\0\0\0a");
    }
}
