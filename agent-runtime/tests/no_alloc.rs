//! Zero allocations per tick after warm-up (copper-rs style counting
//! allocator). Covers path following, waiting and explore coverage; A* runs
//! only when a goal is set and is outside the measured window.
#![allow(clippy::unwrap_used)] // test helpers: a panic is the failure report
#![allow(unsafe_code)]

use agent_runtime::testkit::{FakeHal, FakeObject, two_room_brief};
use agent_runtime::{Agent, AgentConfig};
use shared_types::catalog::{RoomKind, class_id};
use shared_types::{Action, ActionCommand, ActionStatus, Header, ObjectId, RobotId, RoomId};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn cmd(seq: u32, action: Action) -> ActionCommand {
    ActionCommand::new(Header::new(u32::MAX, 1, 0), 0, seq, 1, &action)
}

/// Ticks `n` times and returns the allocations counted meanwhile.
fn measure(agent: &mut Agent, hal: &mut FakeHal, tick: &mut u64, n: u64) -> u64 {
    ALLOCS.store(0, Ordering::Relaxed);
    COUNTING.store(true, Ordering::Relaxed);
    for _ in 0..n {
        *tick += 1;
        let frame = hal.frame(*tick);
        let (motor, report) = agent.on_frame(&frame, None);
        hal.apply(&motor);
        std::hint::black_box(&report);
    }
    COUNTING.store(false, Ordering::Relaxed);
    ALLOCS.load(Ordering::Relaxed)
}

#[test]
fn steady_state_ticks_do_not_allocate() {
    let brief = two_room_brief();
    let mut agent = Agent::new(RobotId(0), &brief, AgentConfig::default()).unwrap();
    let mut hal = FakeHal::new(&brief, 0, 1.0, 1.0);
    hal.objects.push(FakeObject::new(10, "apple", 8.0, 1.0));
    let mut tick = 0;

    // Following a path across the door (A* ran at the goal set, before).
    let apple = class_id("apple").unwrap();
    tick += 1;
    let f = hal.frame(tick);
    let (m, _) = agent.on_frame(
        &f,
        Some(
            &cmd(
                1,
                Action::Grab {
                    object: ObjectId(10),
                    class: apple,
                },
            )
            .with_hint(1, 8.0, 1.0),
        ),
    );
    hal.apply(&m);
    let replans = agent.executor().replans();
    let n = measure(&mut agent, &mut hal, &mut tick, 40);
    assert_eq!(agent.executor().status(), ActionStatus::Running);
    assert_eq!(
        agent.executor().replans(),
        replans,
        "no replan inside the window"
    );
    assert_eq!(n, 0, "path following allocated {n} times in 40 ticks");

    // Idle / succeeded: holding still and heartbeats.
    for _ in 0..200 {
        if agent.executor().status() != ActionStatus::Running {
            break;
        }
        tick += 1;
        let f = hal.frame(tick);
        let (m, _) = agent.on_frame(&f, None);
        hal.apply(&m);
    }
    assert_eq!(agent.executor().status(), ActionStatus::Succeeded);
    assert_eq!(
        measure(&mut agent, &mut hal, &mut tick, 50),
        0,
        "idle ticks allocated"
    );

    // Wait action (skill-free dwell).
    tick += 1;
    let f = hal.frame(tick);
    agent.on_frame(&f, Some(&cmd(2, Action::Wait)));
    assert_eq!(
        measure(&mut agent, &mut hal, &mut tick, 10),
        0,
        "wait allocated"
    );

    // Explore: coverage updates while walking to the first viewpoint.
    tick += 1;
    let f = hal.frame(tick);
    agent.on_frame(
        &f,
        Some(&cmd(
            3,
            Action::Explore {
                room: RoomId(0),
                kind: RoomKind::Kitchen,
            },
        )),
    );
    let replans = agent.executor().replans();
    let n = measure(&mut agent, &mut hal, &mut tick, 5);
    if agent.executor().replans() == replans {
        assert_eq!(n, 0, "explore allocated");
    }
}
