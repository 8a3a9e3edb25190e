//! The tests' shared helpers (a strict checker of file images, a sample
//! trajectory, storages that record every write or fail on demand), the
//! crash-state tests that replay every prefix of the recorded writes, and
//! the generator of arbitrary inputs for the no-panic property tests.

use std::alloc::{GlobalAlloc, Layout as AllocLayout, System};
use std::cell::Cell;
use std::fs::{File, OpenOptions};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use anyhow::Result;

use super::format::{
    make_version, type_width, GSD_MAGIC_ID, HEADER_SIZE, HOOMD_SCHEMA_VERSION, INDEX_ENTRY_SIZE,
    NAME_SIZE,
};
use super::storage::Storage;
use super::{ChunkData, GsdWriter, HoomdFrame};

/// A scratch path unique to this process and test.
pub(super) fn scratch(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("foam-gsd-{}-{name}", std::process::id()))
}

/// A fresh file for a storage wrapper, opened like `GsdWriter::create`.
pub(super) fn open_rw(path: &Path) -> File {
    let mut options = OpenOptions::new();
    options.read(true).write(true).create(true).truncate(true);
    options.open(path).unwrap()
}

pub(super) fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

pub(super) fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

/// (frame, N, location, M, id, type) of a used index entry.
pub(super) type Entry = (u64, u64, u64, u32, u16, u8);

/// What the reader would see in a file image.
#[derive(Debug)]
pub(super) struct Parsed {
    pub(super) names: Vec<String>,
    pub(super) entries: Vec<Entry>,
    pub(super) frames: u64,
    pub(super) index_allocated: u64,
}

/// Opens an image the way `gsd_initialize_handle` and
/// `gsd_index_buffer_map` do, but checks every index entry rather than the
/// binary-search samples, and additionally requires the entries to be
/// strictly sorted by (frame, id), frames to start at 0 without gaps, and
/// every slot after the used ones to be all zero.
pub(super) fn parse(b: &[u8]) -> std::result::Result<Parsed, String> {
    parse_with(b, true)
}

/// [`parse`], optionally (`zero_tail` false) accepting, as GSD does,
/// non-zero bytes in slots after the first entry with location 0.
pub(super) fn parse_with(b: &[u8], zero_tail: bool) -> std::result::Result<Parsed, String> {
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
    let list = &b[names_location as usize..(names_location + names_allocated * NAME_SIZE) as usize];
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
pub(super) fn chunk<'b>(b: &'b [u8], p: &Parsed, frame: u64, name: &str) -> Option<&'b [u8]> {
    let id = p.names.iter().position(|n| n == name)? as u16;
    let &(_, n, location, m, _, t) = p.entries.iter().find(|e| e.0 == frame && e.4 == id)?;
    let width = type_width(t)?;
    Some(&b[location as usize..][..(n * u64::from(m) * width) as usize])
}

/// Frame `k` of a deterministic test trajectory of `n` particles.
pub(super) struct Sample {
    pub(super) positions: Vec<[f32; 3]>,
    pub(super) diameters: Vec<f32>,
    pub(super) typeid: Vec<u32>,
    pub(super) image: Vec<[i32; 3]>,
}

pub(super) fn sample(k: u64, n: usize) -> Sample {
    let x = |i: usize, c: f32| ((i as f32 * 0.37 + k as f32 * 0.11 + c) % 4.0) - 2.0;
    Sample {
        positions: (0..n).map(|i| [x(i, 0.0), x(i, 1.3), 0.0]).collect(),
        diameters: (0..n).map(|i| 0.8 + 0.01 * i as f32).collect(),
        typeid: (0..n).map(|i| (i % 2) as u32).collect(),
        image: (0..n).map(|i| [i as i32 - 1, -(k as i32), 0]).collect(),
    }
}

pub(super) const TYPES: [&str; 2] = ["small", "B"];

