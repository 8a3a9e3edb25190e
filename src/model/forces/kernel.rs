//! The force pass, written for speed (see the parent module for what it computes).
//!
//! The pass runs over the rows of the neighbour list in blocks of at most [`BLOCK`] pairs:
//!
//! 1. the pair pass: every candidate pair of the block, without branches (hand-written
//!    AVX2 or AVX-512 where the CPU has it, plain code otherwise), into a per-pair record
//!    `(F_x, F_y, w, 0)` of the block, in the L1 cache;
//! 2. the sums, in one loop over the block's pairs without branches: bubble i's sums over
//!    its row (a running sum restarted at each row, stored at the row after every pair, so
//!    the last store is the row's sum) and the partners' shares (a scatter into the lower
//!    sums of bubble j, kept negated so that one vector add serves `F` and `N`);
//! 3. each bubble of the block: `F_i = (row sum) - (lower sum)`, the plates, and the finish
//!    (the mean-field velocity), while all of it is in cache.
//!
//! Every bubble's sums are formed in the same order as the plain definition: the lower
//! partners' shares in increasing order of the partner, then the row's sum added, then the
//! plate. A pair that does not overlap adds exact zeros, which change no sum (a sum that
//! starts at +0 can never be -0), so which pairs are candidates never shows in the bits.
//! The SIMD and plain pair passes perform the same IEEE operations in the same order (no
//! fused multiply-add, no approximate reciprocal), so every code path gives the same bits.
//!
//! Threads split the rows into contiguous chunks. A pair whose partner j lies in a later
//! chunk cannot be scattered by the chunk of its row: all such shares are computed first
//! (they come before any share from j's own chunk in j's order), then each chunk starts its
//! lower sums from the shares it receives, in chunk order, and runs the pass above with
//! outgoing shares sent to a dummy slot. Energies and the virial are summed per row and the
//! rows added in order; the wall energy is summed over the plate contacts in order; the
//! maxima do not depend on order. So the results do not depend on the number of threads.

use super::{Interactions, Ramp, WallContact, Want};
use crate::model::contacts::NeighbourList;
use crate::model::geometry::SimBox;
use crate::model::Kind;
use std::ops::Range;

/// Pairs per block: the per-pair records of a block stay in the L1 cache between the pair
/// pass and the sums.
const BLOCK: usize = 128;

/// 1.5 * 2^52: `(x + MAGIC) - MAGIC` rounds `x` to the nearest integer, ties to even.
const MAGIC: f64 = 6_755_399_441_055_744.0;

/// Four lanes: `(F_x, F_y, N, 0)` sums, or a pair's `(F_x, F_y, w, 0)`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(32))]
pub(super) struct Q(pub [f64; 4]);

/// The instruction set of the pair pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// Portable scalar code, on every CPU.
    Plain,
    /// x86-64 AVX2 vectors (four f64 lanes).
    Avx2,
    /// x86-64 AVX-512F vectors.
    Avx512,
}

impl Isa {
    /// The best this CPU has.
    pub fn best() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Isa::Avx2;
            }
        }
        Isa::Plain
    }

    /// Whether this CPU can run it.
    pub fn available(self) -> bool {
        match self {
            Isa::Plain => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

/// What stays the same through a pass.
pub(super) struct Ctx<'a> {
    pub pos: &'a [[f64; 2]],
    pub radii: &'a [f64],
    pub kinds: &'a [Kind],
    pub list: &'a NeighbourList,
    pub img: Images,
    pub ly: f64,
    /// Whether the plates' walls act (not under Lees–Edwards).
    pub walls: bool,
    pub ramp: Ramp,
    pub want: Want,
    /// Positions to measure displacements from, the square of the largest displacement
    /// allowed, and the affine shear since then (the neighbour list's staleness test in
    /// the co-moving frame, [`NeighbourList::update_sheared`], made in the same pass).
    pub moved: Option<(&'a [[f64; 2]], f64, f64)>,
}

impl<'a> Ctx<'a> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        pos: &'a [[f64; 2]],
        radii: &'a [f64],
        kinds: &'a [Kind],
        bx: &SimBox,
        list: &'a NeighbourList,
        ramp: Ramp,
        want: Want,
    ) -> Self {
        let n = pos.len();
        assert!(
            list.rows() == n && radii.len() == n && kinds.len() == n,
            "neighbour list of {} rows for {n} bubbles",
            list.rows()
        );
        Ctx {
            pos,
            radii,
            kinds,
            list,
            img: Images::of(bx),
            ly: bx.ly,
            walls: bx.has_plates(),
            ramp,
            want,
            moved: None,
        }
    }
}

