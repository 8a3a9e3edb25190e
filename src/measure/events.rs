//! Online event detectors of MODEL.md §7: energy drops (with the number `N` of bubbles that
//! change overlapping neighbours) and T1 events, and their CSV files (MODEL.md §9).
//!
//! The detectors are fed every accepted integration step as a [`Frame`]. Their memory is
//! bounded by the system size (a few copies of a pair list) plus the events found, never by
//! the length of the run.

use crate::model::StateError;
use std::cmp::Ordering;

/// A pair of bubble indices `(i, j)` with `i < j`.
pub type Pair = (u32, u32);

/// Drops that change the overlapping neighbours of fewer bubbles than this are kept in the raw
/// event list but not counted: `N < 3` means at most one pair touched or separated, which the
/// paper (section IV) excludes as "two bubbles simply move apart or together".
pub const MIN_COUNTED_N: usize = 3;

/// One accepted integration step as the detectors see it.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a> {
    /// `gamma = rate * t`, cumulative from the start of shear.
    pub strain: f64,
    /// Time since shear started (units tau_d; under quasistatic shear the relaxation
    /// times summed).
    pub time: f64,
    /// Total elastic energy `E` of the bubble-bubble pairs.
    pub energy: f64,
    /// Pairs `i < j` with `d_ij < R_i + R_j`, sorted lexicographically.
    pub overlaps: &'a [Pair],
    /// Pairs `i < j` with `d_ij < a (R_i + R_j)`, sorted lexicographically (the T1
    /// proximity criterion; equal to `overlaps` when `a == 1`).
    pub neighbours: &'a [Pair],
}

/// Which of two sorted lists a pair was found in, when it is in only one of them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Only {
    Old,
    New,
}

/// Calls `f` for every pair in exactly one of the sorted lists `old` and `new`, in sorted
/// order, by a single merge: O(len) per call and no hashing.
fn sorted_diff(old: &[Pair], new: &[Pair], mut f: impl FnMut(Pair, Only)) {
    let (mut a, mut b) = (0, 0);
    while a < old.len() && b < new.len() {
        match old[a].cmp(&new[b]) {
            Ordering::Less => {
                f(old[a], Only::Old);
                a += 1;
            }
            Ordering::Greater => {
                f(new[b], Only::New);
                b += 1;
            }
            Ordering::Equal => {
                a += 1;
                b += 1;
            }
        }
    }
    old[a..].iter().for_each(|&p| f(p, Only::Old));
    new[b..].iter().for_each(|&p| f(p, Only::New));
}

/// The number of bubbles whose set of overlapping neighbours differs between the sorted
/// pair lists `old` and `new` (the bubbles of the pairs in only one of them); `marks` is
/// scratch, one per bubble, all false before and after.
fn changed_bubbles(old: &[Pair], new: &[Pair], marks: &mut [bool]) -> usize {
    let mut n = 0;
    sorted_diff(old, new, |(i, j), _| {
        for b in [i, j] {
            if !std::mem::replace(&mut marks[b as usize], true) {
                n += 1;
            }
        }
    });
    marks.fill(false);
    n
}

/// Ordinary neighbour turnover, the background of a drop's `N` (issue 12): the mean number
/// of bubbles whose set of overlapping neighbours changes between two states a strain `lag`
/// apart, for lags `delta 2^j`, `j = 0..LEVELS`, sampled over the measured part on the
/// grid of `delta` (the first state at or after each grid point). Level `j` compares the
/// states at grid multiples of `2^j`, so it keeps one list per level, not a history.
/// A drop of duration `d` then has an expected `N` of [`Turnover::expected`]`(d)` from
/// turnover alone, whatever happened in it.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Turnover {
    delta: f64,
    from: f64,
    /// Index of the next grid point.
    next: u64,
    marks: Vec<bool>,
    levels: Vec<TurnoverLevel>,
}

#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
struct TurnoverLevel {
    last: Option<(f64, Vec<Pair>)>,
    sum_n: f64,
    sum_lag: f64,
    count: u64,
}

/// Lags `delta, 2 delta, ..., 2^(LEVELS-1) delta`.
pub const TURNOVER_LEVELS: usize = 12;

impl Turnover {
    /// Turnover of `n_bubbles` bubbles from strain `from`, on a grid of `delta`.
    pub fn new(n_bubbles: usize, from: f64, delta: f64) -> Turnover {
        Turnover {
            delta,
            from,
            next: 0,
            marks: vec![false; n_bubbles],
            levels: vec![TurnoverLevel::default(); TURNOVER_LEVELS],
        }
    }

