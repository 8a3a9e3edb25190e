//! After `new`, stepping (including rejections, spectral estimates, factorisations,
//! `refresh` and `restore`) never touches the heap.
#![allow(clippy::needless_range_loop)]

#[allow(dead_code)]
#[path = "integrators/common.rs"]
mod common;

use common::*;
use foam::dynamics::integrate::rkc::{self, Rkc};
use foam::dynamics::integrate::rosw::{self, Rosw};
use foam::dynamics::integrate::Tolerance;
use std::alloc::{GlobalAlloc, Layout, System as Heap};
use std::cell::Cell;

struct Counting;

thread_local! {
    // Const-initialised without a destructor, so reading it never allocates.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.with(|a| a.set(a.get() + 1));
        }
        Heap.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        Heap.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.with(|a| a.set(a.get() + 1));
        }
        Heap.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_in(f: impl FnOnce()) -> u64 {
    ALLOCATIONS.with(|a| a.set(0));
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn stepping_does_not_allocate() {
    // A stiffness jump mid-run brings rejections, re-estimates and refactorisations.
    let mut sys_r = Switching::new(log_spaced(1.0, 1e3, 10), 10.0, 0.3);
    let mut sys_w = sys_r.clone();
    let mut r = Rkc::new(6, rkc::Settings::default());
    let mut w = Rosw::new(rosw::ROS2, 6, rosw::Settings::default());
    let mut w3 = Rosw::new(rosw::ROS34PW2, 6, rosw::Settings::default());
    let mut sys_w3 = sys_r.clone();
    let (mut tw3, mut yw3) = (0.0, vec![[0.0; 2]; 6]);
    let state_w3 = w3.state();
    let mut cw3 = w3.counters();
    let (mut tr, mut yr, mut tw, mut yw) = (0.0, vec![[0.0; 2]; 6], 0.0, vec![[0.0; 2]; 6]);
    let state_r = r.state();
    let state_w = w.state();
    let (mut cr, mut cw) = (r.counters(), w.counters());
    let n = allocations_in(|| {
        r.refresh(&mut sys_r, 0.0, &yr).unwrap();
        w.refresh(&mut sys_w, 0.0, &yw).unwrap();
        // Every 7th step is clipped, as when landing on output times.
        for k in 0..300 {
            let cap = if k % 7 == 0 { 1e-3 } else { 1.0 };
            r.step(&mut sys_r, &mut tr, &mut yr, cap, Tolerance::absolute(1e-4))
                .unwrap();
        }
        // ROS2 needs many more steps here: W lacks ∂f/∂τ (see the crate's notes).
        for k in 0..100_000 {
            let cap = if k % 7 == 0 { 1e-3 } else { 1.0 };
            w.step(&mut sys_w, &mut tw, &mut yw, cap, Tolerance::absolute(1e-4))
                .unwrap();
            if tw > 0.5 {
                break;
            }
        }
        w3.refresh(&mut sys_w3, 0.0, &yw3).unwrap();
        for k in 0..100_000 {
            let cap = if k % 7 == 0 { 1e-3 } else { 1.0 };
            w3.step(
                &mut sys_w3,
                &mut tw3,
                &mut yw3,
                cap,
                Tolerance::absolute(1e-4),
            )
            .unwrap();
            if tw3 > 0.5 {
                break;
            }
        }
        (cr, cw, cw3) = (r.counters(), w.counters(), w3.counters());
        r.restore(&state_r);
        w.restore(&state_w);
        w3.restore(&state_w3);
    });
    assert_eq!(n, 0, "{n} allocations while stepping");
    println!("RKC to t = {tr:.3}: {cr:?}\nROS2 to t = {tw:.3}: {cw:?}\nROS34PW2 to t = {tw3:.3}: {cw3:?}");
    assert!(
        tr > 0.3 && tw > 0.3 && tw3 > 0.3,
        "the run should cross the jump"
    );
    assert!(cw3.rejected > 0 && cw3.factorizations > 2);
    assert!(cr.rejected > 0 && cr.spectral_estimates > 2);
    assert!(cw.rejected > 0 && cw.factorizations > 2);
    assert_eq!(r.counters(), state_r.counters);
}