/// Where a finished bubble goes: `put(i, F_i, N_i)`, in increasing `i` within a chunk.
pub(super) trait Sink {
    /// Returns 0 if what it made of the bubble is finite, NaN otherwise.
    fn put(&mut self, i: usize, f: [f64; 2], n: f64) -> f64;
}

/// A closure as a sink.
pub(super) struct FnSink<F>(pub F);

impl<F: FnMut(usize, [f64; 2], f64)> Sink for FnSink<F> {
    #[inline(always)]
    fn put(&mut self, i: usize, f: [f64; 2], n: f64) -> f64 {
        (self.0)(i, f, n);
        0.0
    }
}

/// A pointwise law writing `vel[i] = v(i, F_i, N_i)`.
pub(super) struct VelSink<'a, V> {
    pub v: &'a V,
    pub vel: *mut [f64; 2],
}

impl<V: Fn(usize, [f64; 2], f64) -> [f64; 2]> Sink for VelSink<'_, V> {
    #[inline(always)]
    fn put(&mut self, i: usize, f: [f64; 2], n: f64) -> f64 {
        let v = (self.v)(i, f, n);
        // SAFETY: `i` is a bubble of this sink's chunk, `vel` has room for all bubbles and
        // no other chunk writes `i`.
        unsafe { *self.vel.add(i) = v }
        // x - x is 0 for finite x, NaN for infinite or NaN
        #[allow(clippy::eq_op)]
        let check = (v[0] - v[0]) + (v[1] - v[1]);
        check
    }
}

/// Shares for bubbles of later chunks: `(j, (F_x, F_y, w, 0))` in pair order.
pub(super) type Sent = Vec<(u32, Q)>;

/// A chunk's scratch space and the results it gathers, sized once and reused.
#[derive(Debug, Clone, Default)]
pub(super) struct Chunk {
    /// `(F_x, F_y, w, 0)` of each pair of the block.
    g: Vec<Q>,
    /// Energy terms of each pair of the block: `k delta^2 / 2`, `x F_y`, `delta k`.
    e: Vec<f64>,
    vir: Vec<f64>,
    ratio: Vec<f64>,
    pub walls: Vec<WallContact>,
    /// The wall energy of each plate contact.
    pub wall_e: Vec<f64>,
    pub overlaps: Vec<(u32, u32)>,
    pub max_ratio: f64,
    pub max_f2: f64,
    /// Whether the chunk's sink saw only finite values.
    pub finite: bool,
    /// Whether a bubble moved farther than allowed ([`Ctx::moved`]).
    pub far: bool,
}

/// Where chunks write their per-bubble and per-pair results (disjoint indices).
#[derive(Clone, Copy)]
pub(super) struct Outs {
    pub force: *mut [f64; 2],
    pub drag: *mut f64,
    /// Negated lower sums, one slot per bubble and one dummy per chunk after them.
    pub nlow: *mut Q,
    pub row_sums: *mut [f64; 2],
    pub pair_weights: *mut f64,
}

// SAFETY: chunks write disjoint parts of the arrays behind the pointers.
unsafe impl Send for Outs {}
unsafe impl Sync for Outs {}