    /// Feeds the overlap list of the state at `strain` (increasing); only the first state
    /// at or after each grid point is sampled.
    pub fn observe(&mut self, strain: f64, overlaps: &[Pair]) {
        // a state within round-off of a grid point is on it
        let eps = 1e-9;
        if (strain - self.from) / self.delta < self.next as f64 - eps {
            return;
        }
        let m = self.next;
        self.next = ((strain - self.from) / self.delta + eps).floor() as u64 + 1;
        for (j, level) in self.levels.iter_mut().enumerate() {
            if !m.is_multiple_of(1u64 << j) {
                break;
            }
            if let Some((s0, old)) = &level.last {
                level.sum_n += changed_bubbles(old, overlaps, &mut self.marks) as f64;
                level.sum_lag += strain - s0;
                level.count += 1;
            }
            level.last = Some((strain, overlaps.to_vec()));
        }
    }

    /// `(mean lag, mean N)` of every level with samples, by increasing lag.
    pub fn table(&self) -> Vec<(f64, f64)> {
        self.levels
            .iter()
            .filter(|l| l.count > 0)
            .map(|l| (l.sum_lag / l.count as f64, l.sum_n / l.count as f64))
            .collect()
    }

    /// The `N` expected from turnover over a strain `d`: interpolated linearly in `d`
    /// between the lags of [`Turnover::table`], proportional to `d` below the smallest, the
    /// largest lag's above it; `None` without samples.
    pub fn expected(&self, d: f64) -> Option<f64> {
        let t = self.table();
        let &(l0, n0) = t.first()?;
        if d <= l0 {
            return Some(n0 * d / l0);
        }
        Some(match t.windows(2).find(|w| d <= w[1].0) {
            Some(w) => w[0].1 + (w[1].1 - w[0].1) * (d - w[0].0) / (w[1].0 - w[0].0),
            None => t[t.len() - 1].1,
        })
    }

    /// Checks a sampler read back from a checkpoint against a system of `n` bubbles.
    pub fn validate(&self, n: usize) -> Result<(), StateError> {
        if self.marks.len() != n
            || self.marks.iter().any(|&c| c)
            || self.levels.len() != TURNOVER_LEVELS
        {
            return Err(
                format!("turnover: marks for {} bubbles, not {n}", self.marks.len()).into(),
            );
        }
        for l in &self.levels {
            if let Some((_, p)) = &l.last {
                valid_pairs(p, n).map_err(|m| format!("turnover: {m}"))?;
            }
        }
        Ok(())
    }
}

fn is_sorted_pairs(pairs: &[Pair]) -> bool {
    pairs.windows(2).all(|w| w[0] < w[1]) && pairs.iter().all(|&(i, j)| i < j)
}

/// One energy drop (MODEL.md §7).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Drop {
    /// Strain of the local maximum where the drop starts.
    pub start_strain: f64,
    /// Strain of the next local minimum, where it ends.
    pub end_strain: f64,
    /// Times of the start and end (units tau_d).
    pub start_time: f64,
    /// Time of the end (units tau_d).
    pub end_time: f64,
    /// Energy at the start.
    pub e_start: f64,
    /// Energy at the end.
    pub e_end: f64,
    /// `Delta E = E_start - E_end > 0`.
    pub delta_e: f64,
    /// `N`: bubbles whose set of overlapping neighbours at the end differs from that at the start.
    pub n_changed: usize,
    /// `N >= MIN_COUNTED_N`; only counted drops enter statistics.
    pub counted: bool,
}

impl Drop {
    /// Duration in strain, `end_strain - start_strain`.
    pub fn duration(&self) -> f64 {
        self.end_strain - self.start_strain
    }

    /// Duration in time (units tau_d).
    pub fn duration_tau(&self) -> f64 {
        self.end_time - self.start_time
    }

    /// `Delta E / E_b`, with `E_b` the mean energy per bubble over the measured part.
    pub fn delta_e_over_eb(&self, e_b: f64) -> f64 {
        self.delta_e / e_b
    }
}

/// The state of one candidate extremum: where it was and which pairs overlapped there.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
struct Extremum {
    strain: f64,
    time: f64,
    energy: f64,
    overlaps: Vec<Pair>,
}

