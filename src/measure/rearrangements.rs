//! Spatially resolved rearrangements (MODEL.md §7): T1 events clustered in space and time.
//!
//! The total energy hides local releases (the paper's own caveat, its section III): when
//! several rearrangements run at once in a large system their drops merge into one
//! undulation of `E`, and the literal drop rate falls like `1/N_bub`. A rearrangement is
//! local: here it is a burst of T1 events (MODEL.md §7) in space and time. The moment of a T1 is
//! its end, when the new neighbours meet (the exchange of neighbours is complete); a T1
//! joins a cluster when it shares a bubble with it or its centre lies within
//! `link_distance` of one of the cluster's T1s (minimum image across the periodic seam),
//! and it ended within `link_strain` of the cluster's last T1. A cluster is closed when no
//! T1 has joined it for `link_strain`; it is an event if it involves at least
//! [`MIN_BUBBLES`] bubbles.
//!
//! Each event has a time span (first begin to last end of its T1s), a centre (the mean
//! position of its bubbles at its end, x averaged on the circle of the periodic box), its
//! size (distinct bubbles of its T1s) and the energy it released: the sum over those bubbles
//! of their elastic energy (half of each of their pairs' energies) when they first joined
//! minus when the event closed. The rate of events per bubble per unit strain is intensive:
//! it does not depend on the system size where the physics does not.

use super::events::T1;
use crate::model::geometry::SimBox;
use crate::model::StateError;
use serde::{Deserialize, Serialize};

/// Events involving fewer bubbles than this are not counted (a single T1 involves four).
pub const MIN_BUBBLES: usize = 4;

/// One rearrangement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rearrangement {
    /// Earliest begin of its T1s (strain).
    pub start_strain: f64,
    /// Latest end of its T1s (strain).
    pub end_strain: f64,
    /// Earliest begin of its T1s in time (units tau_d).
    pub start_time: f64,
    /// Latest end of its T1s in time (units tau_d).
    pub end_time: f64,
    /// Centre (units `<R>`, x in `[0, L_x)`).
    pub x: f64,
    /// Centre's y (units ⟨R⟩).
    pub y: f64,
    /// Distinct bubbles of its T1s.
    pub n_bubbles: usize,
    /// T1 events in it.
    pub n_t1: usize,
    /// Elastic energy released by its bubbles (units F0 ⟨R⟩).
    pub delta_e: f64,
    /// Began inside the measured part.
    pub counted: bool,
}

/// A cluster still open.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Cluster {
    start_strain: f64,
    end_strain: f64,
    /// End of the T1 that joined last (the linking time).
    last_end: f64,
    start_time: f64,
    end_time: f64,
    /// Distinct bubbles, sorted, with their energy when they joined.
    bubbles: Vec<(u32, f64)>,
    /// Centres of its T1s, for linking.
    centres: Vec<[f64; 2]>,
    n_t1: usize,
}

/// Clusters T1 events online, as the T1 detector completes them.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RearrangementDetector {
    /// Largest distance between T1 centres that links them (units ⟨R⟩,
    /// `analysis.event_link_distance`).
    pub link_distance: f64,
    /// Largest strain between the end of a cluster's last T1 and the end of one that joins
    /// it (`analysis.event_link_strain`); a cluster nothing joined for this long is closed.
    pub link_strain: f64,
    measure_from: f64,
    /// T1 events of the T1 detector taken so far.
    seen: usize,
    open: Vec<Cluster>,
    done: Vec<Rearrangement>,
}

/// What the detector needs of the current state.
pub struct Snapshot<'a> {
    /// The run's strain.
    pub strain: f64,
    /// Time since shear started (units tau_d).
    pub time: f64,
    /// Bubble centres (unwrapped, units ⟨R⟩).
    pub pos: &'a [[f64; 2]],
    /// The box (its minimum image).
    pub bx: SimBox,
    /// Per-bubble elastic energy (half of each of its pairs').
    pub energy: &'a [f64],
}

impl RearrangementDetector {
    /// A detector linking T1s within `link_distance` and `link_strain`, counting the events
    /// that begin at `strain >= measure_from`.
    pub fn new(link_distance: f64, link_strain: f64, measure_from: f64) -> Self {
        RearrangementDetector {
            link_distance,
            link_strain,
            measure_from,
            seen: 0,
            open: Vec::new(),
            done: Vec::new(),
        }
    }