impl Outs {
    /// The output arrays of `out`, sized for `n` bubbles and `chunks` chunks; the lower
    /// sums not cleared.
    pub fn prepare(
        out: &mut Interactions,
        want: Want,
        n: usize,
        pairs: usize,
        chunks: usize,
    ) -> Outs {
        // every entry is written by the pass: no clearing needed, only the length
        fn size<T: Copy + Default>(v: &mut Vec<T>, len: usize) {
            if v.len() != len {
                v.clear();
                v.resize(len, T::default());
            }
        }
        size(&mut out.force, n);
        size(&mut out.drag, n);
        // the lower sums are zero after every complete pass
        if !out.nlow_clean || out.nlow.len() != n + chunks {
            out.nlow.clear();
            out.nlow.resize(n + chunks, Q::default());
        }
        out.nlow_clean = false;
        if out.chunks.len() < chunks {
            out.chunks.resize(chunks, Chunk::default());
            out.sent.resize(chunks, Vec::new());
        }
        if want.energy {
            size(&mut out.row_sums, n);
        }
        if want.pair_weights {
            size(&mut out.pair_weights, pairs);
        }
        Outs {
            force: out.force.as_mut_ptr(),
            drag: out.drag.as_mut_ptr(),
            nlow: out.nlow.as_mut_ptr(),
            row_sums: out.row_sums.as_mut_ptr(),
            pair_weights: out.pair_weights.as_mut_ptr(),
        }
    }
}

/// The lattice of images the pair pass needs ([`SimBox::separation`] in its own
/// arithmetic): `lx`, and under Lees–Edwards the row height and its x offset.
#[derive(Debug, Clone, Copy)]
pub(super) struct Images {
    pub lx: f64,
    pub inv_lx: f64,
    pub ly: f64,
    pub inv_ly: f64,
    pub tilt: f64,
    /// Periodic in y (the pass is instantiated for each case).
    pub sheared: bool,
}

impl Images {
    fn of(bx: &SimBox) -> Images {
        Images {
            lx: bx.lx,
            inv_lx: 1.0 / bx.lx,
            ly: bx.ly,
            inv_ly: 1.0 / bx.ly,
            tilt: bx.tilt,
            sheared: bx.periodic_y(),
        }
    }
}

/// One pair: `(F_x, F_y, w)` on the first bubble, and the energy terms
/// `(k delta^2 / 2, x F_y, delta k)`. Zero for pairs not overlapping. `LE`: the Lees–Edwards
/// minimum image (the row of images first).
#[inline(always)]
fn pair<const LE: bool>(
    a: [f64; 2],
    b: [f64; 2],
    sum_r: f64,
    k: f64,
    img: &Images,
    ramp: Ramp,
) -> ([f64; 3], [f64; 3]) {
    let mut dx = a[0] - b[0];
    let mut dy = a[1] - b[1];
    if LE {
        let n = (dy * img.inv_ly + MAGIC) - MAGIC;
        dy -= img.ly * n;
        dx -= img.tilt * n;
    }
    dx -= img.lx * ((dx * img.inv_lx + MAGIC) - MAGIC);
    let d2 = dx * dx + dy * dy;
    let d = d2.sqrt();
    // k overlap / d = 1/d - k: one division per pair; coincident centres get no force
    let s = if d2 > 0.0 { 1.0 / d - k } else { 0.0 };
    let contact = d2 < sum_r * sum_r;
    let overlap = sum_r - d;
    let s = if contact { s } else { 0.0 };
    let w = if ramp.inv > 0.0 {
        (overlap * ramp.inv).min(1.0)
    } else {
        1.0
    };
    let (fx, fy) = (s * dx, s * dy);
    let w = if contact { w } else { 0.0 };
    let e = if contact {
        0.5 * k * overlap * overlap
    } else {
        0.0
    };
    let ratio = if contact { overlap * k } else { 0.0 };
    ([fx, fy, w], [e, dx * fy, ratio])
}