impl Extremum {
    /// Reuses the buffer: after the first few frames this never allocates.
    fn set(&mut self, f: &Frame) {
        self.strain = f.strain;
        self.time = f.time;
        self.energy = f.energy;
        self.overlaps.clear();
        self.overlaps.extend_from_slice(f.overlaps);
    }
}

/// The last strict change of the energy seen inside the measured part.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
enum Trend {
    /// No strict change yet.
    Flat,
    Rising,
    /// Falling; `in_drop` is false for a decrease with no rise before it in the measured part,
    /// which MODEL.md §7 does not count as a drop.
    Falling {
        in_drop: bool,
    },
}

/// Finds energy drops online (MODEL.md §7).
///
/// A drop starts at a local maximum that `E` reached by rising and ends at the next local
/// minimum; `Delta E = E_start - E_end`, its duration is the strain between them. Equal
/// consecutive energies neither start nor end a drop, so a plateau is part of whatever
/// extremum or slope it lies on. At a plateau extremum the **first** frame of the plateau is
/// taken (the strain where the extreme value was first reached), both for the maximum that
/// starts a drop and for the minimum that ends it; this choice affects the duration and `N`,
/// never `Delta E`.
///
/// Frames with `strain < measure_from_strain` are ignored entirely, so a decrease at the very
/// start of the measured part is not a drop, and a drop still running when the run ends
/// (no minimum reached yet) is not recorded.
///
/// `N` compares the overlap lists at the start and end frames only: a pair that touches and
/// separates again inside the drop changes nobody's set. Drops with `N < MIN_COUNTED_N` are
/// kept with `counted = false`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct DropDetector {
    measure_from: f64,
    /// Scratch marks, one per bubble, all false between calls.
    changed: Vec<bool>,
    trend: Trend,
    last_energy: Option<f64>,
    /// The latest frame that could start a drop (the running maximum while rising), then the
    /// start of the drop in progress.
    start: Extremum,
    /// The latest frame that could end the drop in progress.
    end: Extremum,
    drops: Vec<Drop>,
}

impl DropDetector {
    /// A detector for a system of `n_bubbles` bubbles (indices in `overlaps` must be below
    /// it) that ignores frames with `strain < measure_from_strain`.
    pub fn new(n_bubbles: usize, measure_from_strain: f64) -> Self {
        Self {
            measure_from: measure_from_strain,
            changed: vec![false; n_bubbles],
            trend: Trend::Flat,
            last_energy: None,
            start: Extremum::default(),
            end: Extremum::default(),
            drops: Vec::new(),
        }
    }

    /// Feeds one accepted step. Frames must come in increasing strain.
    pub fn observe(&mut self, f: &Frame) {
        debug_assert!(
            is_sorted_pairs(f.overlaps),
            "overlaps must be sorted pairs i < j"
        );
        if f.strain < self.measure_from {
            return;
        }
        let Some(last) = self.last_energy.replace(f.energy) else {
            return;
        };
        if f.energy > last {
            if self.trend == (Trend::Falling { in_drop: true }) {
                self.record();
            }
            self.start.set(f);
            self.trend = Trend::Rising;
        } else if f.energy < last {
            let in_drop = matches!(self.trend, Trend::Rising | Trend::Falling { in_drop: true });
            if in_drop {
                self.end.set(f);
            }
            self.trend = Trend::Falling { in_drop };
        }
    }

    fn record(&mut self) {
        let n = changed_bubbles(&self.start.overlaps, &self.end.overlaps, &mut self.changed);
        self.drops.push(Drop {
            start_strain: self.start.strain,
            end_strain: self.end.strain,
            start_time: self.start.time,
            end_time: self.end.time,
            e_start: self.start.energy,
            e_end: self.end.energy,
            delta_e: self.start.energy - self.end.energy,
            n_changed: n,
            counted: n >= MIN_COUNTED_N,
        });
    }

    /// The drops completed so far.
    pub fn drops(&self) -> &[Drop] {
        &self.drops
    }

    /// Ends the run: the completed drops; one still running is discarded.
    pub fn finish(self) -> Vec<Drop> {
        self.drops
    }