    /// Takes the T1 events completed since the last call (`all` is the T1 detector's list),
    /// links them into clusters, and closes the clusters nothing joined for `link_strain`.
    pub fn observe(&mut self, all: &[T1], s: &Snapshot) {
        let new = all.len().saturating_sub(self.seen).min(all.len());
        for t in &all[all.len() - new..] {
            self.add(t, s);
        }
        self.seen = all.len();
        let horizon = s.strain - self.link_strain;
        let mut k = 0;
        while k < self.open.len() {
            if self.open[k].last_end < horizon {
                let c = self.open.swap_remove(k);
                self.close(c, s);
            } else {
                k += 1;
            }
        }
    }

    fn add(&mut self, t: &T1, s: &Snapshot) {
        let quad = [t.i, t.j, t.k, t.l];
        let centre = centre_of(&quad, s);
        // T1s arrive in the order they end, so `t` ends last
        let near = |c: &Cluster| {
            let in_time = t.end_strain - c.last_end <= self.link_strain;
            in_time
                && (quad
                    .iter()
                    .any(|b| c.bubbles.binary_search_by_key(b, |e| e.0).is_ok())
                    || c.centres
                        .iter()
                        .any(|x| distance(*x, centre, &s.bx) < self.link_distance))
        };
        // every open cluster this T1 touches merges into one
        let mut merged = Cluster {
            start_strain: t.begin_strain,
            end_strain: t.end_strain,
            last_end: t.end_strain,
            start_time: t.begin_time,
            end_time: t.end_time,
            ..Cluster::default()
        };
        let mut k = 0;
        while k < self.open.len() {
            if near(&self.open[k]) {
                let c = self.open.swap_remove(k);
                merged.start_strain = merged.start_strain.min(c.start_strain);
                merged.end_strain = merged.end_strain.max(c.end_strain);
                merged.start_time = merged.start_time.min(c.start_time);
                merged.end_time = merged.end_time.max(c.end_time);
                merged.bubbles.extend(c.bubbles);
                merged.centres.extend(c.centres);
                merged.n_t1 += c.n_t1;
            } else {
                k += 1;
            }
        }
        merged
            .bubbles
            .extend(quad.iter().map(|&b| (b, s.energy[b as usize])));
        // keep each bubble's earliest energy: sort by bubble, earliest entry first (stable)
        merged.bubbles.sort_by_key(|e| e.0);
        merged.bubbles.dedup_by_key(|e| e.0);
        merged.centres.push(centre);
        merged.n_t1 += 1;
        self.open.push(merged);
    }

    fn close(&mut self, c: Cluster, s: &Snapshot) {
        if c.bubbles.len() < MIN_BUBBLES {
            return;
        }
        let ids: Vec<u32> = c.bubbles.iter().map(|e| e.0).collect();
        let [x, y] = centre_of(&ids, s);
        let delta_e = c
            .bubbles
            .iter()
            .map(|&(b, e0)| e0 - s.energy[b as usize])
            .sum();
        self.done.push(Rearrangement {
            start_strain: c.start_strain,
            end_strain: c.end_strain,
            start_time: c.start_time,
            end_time: c.end_time,
            x,
            y,
            n_bubbles: ids.len(),
            n_t1: c.n_t1,
            delta_e,
            counted: c.start_strain >= self.measure_from,
        });
    }

    /// The events closed so far.
    pub fn events(&self) -> &[Rearrangement] {
        &self.done
    }

    /// Ends the run: clusters still open are closed at the last state.
    pub fn finish(&mut self, s: &Snapshot) -> &[Rearrangement] {
        for c in std::mem::take(&mut self.open) {
            self.close(c, s);
        }
        &self.done
    }

    /// Checks a detector read back from a checkpoint against `n` bubbles.
    pub fn validate(&self, n: usize) -> Result<(), StateError> {
        let ok = self.open.iter().all(|c| {
            c.bubbles
                .iter()
                .all(|&(b, e)| (b as usize) < n && e.is_finite())
        });
        if ok {
            Ok(())
        } else {
            Err("rearrangement detector: a bubble beyond the system".into())
        }
    }
}