/// The pair pass of pairs `p0..p0 + len` in plain code (or the tail of a SIMD pass from
/// `from`).
#[inline(always)]
fn pair_pass_plain<const E: bool, const LE: bool>(
    cx: &Ctx,
    p0: usize,
    len: usize,
    from: usize,
    ch: &mut Chunk,
) {
    let l = cx.list;
    let (pi, pj) = (&l.first()[p0..p0 + len], &l.second()[p0..p0 + len]);
    let (sums, ks) = (&l.sum_r()[p0..p0 + len], &l.stiffness()[p0..p0 + len]);
    let g = &mut ch.g[..len];
    for q in from..len {
        // SAFETY: the list was built for `pos.len()` bubbles (asserted by `Ctx::new`).
        let (a, b) = unsafe {
            (
                *cx.pos.get_unchecked(pi[q] as usize),
                *cx.pos.get_unchecked(pj[q] as usize),
            )
        };
        let (f, en) = pair::<LE>(a, b, sums[q], ks[q], &cx.img, cx.ramp);
        // lane 3: whether the pair continues the row of the one before (a mask)
        let keep = f64::from_bits(((q > 0 && pi[q] == pi[q - 1]) as u64).wrapping_neg());
        g[q] = Q([f[0], f[1], f[2], keep]);
        if E {
            ch.e[q] = en[0];
            ch.vir[q] = en[1];
            ch.ratio[q] = en[2];
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::*;
    use std::arch::x86_64::*;

    /// The pair pass, four pairs at a time: the same operations as [`pair`].
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn pair_pass_avx2<const E: bool, const LE: bool>(
        cx: &Ctx,
        p0: usize,
        len: usize,
        ch: &mut Chunk,
    ) {
        let l = cx.list;
        let pos = cx.pos.as_ptr() as *const f64;
        let pi = l.first().as_ptr().add(p0);
        let pj = l.second().as_ptr().add(p0);
        let sr = l.sum_r().as_ptr().add(p0);
        let kk = l.stiffness().as_ptr().add(p0);
        let g = ch.g.as_mut_ptr() as *mut f64;
        let lx = _mm256_set1_pd(cx.img.lx);
        let inv_lx = _mm256_set1_pd(cx.img.inv_lx);
        let ly = _mm256_set1_pd(cx.img.ly);
        let inv_ly = _mm256_set1_pd(cx.img.inv_ly);
        let tilt = _mm256_set1_pd(cx.img.tilt);
        let magic = _mm256_set1_pd(MAGIC);
        let one = _mm256_set1_pd(1.0);
        let half = _mm256_set1_pd(0.5);
        let zero = _mm256_setzero_pd();
        let inv_ramp = _mm256_set1_pd(cx.ramp.inv);
        let ramp_on = cx.ramp.inv > 0.0;
        let ld = |idx: u32| _mm_loadu_pd(pos.add(2 * idx as usize));
        let mut q = 0;
        while q + 4 <= len {
            let a02 = _mm256_insertf128_pd::<1>(
                _mm256_castpd128_pd256(ld(*pi.add(q))),
                ld(*pi.add(q + 2)),
            );
            let a13 = _mm256_insertf128_pd::<1>(
                _mm256_castpd128_pd256(ld(*pi.add(q + 1))),
                ld(*pi.add(q + 3)),
            );
            let b02 = _mm256_insertf128_pd::<1>(
                _mm256_castpd128_pd256(ld(*pj.add(q))),
                ld(*pj.add(q + 2)),
            );
            let b13 = _mm256_insertf128_pd::<1>(
                _mm256_castpd128_pd256(ld(*pj.add(q + 1))),
                ld(*pj.add(q + 3)),
            );
            let dx = _mm256_sub_pd(_mm256_unpacklo_pd(a02, a13), _mm256_unpacklo_pd(b02, b13));
            let dy = _mm256_sub_pd(_mm256_unpackhi_pd(a02, a13), _mm256_unpackhi_pd(b02, b13));
            let (dx, dy) = if LE {
                let n = _mm256_sub_pd(_mm256_add_pd(_mm256_mul_pd(dy, inv_ly), magic), magic);
                (
                    _mm256_sub_pd(dx, _mm256_mul_pd(tilt, n)),
                    _mm256_sub_pd(dy, _mm256_mul_pd(ly, n)),
                )
            } else {
                (dx, dy)
            };
            let t = _mm256_sub_pd(_mm256_add_pd(_mm256_mul_pd(dx, inv_lx), magic), magic);
            let dx = _mm256_sub_pd(dx, _mm256_mul_pd(lx, t));
            let d2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
            let d = _mm256_sqrt_pd(d2);
            let sum = _mm256_loadu_pd(sr.add(q));
            let k = _mm256_loadu_pd(kk.add(q));
            let s = _mm256_sub_pd(_mm256_div_pd(one, d), k);
            let apart = _mm256_cmp_pd::<_CMP_GT_OQ>(d2, zero);
            let contact = _mm256_cmp_pd::<_CMP_LT_OQ>(d2, _mm256_mul_pd(sum, sum));
            let s = _mm256_and_pd(_mm256_and_pd(s, apart), contact);
            let overlap = _mm256_sub_pd(sum, d);
            let w = if ramp_on {
                _mm256_min_pd(_mm256_mul_pd(overlap, inv_ramp), one)
            } else {
                one
            };
            let w = _mm256_and_pd(w, contact);
            let fx = _mm256_mul_pd(s, dx);
            let fy = _mm256_mul_pd(s, dy);
            // to records (F_x, F_y, w, 0), one per pair
            let t0 = _mm256_unpacklo_pd(fx, fy); // fx0 fy0 fx2 fy2
            let t1 = _mm256_unpackhi_pd(fx, fy); // fx1 fy1 fx3 fy3
                                                 // lane 3: whether the pair continues the row of the one before (a mask)
            let cur = _mm_loadu_si128(pi.add(q) as *const __m128i);
            let before = if q == 0 {
                _mm_set_epi32(
                    *pi.add(2) as i32,
                    *pi.add(1) as i32,
                    *pi as i32,
                    !*pi as i32,
                )
            } else {
                _mm_loadu_si128(pi.add(q - 1) as *const __m128i)
            };
            let keep = _mm256_castsi256_pd(_mm256_cvtepi32_epi64(_mm_cmpeq_epi32(cur, before)));
            let t2 = _mm256_unpacklo_pd(w, keep); // w0 m0 w2 m2
            let t3 = _mm256_unpackhi_pd(w, keep); // w1 m1 w3 m3
            let o = g.add(4 * q);
            _mm256_store_pd(o, _mm256_permute2f128_pd::<0x20>(t0, t2));
            _mm256_store_pd(o.add(4), _mm256_permute2f128_pd::<0x20>(t1, t3));
            _mm256_store_pd(o.add(8), _mm256_permute2f128_pd::<0x31>(t0, t2));
            _mm256_store_pd(o.add(12), _mm256_permute2f128_pd::<0x31>(t1, t3));
            if E {
                let e = _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(half, k), overlap), overlap);
                _mm256_storeu_pd(ch.e.as_mut_ptr().add(q), _mm256_and_pd(e, contact));
                _mm256_storeu_pd(ch.vir.as_mut_ptr().add(q), _mm256_mul_pd(dx, fy));
                let r = _mm256_and_pd(_mm256_mul_pd(overlap, k), contact);
                _mm256_storeu_pd(ch.ratio.as_mut_ptr().add(q), r);
            }
            q += 4;
        }
        pair_pass_plain::<E, LE>(cx, p0, len, q, ch);
    }

    /// [`sums_plain`]: first the shares (in pair order), then the running sums, in two
    /// halves of the block split at a row start, interleaved so that the two chains of
    /// additions overlap.
    #[target_feature(enable = "avx2")]
    unsafe fn sums_avx2(
        pj: *const u32,
        g: *mut Q,
        len: usize,
        nlow: *mut Q,
        owned: usize,
        dummy: usize,
    ) {
        let gp = g as *mut f64;
        for q in 0..len {
            let j = *pj.add(q);
            let gq = _mm256_load_pd(gp.add(4 * q));
            let j = if (j as usize) < owned {
                j as usize
            } else {
                dummy
            };
            let p = nlow.add(j) as *mut f64;
            _mm256_store_pd(p, _mm256_add_pd(_mm256_load_pd(p), gq));
        }
        let mut m = len / 2;
        while m < len && (*g.add(m)).0[3].to_bits() != 0 {
            m += 1;
        }
        let step = |acc: __m256d, q: usize| {
            let gq = _mm256_load_pd(gp.add(4 * q));
            let keep = _mm256_permute4x64_pd::<0xff>(gq);
            let acc = _mm256_add_pd(_mm256_and_pd(acc, keep), gq);
            _mm256_store_pd(gp.add(4 * q), acc);
            acc
        };
        let (mut a, mut b) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let both = m.min(len - m);
        for t in 0..both {
            a = step(a, t);
            b = step(b, m + t);
        }
        for t in both..m {
            a = step(a, t);
        }
        for t in m + both..len {
            b = step(b, t);
        }
    }

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn chunk_avx2<const E: bool, S: Sink>(
        cx: &Ctx,
        rows: Range<usize>,
        owned: usize,
        dummy: usize,
        outs: Outs,
        ch: &mut Chunk,
        sink: &mut S,
    ) {
        chunk::<E, S>(
            cx,
            rows,
            owned,
            dummy,
            outs,
            ch,
            sink,
            |cx: &Ctx, p0, len, ch: &mut Chunk| {
                // SAFETY: this function runs only where the CPU has AVX2
                unsafe {
                    if cx.img.sheared {
                        pair_pass_avx2::<E, true>(cx, p0, len, ch)
                    } else {
                        pair_pass_avx2::<E, false>(cx, p0, len, ch)
                    }
                }
            },
            |pj, g, len, nlow, owned, dummy| {
                // SAFETY: as above, and the caller's
                unsafe { sums_avx2(pj, g, len, nlow, owned, dummy) }
            },
        )
    }

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn sent_avx2(cx: &Ctx, pairs: &[u32], out: &mut Sent) {
        sent(cx, pairs, out)
    }
}