    /// Checks a detector read back from a checkpoint against a system of `n` bubbles.
    pub fn validate(&self, n: usize) -> Result<(), StateError> {
        if self.changed.len() != n || self.changed.iter().any(|&c| c) {
            return Err(format!(
                "drop detector: marks for {} bubbles, not {n}",
                self.changed.len()
            )
            .into());
        }
        for e in [&self.start, &self.end] {
            valid_pairs(&e.overlaps, n).map_err(|m| format!("drop detector: {m}"))?;
        }
        Ok(())
    }
}

/// A pair list as the detectors keep it: sorted pairs `i < j < n`.
fn valid_pairs(pairs: &[Pair], n: usize) -> Result<(), StateError> {
    if !is_sorted_pairs(pairs) {
        return Err("a pair list is not sorted pairs i < j".into());
    }
    match pairs.iter().find(|&&(_, j)| j as usize >= n) {
        Some(p) => Err(format!("pair {p:?} names a bubble beyond {n}").into()),
        None => Ok(()),
    }
}

/// One T1 event (MODEL.md §7): neighbours `i`, `j` separated, then `k`, `l` (common neighbours of
/// `i` and `j` when they separated) became neighbours.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct T1 {
    /// First bubble of the neighbour pair that separated (`i < j`).
    pub i: u32,
    /// Second bubble of the pair that separated.
    pub j: u32,
    /// First of the two common neighbours of `i` and `j` that became neighbours (`k < l`).
    pub k: u32,
    /// Second of the common neighbours that became neighbours.
    pub l: u32,
    /// Strain of the first frame in which `i`, `j` are no longer neighbours.
    pub begin_strain: f64,
    /// Strain of the first frame in which `k`, `l` are neighbours.
    pub end_strain: f64,
    /// Times of the begin and end (units tau_d).
    #[serde(default)]
    pub begin_time: f64,
    /// Time of the end (units tau_d).
    #[serde(default)]
    pub end_time: f64,
    /// `begin_strain >= measure_from_strain` (the duration cutoff holds for every recorded T1).
    pub counted: bool,
}

impl T1 {
    /// The event's time: the midpoint `(begin + end) / 2`.
    pub fn mid_strain(&self) -> f64 {
        0.5 * (self.begin_strain + self.end_strain)
    }

    /// Duration in strain, `end - begin`.
    pub fn duration(&self) -> f64 {
        self.end_strain - self.begin_strain
    }
}

/// A separated pair waiting for one of its candidate pairs to connect.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct Pending {
    i: u32,
    j: u32,
    begin: f64,
    begin_time: f64,
    /// Pairs of common neighbours of `i` and `j`, not neighbours of each other, sorted.
    candidates: Vec<Pair>,
}

/// Finds T1 events online (MODEL.md §7).
///
/// A T1 begins when a neighbour pair `(i, j)` separates while bubbles `k` and `l` are each
/// neighbours of both `i` and `j` in the frame before; it ends at the first frame in which
/// `k` and `l` are neighbours; it is cancelled if `i` and `j` reconnect first.
///
/// Choices where the definition is silent:
/// - One event per separating pair. When `i` and `j` had several common neighbours, every pair
///   of them that were not already neighbours of each other is a candidate, and the first
///   candidate to connect ends the event and names `k`, `l` (the lexicographically smallest if
///   several connect in the same frame). One new pair may end events of several separated
///   pairs.
/// - If `i`, `j` reconnect in the same frame as a candidate connects, the event is cancelled:
///   no exchange of neighbours happened.
/// - A separation and a candidate connecting in the same frame give a T1 of duration 0.
/// - A pending event whose age reaches `max_duration` is discarded, not recorded: it could
///   never be counted, and dropping it keeps memory bounded. Every recorded event therefore
///   has `duration < max_duration`; `counted` says whether it began inside the measured part.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct T1Detector {
    max_duration: f64,
    measure_from: f64,
    /// Neighbour list of the previous frame.
    prev: Vec<Pair>,
    /// Sorted neighbour sets of the previous frame, kept in step with `prev` from the diffs.
    adjacency: Vec<Vec<u32>>,
    /// Scratch for the pairs that disappeared and appeared in this frame (sorted).
    removed: Vec<Pair>,
    added: Vec<Pair>,
    pending: Vec<Pending>,
    events: Vec<T1>,
}