pub(super) fn write_sample(w: &mut GsdWriter, k: u64, n: usize, logs: &[&str]) -> Result<()> {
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
        box_xy: 0.0,
        positions: &s.positions,
        diameters: &s.diameters,
        typeid: &s.typeid,
        image: &s.image,
        types: &TYPES,
        log: &log,
        particle_log: &[],
    })
}

pub(super) fn f32s(b: &[u8]) -> Vec<f32> {
    b.chunks(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

pub(super) enum Op {
    Write(u64, Vec<u8>),
    /// `set_len`: an extension with zeros, or a truncation.
    SetLen(u64),
    Sync,
}

/// Records every operation, in order, so that tests can rebuild the file
/// as it would be after a kill between (or inside) any two of them.
pub(super) struct Recorder {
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
pub(super) fn replay(ops: &[Op], done: usize, torn: usize) -> Vec<u8> {
    replay_from(Vec::new(), ops, done, torn)
}

/// [`replay`] on a file that held `b` before `ops`.
pub(super) fn replay_from(mut b: Vec<u8>, ops: &[Op], done: usize, torn: usize) -> Vec<u8> {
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
pub(super) fn expected_json(frames: u64, n: usize, logs: &[&str]) -> String {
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

/// An in-memory file; records its operations when `ops` is set.
pub(super) struct Mem {
    pub(super) bytes: Arc<Mutex<Vec<u8>>>,
    pub(super) ops: Option<Arc<Mutex<Vec<Op>>>>,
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

pub(super) const RESUME_LOGS: [&str; 3] = ["energy", "pressure", "strain"];

/// Frame `k` of the resume tests' trajectory: 12 chunks in frame 0, 10 in
/// later even frames, and 11 in odd ones, whose extra chunk has a new
/// 100-byte name (ignored by `gsd.hoomd`). The 128 entries are full after
/// frame 11 and the 256 after frame 23, so the index grows in frames 12
/// and 24; frame 0's 196 bytes of names and 100 per odd frame outgrow the
/// 1024-byte name list in frame 17.
pub(super) fn write_resume_frame(w: &mut GsdWriter, k: u64) -> Result<()> {
    if k % 2 == 1 {
        let name = format!("extra/{k:02}/{}", "y".repeat(90));
        w.write_chunk(&name, 1, 1, ChunkData::U64(&[k]))?;
    }
    write_sample(w, k, 3, &RESUME_LOGS)
}

/// A run of the resume trajectory written in one go, in memory.
pub(super) struct Run {
    pub(super) ops: Vec<Op>,
    /// `ends[k]`: the number of ops once frames `0..k` are written
    /// (`ends[0]`: once `create` returned).
    pub(super) ends: Vec<usize>,
    /// Frames whose `end_frame` relocated the index.
    pub(super) index_growth: Vec<u64>,
    /// Frames whose `end_frame` relocated the name list.
    pub(super) names_growth: Vec<u64>,
}

impl Run {
    /// The file after its first `k` frames: a file of exactly `k` frames.
    pub(super) fn image(&self, k: u64) -> Vec<u8> {
        replay(&self.ops, self.ends[k as usize], 0)
    }

    /// Frames whose index write is among the first `done` ops.
    pub(super) fn visible(&self, done: usize) -> u64 {
        // Each `end_frame` ends with the write of the entries and a sync.
        self.ends[1..].iter().filter(|&&e| e - 2 < done).count() as u64
    }

    /// `keep` values worth testing for a file showing `visible` frames:
    /// 0, the last few, and both sides of every growth.
    pub(super) fn keeps(&self, visible: u64) -> Vec<u64> {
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

pub(super) fn uninterrupted(frames: u64) -> Run {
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
pub(super) fn resume_and_finish(image: Vec<u8>, keep: u64, frames: u64) -> Result<Vec<u8>> {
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

// ---------------------------------------------------------------------------
// Arbitrary inputs, for the property tests in `reader.rs` and `append.rs`.

/// SplitMix64: a deterministic generator, so that a failing case replays.
pub(super) struct Rng(u64);

impl Rng {
    pub(super) fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    pub(super) fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n`, for `n > 0` (the bias of `%` does not matter here).
    pub(super) fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

/// Valid files to mutate: a small file of 3 HOOMD frames, and crash states of
/// the resume trajectory (frame ends, and points inside the frames that grow
/// the index or the name list), so that relocated blocks, dirty tails and
/// unfinished frames are all represented.
pub(super) fn fuzz_bases() -> Vec<Vec<u8>> {
    let bytes = Arc::new(Mutex::new(Vec::new()));
    let mem = Mem {
        bytes: Arc::clone(&bytes),
        ops: None,
    };
    let mut w = GsdWriter::with_storage(Box::new(mem), "foam-test").unwrap();
    for k in 0..3 {
        write_sample(&mut w, k, 2, &["energy"]).unwrap();
    }
    drop(w);
    let mut bases = vec![std::mem::take(&mut *bytes.lock().unwrap())];
    let run = uninterrupted(26);
    bases.extend([1, 2, 3, 12, 13, 17, 18, 25, 26].map(|k| run.image(k)));
    for &g in run.index_growth.iter().chain(&run.names_growth) {
        let (start, end) = (run.ends[g as usize], run.ends[g as usize + 1]);
        bases.extend(
            (start..end)
                .step_by(3)
                .map(|done| replay(&run.ops, done, 0)),
        );
    }
    bases
}

/// Offsets of a file's structure (header, index, name list) rather than its
/// chunk data, where a mutation changes how the file is read.
fn structure(b: &[u8]) -> Vec<std::ops::Range<usize>> {
    let mut ranges = Vec::with_capacity(3);
    ranges.push(0..b.len().min(256));
    if b.len() >= 256 {
        for (at, count, unit) in [(8, 16, 32), (24, 32, 64)] {
            let start = u64_at(b, at).min(b.len() as u64) as usize;
            let bytes = u64_at(b, count).saturating_mul(unit);
            let end = (start as u64).saturating_add(bytes).min(b.len() as u64) as usize;
            // Only the first entries are in use in a small file.
            ranges.push(start..end.min(start + 2048));
        }
    }
    ranges.retain(|r| !r.is_empty());
    ranges
}

/// One arbitrary input: (a) random bytes, of any length or shaped as a GSD
/// header with fields pointing into the file, or (b) one of `bases` with a
/// few random mutations: flipped bytes, a u64 field set to an edge value,
/// truncation, garbage appended.
pub(super) fn fuzz_input(rng: &mut Rng, bases: &[Vec<u8>]) -> Vec<u8> {
    match rng.below(8) {
        0 => {
            let n = rng.below(600);
            rng.bytes(n)
        }
        1 => {
            let n = 256 + rng.below(4000);
            let mut b = rng.bytes(n);
            b[0..8].copy_from_slice(&GSD_MAGIC_ID.to_le_bytes());
            b[40..44].copy_from_slice(&HOOMD_SCHEMA_VERSION.to_le_bytes());
            b[44..48].copy_from_slice(&make_version(2, 0).to_le_bytes());
            b[48..50].copy_from_slice(b"a\0");
            b[112..118].copy_from_slice(b"hoomd\0");
            b[176..256].fill(0);
            for at in [8, 24] {
                let loc = rng.below(n) as u64;
                b[at..at + 8].copy_from_slice(&loc.to_le_bytes());
                let count = rng.below(1 + (n - loc as usize) / 32) as u64;
                b[at + 8..at + 16].copy_from_slice(&count.to_le_bytes());
            }
            b
        }
        _ => {
            let mut b = bases[rng.below(bases.len())].clone();
            for _ in 0..1 + rng.below(3) {
                mutate(rng, &mut b);
            }
            b
        }
    }
}

/// One random change to `b`.
fn mutate(rng: &mut Rng, b: &mut Vec<u8>) {
    if b.is_empty() {
        let n = 1 + rng.below(64);
        b.extend(rng.bytes(n));
        return;
    }
    let ranges = structure(b);
    let at = |rng: &mut Rng, b: &[u8]| {
        if !ranges.is_empty() && rng.below(4) != 0 {
            let r = &ranges[rng.below(ranges.len())];
            r.start + rng.below(r.len())
        } else {
            rng.below(b.len())
        }
    };
    match rng.below(6) {
        0 | 1 => {
            for _ in 0..1 + rng.below(8) {
                let i = at(rng, b);
                b[i] ^= 1 + rng.below(255) as u8;
            }
        }
        2 => {
            let i = at(rng, b) & !7;
            let len = b.len() as u64;
            let edges = [0, 1, 7, 8, 32, 64, len - 1, len, len + 1, 1 << 32, 1 << 63];
            let v = match rng.below(edges.len() + 3) {
                k if k < edges.len() => edges[k],
                k if k == edges.len() => u64::MAX - rng.below(64) as u64,
                _ => rng.next(),
            };
            if i + 8 <= b.len() {
                b[i..i + 8].copy_from_slice(&v.to_le_bytes());
            }
        }
        3 => b.truncate(rng.below(b.len())),
        4 => {
            let n = 1 + rng.below(256);
            b.extend(rng.bytes(n));
        }
        _ => {
            let i = at(rng, b);
            b[i] = 0;
        }
    }
}

/// Cases per property test: thousands, a few seconds in release mode.
pub(super) const FUZZ_CASES: usize = 6000;

/// Runs `check` on each of [`FUZZ_CASES`] inputs from the fixed seed; a
/// panic in it is reported with the case number and the input saved to a
/// scratch file, so that it can be replayed.
pub(super) fn for_each_fuzz_input(seed: u64, mut check: impl FnMut(usize, &[u8])) {
    let bases = fuzz_bases();
    let mut rng = Rng::new(seed);
    for case in 0..FUZZ_CASES {
        let input = fuzz_input(&mut rng, &bases);
        let outcome =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| check(case, &input)));
        if outcome.is_err() {
            let path = scratch(&format!("fuzz-{seed}-{case}.gsd"));
            std::fs::write(&path, &input).unwrap();
            panic!(
                "seed {seed} case {case}: panicked; input saved to {}",
                path.display()
            );
        }
    }
}

// The largest allocation a piece of code makes, measured by a global
// allocator that notes sizes on the threads that ask for it. It is the test
// binary's allocator; threads that are not measuring pay one thread-local
// read per allocation.

struct Measuring;

thread_local! {
    static MEASURING: Cell<bool> = const { Cell::new(false) };
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) {
    // `try_with`: allocations during thread teardown must not fail.
    let _ = MEASURING.try_with(|on| {
        if on.get() {
            let _ = LARGEST.try_with(|l| l.set(l.get().max(size)));
        }
    });
}

// SAFETY: every call is forwarded to `System` unchanged; `note` only reads
// and writes thread-locals that need no allocation or destructor.
unsafe impl GlobalAlloc for Measuring {
    unsafe fn alloc(&self, layout: AllocLayout) -> *mut u8 {
        note(layout.size());
        // SAFETY: the caller's contract is passed on.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: AllocLayout) -> *mut u8 {
        note(layout.size());
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: AllocLayout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: as for `alloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: AllocLayout) {
        // SAFETY: as for `alloc`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Measuring = Measuring;

/// Runs `f` and returns its result and the largest single allocation it
/// made on this thread.
pub(super) fn largest_allocation<T>(f: impl FnOnce() -> T) -> (T, usize) {
    LARGEST.with(|l| l.set(0));
    MEASURING.with(|on| on.set(true));
    let out = f();
    MEASURING.with(|on| on.set(false));
    (out, LARGEST.with(Cell::get))
}

#[test]
fn the_allocation_probe_sees_allocations() {
    let ((), largest) = largest_allocation(|| drop(std::hint::black_box(vec![0u8; 12345])));
    assert_eq!(largest, 12345);
    let ((), largest) = largest_allocation(|| ());
    assert_eq!(largest, 0);
}