/// A chunk of rows: `rows` of bubbles, whose partners from `owned` on belong to later
/// chunks (their shares go to `dummy`). The lower sums of the chunk's bubbles must hold
/// the shares of earlier chunks.
///
/// # Safety
/// `outs` must point to arrays sized for the list of `cx`, `dummy` a slot of `nlow` of
/// this chunk alone, and no other chunk may write this chunk's bubbles.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn chunk<const E: bool, S: Sink>(
    cx: &Ctx,
    rows: Range<usize>,
    owned: usize,
    dummy: usize,
    outs: Outs,
    ch: &mut Chunk,
    sink: &mut S,
    pair_pass: impl Fn(&Ctx, usize, usize, &mut Chunk),
    sums: impl Fn(*const u32, *mut Q, usize, *mut Q, usize, usize),
) {
    let list = cx.list;
    let starts = list.row_starts();
    let pj = list.second();
    let want = cx.want;
    // 0 while every velocity is finite (NaN otherwise)
    let mut check = 0.0;
    let mut far = false;
    let (reference, max_d2, shift) = match cx.moved {
        Some((r, m, s)) => (r.as_ptr(), m, s),
        None => (std::ptr::null(), 0.0, 0.0),
    };
    let mut r0 = rows.start;
    while r0 < rows.end {
        // rows whose pairs fill at most one block (a row longer than a block alone)
        let base = starts[r0];
        let mut r1 = r0 + 1;
        while r1 < rows.end && *starts.get_unchecked(r1 + 1) - base <= BLOCK as u32 {
            r1 += 1;
        }
        let (p0, p1) = (base as usize, starts[r1] as usize);
        let len = p1 - p0;
        if ch.g.len() < len + 1 {
            ch.g.resize(len + 1, Q::default());
        }
        if E && ch.e.len() < len {
            ch.e.resize(len, 0.0);
            ch.vir.resize(len, 0.0);
            ch.ratio.resize(len, 0.0);
        }
        pair_pass(cx, p0, len, ch);
        if want.pair_weights {
            for q in 0..len {
                *outs.pair_weights.add(p0 + q) = ch.g[q].0[2];
            }
        }
        if E {
            for i in r0..r1 {
                let r = starts[i] as usize - p0..starts[i + 1] as usize - p0;
                let (mut e_row, mut v_row) = (0.0, 0.0);
                for q in r.clone() {
                    e_row += ch.e[q];
                    v_row += ch.vir[q];
                    ch.max_ratio = ch.max_ratio.max(ch.ratio[q]);
                }
                *outs.row_sums.add(i) = [e_row, v_row];
                if want.overlaps {
                    for q in r {
                        if ch.g[q].0[2] > 0.0 {
                            ch.overlaps.push((i as u32, pj[p0 + q]));
                        }
                    }
                }
            }
        }
        let g = ch.g.as_mut_ptr();
        sums(pj.as_ptr().add(p0), g, len, outs.nlow, owned, dummy);
        // rows without pairs read this zero
        *g.add(len) = Q::default();
        for i in r0..r1 {
            let (s0, s1) = (*starts.get_unchecked(i), *starts.get_unchecked(i + 1));
            let last = if s1 > s0 { s1 as usize - 1 - p0 } else { len };
            let u = (*g.add(last)).0;
            let low = outs.nlow.add(i);
            let l = (*low).0;
            // the lower sums are zero again for the next pass
            *low = Q::default();
            let (fx, mut fy, mut n) = (u[0] - l[0], u[1] - l[1], u[2] + l[2]);
            if !reference.is_null() {
                let (p, r) = (cx.pos.get_unchecked(i), *reference.add(i));
                let (dx, dy) = (p[0] - r[0] - shift * r[1], p[1] - r[1]);
                far |= dx * dx + dy * dy > max_d2;
            }
            if *cx.kinds.get_unchecked(i) == Kind::Interior {
                let (y, r) = (cx.pos.get_unchecked(i)[1], *cx.radii.get_unchecked(i));
                let plate = if !cx.walls {
                    None
                } else if y < r {
                    Some((r - y, false))
                } else if y > cx.ly - r {
                    Some((y - (cx.ly - r), true))
                } else {
                    None
                };
                if let Some((depth, top)) = plate {
                    let f = depth / r;
                    fy += if top { -f } else { f };
                    let w = cx.ramp.weight(depth);
                    n += w;
                    ch.walls.push(WallContact {
                        i: i as u32,
                        top,
                        weight: w,
                    });
                    if E {
                        ch.wall_e.push(0.5 * depth * depth / r);
                    }
                }
                // in every pass: the packing tests convergence without the energy
                ch.max_f2 = ch.max_f2.max(fx * fx + fy * fy);
            }
            *outs.force.add(i) = [fx, fy];
            *outs.drag.add(i) = n;
            check += sink.put(i, [fx, fy], n);
        }
        r0 = r1;
    }
    *outs.nlow.add(dummy) = Q::default();
    ch.finite = check == 0.0;
    ch.far = far;
}