impl T1Detector {
    /// A detector that discards events lasting `max_duration` strain or longer and counts those
    /// that begin at `strain >= measure_from_strain`.
    pub fn new(max_duration: f64, measure_from_strain: f64) -> Self {
        Self {
            max_duration,
            measure_from: measure_from_strain,
            prev: Vec::new(),
            adjacency: Vec::new(),
            removed: Vec::new(),
            added: Vec::new(),
            pending: Vec::new(),
            events: Vec::new(),
        }
    }

    /// Feeds one accepted step. Frames must come in increasing strain; the first one only sets
    /// the initial neighbours.
    pub fn observe(&mut self, f: &Frame) {
        debug_assert!(
            is_sorted_pairs(f.neighbours),
            "neighbours must be sorted pairs i < j"
        );
        let (removed, added) = (&mut self.removed, &mut self.added);
        removed.clear();
        added.clear();
        sorted_diff(&self.prev, f.neighbours, |p, only| match only {
            Only::Old => removed.push(p),
            Only::New => added.push(p),
        });

        // Common neighbours are taken before this frame's changes are applied.
        for &(i, j) in removed.iter() {
            let candidates = candidate_pairs(&self.adjacency, i, j);
            if !candidates.is_empty() {
                self.pending.push(Pending {
                    i,
                    j,
                    begin: f.strain,
                    begin_time: f.time,
                    candidates,
                });
            }
        }
        for &(i, j) in removed.iter() {
            unlink(&mut self.adjacency, i, j);
        }
        for &(i, j) in added.iter() {
            link(&mut self.adjacency, i, j);
        }

        let (added, events) = (&self.added, &mut self.events);
        let (max_duration, measure_from) = (self.max_duration, self.measure_from);
        self.pending.retain(|p| {
            if f.strain - p.begin >= max_duration || added.binary_search(&(p.i, p.j)).is_ok() {
                return false;
            }
            match p.candidates.iter().find(|c| added.binary_search(c).is_ok()) {
                Some(&(k, l)) => {
                    events.push(T1 {
                        i: p.i,
                        j: p.j,
                        k,
                        l,
                        begin_strain: p.begin,
                        end_strain: f.strain,
                        begin_time: p.begin_time,
                        end_time: f.time,
                        counted: p.begin >= measure_from,
                    });
                    false
                }
                None => true,
            }
        });

        self.prev.clear();
        self.prev.extend_from_slice(f.neighbours);
    }

    /// The T1 events completed so far, in order of their end.
    pub fn events(&self) -> &[T1] {
        &self.events
    }

    /// Ends the run: the completed events; pending ones are discarded.
    pub fn finish(self) -> Vec<T1> {
        self.events
    }

    /// Checks a detector read back from a checkpoint against a system of `n` bubbles.
    pub fn validate(&self, n: usize) -> Result<(), StateError> {
        let bad = |m: String| StateError(format!("T1 detector: {m}"));
        valid_pairs(&self.prev, n).map_err(|e| bad(e.0))?;
        if self.adjacency.len() > n {
            return Err(bad(format!(
                "adjacency of {} bubbles, not {n}",
                self.adjacency.len()
            )));
        }
        // the adjacency is the previous frame's pairs, kept in step with them
        let mut rebuilt: Vec<Vec<u32>> = Vec::new();
        for &(i, j) in &self.prev {
            link(&mut rebuilt, i, j);
        }
        let same = (0..n).all(|b| {
            let of = |a: &Vec<Vec<u32>>| a.get(b).map_or(&[][..], |v| v.as_slice()).to_vec();
            of(&rebuilt) == of(&self.adjacency)
        });
        if !same {
            return Err(bad("adjacency does not match the previous frame".into()));
        }
        for p in &self.pending {
            if p.i >= p.j || p.j as usize >= n || !p.begin.is_finite() {
                return Err(bad(format!("pending event ({}, {}) is invalid", p.i, p.j)));
            }
            valid_pairs(&p.candidates, n).map_err(|e| bad(e.0))?;
        }
        Ok(())
    }
}

/// Pairs `(k, l)`, `k < l`, of common neighbours of `i` and `j` that are not neighbours of
/// each other, sorted.
fn candidate_pairs(adjacency: &[Vec<u32>], i: u32, j: u32) -> Vec<Pair> {
    let empty = Vec::new();
    let of = |b: u32| adjacency.get(b as usize).unwrap_or(&empty);
    let (a, b) = (of(i), of(j));
    let (mut x, mut y) = (0, 0);
    let mut common = Vec::new();
    while x < a.len() && y < b.len() {
        match a[x].cmp(&b[y]) {
            Ordering::Less => x += 1,
            Ordering::Greater => y += 1,
            Ordering::Equal => {
                common.push(a[x]);
                x += 1;
                y += 1;
            }
        }
    }
    let mut pairs = Vec::new();
    for (n, &k) in common.iter().enumerate() {
        for &l in &common[n + 1..] {
            if of(k).binary_search(&l).is_err() {
                pairs.push((k, l));
            }
        }
    }
    pairs
}

