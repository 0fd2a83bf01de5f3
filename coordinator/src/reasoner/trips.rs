//! The trip model: does fetching a carry-container pay for the targets a
//! robot knows of? It walks both plans the rules would follow (nearest
//! target first, to the goal location when the load is full or nothing is
//! left) and compares their travel, so the answer comes from path costs and
//! the physical capacities, not from a radius fitted to some houses.
//!
//! * without a container a trip carries [`HANDS`] targets;
//! * with one it carries [`CONTAINER_CAPACITY`] in the container plus one in
//!   the free hand, after a detour to the container (once: [transport]
//!   unloads it at the goal, where the next trip starts and picks it up);
//! * every extra action (grabbing the container, each [putin]) costs one
//!   frame, written as the metres the robot would walk meanwhile.

use shared_types::physical::{CONTAINER_CAPACITY, FRAME_DT_S, ROBOT_SPEED_MPS};

/// Objects a robot holds without a container: one per hand.
pub const HANDS: usize = 2;

/// An extra skill (a grab, a [putin]) takes one frame: the walking it displaces.
pub const ACTION_COST_M: f32 = FRAME_DT_S * ROBOT_SPEED_MPS;

/// A point of the floor plan, metres.
pub type Point = (f32, f32);

/// Both plans' expected travel for one decision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TripEstimate {
    /// Metres (plus action costs) carrying in the hands only.
    pub without_m: f32,
    /// Metres (plus action costs) fetching the container first.
    pub with_m: f32,
    /// Deliveries without the container.
    pub trips_without: usize,
    /// Deliveries with it.
    pub trips_with: usize,
}

impl TripEstimate {
    /// The container saves travel.
    pub fn pays(&self) -> bool {
        self.with_m < self.without_m
    }
}

/// Travel of the greedy plan from `start` collecting `targets` nearest first,
/// `load` per trip, each trip ending at `goal`; returns metres and trips.
fn collect(
    dist: &impl Fn(Point, Point) -> f32,
    start: Point,
    targets: &[Point],
    goal: Point,
    load: usize,
) -> (f32, usize) {
    let mut left: Vec<Point> = targets.to_vec();
    let (mut pos, mut total, mut trips) = (start, 0.0f32, 0usize);
    while !left.is_empty() {
        for _ in 0..load.max(1) {
            let Some((i, d)) = left
                .iter()
                .map(|t| dist(pos, *t))
                .enumerate()
                .min_by(|a, b| a.1.total_cmp(&b.1))
            else {
                break;
            };
            total += d;
            pos = left.swap_remove(i);
        }
        total += dist(pos, goal);
        pos = goal;
        trips += 1;
    }
    (total, trips)
}

/// Both plans for a robot at `start` that knows `targets` (all bound for
/// `goal`) and could fetch the container at `container` first.
pub fn estimate(
    dist: impl Fn(Point, Point) -> f32,
    start: Point,
    container: Point,
    targets: &[Point],
    goal: Point,
) -> TripEstimate {
    let (without_m, trips_without) = collect(&dist, start, targets, goal, HANDS);
    let (walk, trips_with) = collect(
        &dist,
        container,
        targets,
        goal,
        CONTAINER_CAPACITY + HANDS - 1,
    );
    // One grab for the container per trip, one [putin] per target except the
    // one each trip keeps in the free hand.
    let extra = trips_with + targets.len().saturating_sub(trips_with);
    TripEstimate {
        without_m,
        with_m: dist(start, container) + walk + extra as f32 * ACTION_COST_M,
        trips_without,
        trips_with,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn euclid(a: Point, b: Point) -> f32 {
        (a.0 - b.0).hypot(a.1 - b.1)
    }

    #[test]
    fn a_container_on_the_way_pays_for_four_far_targets() {
        // Goal at the origin, four targets clustered 10 m away, the
        // container 1 m off the robot's start at the goal. Hands: two round
        // trips of ~20 m; container: one trip of ~22 m.
        let t = [(10.0, 0.0), (10.0, 1.0), (11.0, 0.0), (11.0, 1.0)];
        let e = estimate(euclid, (0.0, 0.0), (0.0, 1.0), &t, (0.0, 0.0));
        assert_eq!((e.trips_without, e.trips_with), (2, 1));
        assert!(e.pays(), "{e:?}");
        assert!(e.without_m > 40.0 && e.with_m < 26.0, "{e:?}");
    }

    #[test]
    fn a_far_container_does_not_pay_for_targets_near_the_goal() {
        // Three targets 1 m from the goal, the container 15 m the other way:
        // the detour costs far more than the second short trip saves.
        let t = [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0)];
        let e = estimate(euclid, (0.0, 0.0), (-15.0, 0.0), &t, (0.0, 0.0));
        assert_eq!((e.trips_without, e.trips_with), (2, 1));
        assert!(!e.pays(), "{e:?}");
    }

    #[test]
    fn two_targets_never_need_a_container() {
        let t = [(5.0, 0.0), (6.0, 0.0)];
        let e = estimate(euclid, (0.0, 0.0), (0.0, 0.0), &t, (0.0, 0.0));
        assert!(!e.pays(), "same walk plus the extra actions: {e:?}");
    }
}