/// The mean position of `bubbles`, each taken at its image nearest to the first (so a
/// group across a seam has its centre at the seam, not in the middle of the box), folded
/// into the primary cell.
fn centre_of(bubbles: &[u32], s: &Snapshot) -> [f64; 2] {
    let first = s.pos[bubbles[0] as usize];
    let (mut dx, mut dy) = (0.0, 0.0);
    for &b in bubbles {
        let d = s.bx.separation(s.pos[b as usize], first);
        dx += d[0];
        dy += d[1];
    }
    let n = bubbles.len() as f64;
    s.bx.wrap([first[0] + dx / n, first[1] + dy / n])
}

/// Distance with the minimum image.
fn distance(a: [f64; 2], b: [f64; 2], bx: &SimBox) -> f64 {
    let d = bx.separation(a, b);
    d[0].hypot(d[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t1(q: [u32; 4], begin: f64, end: f64) -> T1 {
        T1 {
            i: q[0],
            j: q[1],
            k: q[2],
            l: q[3],
            begin_strain: begin,
            end_strain: end,
            begin_time: begin * 1e3,
            end_time: end * 1e3,
            counted: true,
        }
    }

    /// Runs T1s (completed at their end strain) through a detector on frames every 0.001.
    fn detect(pos: &[[f64; 2]], lx: f64, t1s: &[T1]) -> Vec<Rearrangement> {
        let energy: Vec<f64> = (0..pos.len()).map(|i| 1.0 + i as f64).collect();
        let mut d = RearrangementDetector::new(3.0, 0.01, 0.0);
        let mut done = Vec::new();
        for k in 0..=200 {
            let strain = k as f64 * 0.001;
            while let Some(t) = t1s.get(done.len()).filter(|t| t.end_strain <= strain) {
                done.push(*t);
            }
            let s = Snapshot {
                strain,
                time: strain * 1e3,
                pos,
                bx: SimBox::new(lx, lx),
                energy: &energy,
            };
            d.observe(&done, &s);
        }
        d.done
    }

    fn lattice(n: usize, spacing: f64) -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| [spacing * (i % 10) as f64, spacing * (i / 10) as f64])
            .collect()
    }

    #[test]
    fn two_simultaneous_separated_t1s_are_two_events() {
        let pos = lattice(100, 1.0);
        // bubbles around (1, 1) and around (7, 7): 8.5 apart
        let t1s = [
            t1([11, 12, 1, 21], 0.05, 0.06),
            t1([77, 78, 67, 87], 0.05, 0.06),
        ];
        let ev = detect(&pos, 10.0, &t1s);
        assert_eq!(ev.len(), 2, "{ev:?}");
        assert!(ev.iter().all(|e| e.n_bubbles == 4 && e.n_t1 == 1));
    }

    #[test]
    fn t1s_near_in_space_and_time_are_one_event_and_far_in_time_two() {
        let pos = lattice(100, 1.0);
        let near = [
            t1([11, 12, 1, 21], 0.02, 0.06),
            t1([13, 14, 3, 23], 0.055, 0.065),
        ];
        let ev = detect(&pos, 10.0, &near);
        assert_eq!(ev.len(), 1, "{ev:?}");
        assert_eq!((ev[0].n_bubbles, ev[0].n_t1), (8, 2));
        assert!(
            (ev[0].start_strain - 0.02).abs() < 1e-12 && (ev[0].end_strain - 0.065).abs() < 1e-12
        );
        assert!((ev[0].end_time - ev[0].start_time - 45.0).abs() < 1e-9);
        // the second ends 0.07 after the first: a separate event, however long it lasted
        let apart = [
            t1([11, 12, 1, 21], 0.05, 0.06),
            t1([13, 14, 3, 23], 0.03, 0.13),
        ];
        assert_eq!(detect(&pos, 10.0, &apart).len(), 2);
    }

    #[test]
    fn an_event_across_the_periodic_seam_is_one_event_centred_at_the_seam() {
        let pos = lattice(100, 1.0);
        // columns 0 and 9 are neighbours across the seam of a box 10 wide
        let t1s = [
            t1([10, 11, 0, 20], 0.05, 0.06),
            t1([18, 19, 9, 29], 0.05, 0.06),
        ];
        let ev = detect(&pos, 10.0, &t1s);
        assert_eq!(ev.len(), 1, "{ev:?}");
        let x = ev[0].x;
        assert!(!(1.0..9.0).contains(&x), "centre {x} is not at the seam");
    }

    #[test]
    fn no_t1_no_event_and_energy_release_is_counted_per_bubble() {
        let pos = lattice(100, 1.0);
        assert!(detect(&pos, 10.0, &[]).is_empty());
        // energies fall by 0.5 for the four bubbles between joining and closing
        let mut d = RearrangementDetector::new(3.0, 0.01, 0.0);
        let high = vec![2.0; 100];
        let low = vec![1.5; 100];
        let ts = [t1([11, 12, 1, 21], 0.05, 0.06)];
        fn snap<'a>(strain: f64, pos: &'a [[f64; 2]], energy: &'a [f64]) -> Snapshot<'a> {
            Snapshot {
                strain,
                time: strain,
                pos,
                bx: SimBox::new(10.0, 10.0),
                energy,
            }
        }
        d.observe(&ts, &snap(0.06, &pos, &high));
        d.observe(&ts, &snap(0.1, &pos, &low));
        assert_eq!(d.events().len(), 1);
        assert!((d.events()[0].delta_e - 2.0).abs() < 1e-12);
    }

    /// The intensive rate: T1s scattered at random over a large foam give the same events
    /// per bubble whether the foam is analysed whole or as four quarters (each quarter's
    /// own T1s and bubbles), up to the events that straddle the quarter lines.
    #[test]
    fn the_rate_per_bubble_of_a_foam_and_of_its_quarters_agree() {
        let side = 80usize;
        let pos: Vec<[f64; 2]> = (0..side * side)
            .map(|i| [(i % side) as f64, (i / side) as f64])
            .collect();
        let lx = side as f64;
        let mut rng = crate::measure::stats::tests::Lcg(7);
        let mut t1s = Vec::new();
        for k in 0..4000 {
            let (x, y) = (rng.next_f64() * (lx - 2.0), rng.next_f64() * (lx - 2.0));
            let b = |dx: usize, dy: usize| ((y as usize + dy) * side + x as usize + dx) as u32;
            let end = 0.05 + k as f64 * 5e-4;
            t1s.push(t1([b(0, 0), b(1, 1), b(1, 0), b(0, 1)], end - 0.01, end));
        }
        let count = |keep: &dyn Fn(&T1) -> bool| {
            let mine: Vec<T1> = t1s.iter().filter(|t| keep(t)).copied().collect();
            let energy = vec![0.0; pos.len()];
            let mut d = RearrangementDetector::new(3.0, 0.01, 0.0);
            for t in 0..=mine.len() {
                let strain = mine.get(t).map_or(10.0, |x| x.end_strain);
                let s = Snapshot {
                    strain,
                    time: strain,
                    pos: &pos,
                    bx: SimBox::new(lx, lx),
                    energy: &energy,
                };
                d.observe(&mine[..t.min(mine.len())], &s);
            }
            d.finish(&Snapshot {
                strain: 20.0,
                time: 20.0,
                pos: &pos,
                bx: SimBox::new(lx, lx),
                energy: &energy,
            })
            .len()
        };
        let whole = count(&|_| true) as f64 / pos.len() as f64;
        let mut quarters = 0.0;
        for q in 0..4 {
            let (lo, hi) = (q as f64 * lx / 4.0, (q + 1) as f64 * lx / 4.0);
            let inside = |t: &T1| {
                [t.i, t.j, t.k, t.l]
                    .iter()
                    .all(|&b| (lo..hi).contains(&pos[b as usize][0]))
            };
            quarters += count(&inside) as f64 / (pos.len() as f64 / 4.0) / 4.0;
        }
        assert!(
            (quarters / whole - 1.0).abs() < 0.1,
            "whole {whole:.4} vs quarters {quarters:.4} events per bubble"
        );
    }
}