/// The sums of a block's pairs `g` (second bubbles `pj`), in place: each record becomes
/// the running sum of its row up to it (restarted where lane 3, the pair pass's mask, says
/// a row starts), so a row's last record is its sum; and each pair is added to the negated
/// lower sum of its second bubble, or of `dummy` if that is `owned` or later.
///
/// # Safety
/// The pointers must cover the block, `nlow` every bubble and `dummy`.
#[inline(always)]
unsafe fn sums_plain(
    pj: *const u32,
    g: *mut Q,
    len: usize,
    nlow: *mut Q,
    owned: usize,
    dummy: usize,
) {
    let mut acc = [0.0f64; 4];
    for q in 0..len {
        let j = *pj.add(q);
        let gq = (*g.add(q)).0;
        let keep = gq[3].to_bits();
        for c in 0..4 {
            acc[c] = f64::from_bits(acc[c].to_bits() & keep) + gq[c];
        }
        (*g.add(q)).0 = acc;
        let j = if (j as usize) < owned {
            j as usize
        } else {
            dummy
        };
        let low = &mut (*nlow.add(j)).0;
        for c in 0..4 {
            low[c] += gq[c];
        }
    }
}

/// The pairs of `rows` whose partner is `owned` or later (a later chunk's bubble), in
/// order.
pub(super) fn outgoing(list: &NeighbourList, rows: Range<usize>, owned: usize, out: &mut Vec<u32>) {
    out.clear();
    if rows.is_empty() {
        return;
    }
    let (starts, pj) = (list.row_starts(), list.second());
    for i in rows {
        let r = starts[i] as usize..starts[i + 1] as usize;
        // partners are sorted: the outgoing ones end the row
        if !r.is_empty() && pj[r.end - 1] as usize >= owned {
            for p in r {
                if pj[p] as usize >= owned {
                    out.push(p as u32);
                }
            }
        }
    }
}