fn link(adjacency: &mut Vec<Vec<u32>>, i: u32, j: u32) {
    let needed = i.max(j) as usize + 1;
    if adjacency.len() < needed {
        adjacency.resize_with(needed, Vec::new);
    }
    for (a, b) in [(i, j), (j, i)] {
        let set = &mut adjacency[a as usize];
        if let Err(at) = set.binary_search(&b) {
            set.insert(at, b);
        }
    }
}

/// Only called for pairs present in the previous frame, hence already linked.
fn unlink(adjacency: &mut [Vec<u32>], i: u32, j: u32) {
    for (a, b) in [(i, j), (j, i)] {
        let set = &mut adjacency[a as usize];
        if let Ok(at) = set.binary_search(&b) {
            set.remove(at);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::stats::tests::Lcg;

    /// Feeds an energy series without contacts, one frame per `dstrain`, from strain 0.
    fn drops_of(energies: &[f64], dstrain: f64, measure_from: f64) -> Vec<Drop> {
        let mut d = DropDetector::new(0, measure_from);
        for (n, &energy) in energies.iter().enumerate() {
            d.observe(&Frame {
                strain: n as f64 * dstrain,
                time: n as f64,
                energy,
                overlaps: &[],
                neighbours: &[],
            });
        }
        d.finish()
    }

    /// One new pair of fresh bubbles touches at each grid step: over a lag of `k` steps
    /// exactly `2k` bubbles change their neighbours.
    #[test]
    fn turnover_of_a_constructed_trajectory() {
        let (delta, steps) = (0.01, 300u32);
        let mut t = Turnover::new(2 * steps as usize, 0.05, delta);
        let mut pairs: Vec<Pair> = Vec::new();
        for k in 0..steps {
            pairs.push((2 * k, 2 * k + 1));
            // on the grid, and again off it with the same contacts (ignored)
            t.observe(k as f64 * delta, &pairs);
            t.observe((k as f64 + 0.5) * delta, &pairs);
        }
        let table = t.table();
        assert_eq!(
            table.len(),
            9,
            "lags up to 256 steps in 295 measured: {table:?}"
        );
        for (j, &(lag, n)) in table.iter().enumerate() {
            let k = (1u32 << j) as f64;
            assert!(
                (lag - k * delta).abs() < 1e-9 && n == 2.0 * k,
                "{j}: {lag} {n}"
            );
        }
        assert_eq!(t.expected(0.005), Some(1.0));
        assert!((t.expected(0.015).unwrap() - 3.0).abs() < 1e-9);
        assert_eq!(t.expected(100.0), Some(512.0));
        assert!(t.validate(2 * steps as usize).is_ok());
        assert!(Turnover::new(4, 0.0, 0.1).expected(1.0).is_none());
    }

    #[test]
    fn drops_of_a_constructed_series() {
        // Frames 0..4 lie before the measured part (strain 0.4) and hold a drop to be ignored.
        // Measured: 5 -> 4 is a decrease with no rise before it; 4 -> 7 rises to a plateau
        // 7,7,7 (start = its first point, frame 8); fall 3, plateau 3 (inside the drop), 2,
        // plateau 2 (end = first point, frame 13); rise 6 (frame 15); one-step drop to 5;
        // rise to 9; fall to 1 still running at the end.
        let e = [
            0.0, 10.0, 0.0, 5.0, // before the measured part
            5.0, 4.0, 4.0, 4.5, 7.0, 7.0, 7.0, 3.0, 3.0, 2.0, 2.0, 6.0, 5.0, 8.0, 9.0, 1.0,
        ];
        let drops = drops_of(&e, 0.1, 0.4 - 1e-12);
        assert_eq!(drops.len(), 2, "{drops:?}");
        let (a, b) = (drops[0], drops[1]);
        assert!((a.start_strain - 0.8).abs() < 1e-12 && (a.end_strain - 1.3).abs() < 1e-12);
        assert_eq!((a.e_start, a.e_end, a.delta_e), (7.0, 2.0, 5.0));
        assert!((a.duration() - 0.5).abs() < 1e-12);
        assert!((b.start_strain - 1.5).abs() < 1e-12 && (b.end_strain - 1.6).abs() < 1e-12);
        assert_eq!(b.delta_e, 1.0);
    }

    #[test]
    fn drop_right_after_the_first_measured_step_is_found() {
        let drops = drops_of(&[1.0, 3.0, 2.0, 2.5], 1.0, 0.0);
        assert_eq!(drops.len(), 1);
        assert_eq!((drops[0].start_strain, drops[0].end_strain), (1.0, 2.0));
        assert!(drops_of(&[3.0, 2.0, 1.0], 1.0, 0.0).is_empty());
        assert!(drops_of(&[1.0, 2.0, 1.0], 1.0, 0.0).is_empty());
    }

    #[test]
    fn noise_below_the_step_changes_no_drop() {
        // A sawtooth: rises of 1 per frame from 4 to 9, then a 3-frame drop to 3 (size 6),
        // with deterministic jitter of 1e-6, too small to reverse any step.
        let mut rng = Lcg(12345);
        let mut e = Vec::new();
        let mut expected = Vec::new();
        for _ in 0..5 {
            let base = e.len();
            e.extend([4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 7.0, 5.0, 3.0]);
            expected.push((base + 5, base + 8));
        }
        e.push(4.0);
        for v in &mut e {
            *v += 1e-6 * (rng.next_f64() - 0.5);
        }
        let drops = drops_of(&e, 0.01, 0.0);
        assert_eq!(drops.len(), expected.len(), "{drops:?}");
        for (d, &(s, t)) in drops.iter().zip(&expected) {
            assert!((d.start_strain - s as f64 * 0.01).abs() < 1e-12);
            assert!((d.end_strain - t as f64 * 0.01).abs() < 1e-12);
            assert_eq!(d.delta_e, e[s] - e[t]);
            assert!((d.delta_e - 6.0).abs() < 1e-5);
        }
    }

    #[test]
    fn n_compares_start_and_end_contacts_only() {
        let frames: [(f64, &[Pair]); 7] = [
            (1.0, &[(0, 1), (0, 5), (1, 2), (2, 3), (4, 5)]),
            // Maximum: the reference contacts.
            (2.0, &[(0, 1), (1, 2), (2, 3), (4, 5)]),
            // (3, 4) touches inside the drop and separates again before its end.
            (1.5, &[(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)]),
            // Minimum: 0 left 1 for 2, so 0, 1, 2 changed.
            (1.0, &[(0, 2), (1, 2), (2, 3), (4, 5)]),
            // Rising again, with a new contact that must not count.
            (1.2, &[(0, 2), (1, 2), (2, 3), (3, 5), (4, 5)]),
            // A drop in which only 4 and 5 separate: N = 2.
            (0.5, &[(0, 2), (1, 2), (2, 3), (3, 5)]),
            (0.7, &[(0, 2), (1, 2), (2, 3), (3, 5)]),
        ];
        let mut d = DropDetector::new(6, 0.0);
        for (n, (energy, overlaps)) in frames.iter().enumerate() {
            d.observe(&Frame {
                strain: n as f64,
                time: n as f64,
                energy: *energy,
                overlaps,
                neighbours: overlaps,
            });
        }
        let drops = d.finish();
        assert_eq!(drops.len(), 2);
        assert_eq!((drops[0].n_changed, drops[0].counted), (3, true));
        assert_eq!((drops[1].n_changed, drops[1].counted), (2, false));
    }

    /// Runs a neighbour trajectory given as (strain, pairs).
    fn t1s_of(traj: &[(f64, &[Pair])], max_duration: f64, measure_from: f64) -> Vec<T1> {
        let mut d = T1Detector::new(max_duration, measure_from);
        for &(strain, neighbours) in traj {
            d.observe(&Frame {
                strain,
                time: strain,
                energy: 0.0,
                overlaps: neighbours,
                neighbours,
            });
        }
        d.finish()
    }

    // Bubbles 0, 1 (i, j) are neighbours; 2 and 3 (k, l) each touch both.
    const BEFORE: &[Pair] = &[(0, 1), (0, 2), (0, 3), (1, 2), (1, 3)];
    const APART: &[Pair] = &[(0, 2), (0, 3), (1, 2), (1, 3)];
    const AFTER: &[Pair] = &[(0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

    #[test]
    fn one_t1_when_i_j_separate_then_k_l_meet() {
        let traj: [(f64, &[Pair]); 5] = [
            (0.0, BEFORE),
            (0.1, BEFORE),
            (0.2, APART),
            (0.3, APART),
            (0.6, AFTER),
        ];
        let t1s = t1s_of(&traj, 2.0, 0.0);
        assert_eq!(t1s.len(), 1);
        let t = t1s[0];
        assert_eq!((t.i, t.j, t.k, t.l), (0, 1, 2, 3));
        assert_eq!((t.begin_strain, t.end_strain), (0.2, 0.6));
        assert!((t.mid_strain() - 0.4).abs() < 1e-12);
        assert!((t.duration() - 0.4).abs() < 1e-12);
        assert!(t.counted);
        assert!(!t1s_of(&traj, 2.0, 0.25)[0].counted);
    }

    #[test]
    fn no_t1_when_i_j_reconnect_first() {
        let both: &[Pair] = &[(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];
        let traj: [(f64, &[Pair]); 4] = [(0.0, BEFORE), (0.2, APART), (0.3, BEFORE), (0.6, both)];
        assert!(t1s_of(&traj, 2.0, 0.0).is_empty());
        // Reconnecting in the very frame where k, l meet also cancels.
        assert!(t1s_of(&[(0.0, BEFORE), (0.2, APART), (0.6, both)], 2.0, 0.0).is_empty());
    }

    #[test]
    fn t1_longer_than_the_cutoff_is_not_counted() {
        // duration 2.0 reaches the cutoff: the pending event is discarded, nothing recorded
        let traj: [(f64, &[Pair]); 3] = [(0.0, BEFORE), (0.2, APART), (2.2, AFTER)];
        assert_eq!(t1s_of(&traj, 2.0, 0.0), vec![]);
        // just below the cutoff it is recorded and counted, with its duration
        let traj: [(f64, &[Pair]); 3] = [(0.0, BEFORE), (0.2, APART), (2.1, AFTER)];
        let t1s = t1s_of(&traj, 2.0, 0.0);
        assert_eq!(t1s.len(), 1);
        assert!(t1s[0].counted && (t1s[0].duration() - 1.9).abs() < 1e-12);
        // the cutoff is the detector's own: a longer one keeps the first event
        let traj: [(f64, &[Pair]); 3] = [(0.0, BEFORE), (0.2, APART), (2.2, AFTER)];
        assert_eq!(t1s_of(&traj, 3.0, 0.0).len(), 1);
    }

    #[test]
    fn switch_within_one_step_has_zero_duration() {
        let switched: &[Pair] = &[(0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];
        let t1s = t1s_of(&[(0.0, BEFORE), (0.5, switched)], 2.0, 0.0);
        assert_eq!(t1s.len(), 1);
        assert_eq!(t1s[0].duration(), 0.0);
    }

    #[test]
    fn several_candidates_give_one_event_ended_by_the_first_to_meet() {
        // 0, 1 share neighbours 2, 3, 4; 2-3 already touch, so candidates are 2-4 and 3-4.
        let before: &[Pair] = &[
            (0, 1),
            (0, 2),
            (0, 3),
            (0, 4),
            (1, 2),
            (1, 3),
            (1, 4),
            (2, 3),
        ];
        let apart: &[Pair] = &[(0, 2), (0, 3), (0, 4), (1, 2), (1, 3), (1, 4), (2, 3)];
        let first: &[Pair] = &[
            (0, 2),
            (0, 3),
            (0, 4),
            (1, 2),
            (1, 3),
            (1, 4),
            (2, 3),
            (3, 4),
        ];
        let second: &[Pair] = &[
            (0, 2),
            (0, 3),
            (0, 4),
            (1, 2),
            (1, 3),
            (1, 4),
            (2, 3),
            (2, 4),
            (3, 4),
        ];
        let traj: [(f64, &[Pair]); 4] = [(0.0, before), (0.1, apart), (0.2, first), (0.3, second)];
        let t1s = t1s_of(&traj, 2.0, 0.0);
        assert_eq!(t1s.len(), 1);
        assert_eq!((t1s[0].k, t1s[0].l, t1s[0].end_strain), (3, 4, 0.2));
    }
}
