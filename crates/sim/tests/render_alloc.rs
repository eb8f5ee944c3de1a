//! A closed-loop frame render does not allocate per frame: the supersampled frame, the
//! per-row tables and the sprite list are kept from frame to frame (the render thread's
//! scratch), and [`ClosedLoop::render_into`] fills the caller's frame. A buffer grows (by
//! doubling) only when a frame needs more room than every frame before it on the thread,
//! e.g. more trees in range; the renderer before this allocated over 100 times a frame.
//!
//! Counted by a global allocator wrapper, per thread (the test harness's own threads
//! allocate meanwhile), over the study's drive (left-hand, 26 fps, default camera) and one
//! under every condition at once.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use steerlab_data::PreprocessConfig;
use steerlab_sim::{ClosedLoop, Conditions, Domain, DriveOptions, Pilot, PreparedFrame, SimConfig};

/// The system allocator, counting this thread's allocations.
struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

// A global allocator is an unsafe trait; this one only counts and forwards.
// SAFETY: every call is forwarded to the system allocator unchanged.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|n| n.set(n.get() + 1));
        // SAFETY: the caller's contract is passed on.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract is passed on.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.with(|n| n.set(n.get() + 1));
        // SAFETY: the caller's contract is passed on.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocs() -> u64 {
    ALLOCS.with(Cell::get)
}

/// Allocations during the renders of frames 2, 4, … of a 0.25 km drive of `cfg` (the first
/// frame grows the buffers), and the number of renders.
fn allocations_per_render(cfg: &SimConfig) -> (u64, usize) {
    let opts = DriveOptions {
        km: 0.25,
        ..DriveOptions::default()
    };
    let mut cl = ClosedLoop::new(cfg, &PreprocessConfig::default(), &opts, Pilot::Driver).unwrap();
    let mut frame = PreparedFrame {
        rgb: Vec::new(),
        yuv: Vec::new(),
        width: 0,
        height: 0,
    };
    cl.next_frame().unwrap();
    assert!(cl.render_into(&mut frame));
    let (mut during, mut renders) = (0, 0);
    while cl.next_frame().is_some() {
        if cl.next_frame().is_none() {
            break;
        }
        let before = allocs();
        assert!(cl.render_into(&mut frame));
        during += allocs() - before;
        renders += 1;
    }
    (during, renders)
}

#[test]
fn closed_loop_frame_renders_do_not_allocate_per_frame() {
    let study = SimConfig {
        domain: Domain::LeftHand,
        seed: 1001,
        fps: 26.0,
        ..SimConfig::default()
    };
    let all = SimConfig {
        domain: Domain::RightHand,
        conditions: Conditions::preset("all").unwrap(),
        ..study.clone()
    };
    for cfg in [study, all] {
        let (n, renders) = allocations_per_render(&cfg);
        assert!(renders > 100, "{renders} renders");
        // A few growths of a buffer, not one allocation a frame.
        assert!(
            n <= 4,
            "{n} allocations in {renders} renders ({})",
            cfg.domain
        );
    }
}