/// The shares of pairs `pairs` (see [`outgoing`]), in order.
#[inline(always)]
fn sent(cx: &Ctx, pairs: &[u32], out: &mut Sent) {
    let l = cx.list;
    let (pi, pj) = (l.first(), l.second());
    out.clear();
    for &p in pairs {
        let p = p as usize;
        let (i, j) = (pi[p] as usize, pj[p]);
        let (a, b) = (cx.pos[i], cx.pos[j as usize]);
        let (sum_r, k) = (l.sum_r()[p], l.stiffness()[p]);
        let (f, _) = if cx.img.sheared {
            pair::<true>(a, b, sum_r, k, &cx.img, cx.ramp)
        } else {
            pair::<false>(a, b, sum_r, k, &cx.img, cx.ramp)
        };
        out.push((j, Q([f[0], f[1], f[2], 0.0])));
    }
}

/// Runs chunk `c` (its rows `rows`, its bubbles' lower sums already started).
///
/// # Safety
/// As [`chunk`].
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn run_chunk<S: Sink>(
    isa: Isa,
    cx: &Ctx,
    rows: Range<usize>,
    owned: usize,
    dummy: usize,
    outs: Outs,
    ch: &mut Chunk,
    sink: &mut S,
) {
    if rows.is_empty() {
        return;
    }
    let energy = cx.want.energy;
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 | Isa::Avx512 => {
            if energy {
                x86::chunk_avx2::<true, S>(cx, rows, owned, dummy, outs, ch, sink)
            } else {
                x86::chunk_avx2::<false, S>(cx, rows, owned, dummy, outs, ch, sink)
            }
        }
        _ => {
            fn plain<const E: bool>(cx: &Ctx, p0: usize, len: usize, ch: &mut Chunk) {
                if cx.img.sheared {
                    pair_pass_plain::<E, true>(cx, p0, len, 0, ch)
                } else {
                    pair_pass_plain::<E, false>(cx, p0, len, 0, ch)
                }
            }
            let sums = |pj, g, len, nlow, owned, dummy| sums_plain(pj, g, len, nlow, owned, dummy);
            if energy {
                chunk::<true, S>(cx, rows, owned, dummy, outs, ch, sink, plain::<true>, sums)
            } else {
                chunk::<false, S>(cx, rows, owned, dummy, outs, ch, sink, plain::<false>, sums)
            }
        }
    }
}

/// The shares of pairs `pairs` to later chunks.
pub(super) fn run_sent(isa: Isa, cx: &Ctx, pairs: &[u32], out: &mut Sent) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: only chosen where the CPU has AVX2
        Isa::Avx2 | Isa::Avx512 => unsafe { x86::sent_avx2(cx, pairs, out) },
        _ => sent(cx, pairs, out),
    }
}

/// Resets a chunk's gathered results before a pass.
pub(super) fn reset(ch: &mut Chunk) {
    ch.walls.clear();
    ch.wall_e.clear();
    ch.overlaps.clear();
    ch.max_ratio = 0.0;
    ch.max_f2 = 0.0;
    ch.finite = true;
    ch.far = false;
}
