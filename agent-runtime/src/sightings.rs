//! What this robot has seen: a fixed-size table by object id, and a queue
//! of entries not yet reported. Each report carries at most `MAX_SEEN`; the
//! rest go out next time. Presized at start, so updates never allocate.

use iceoryx2_bb_container::vector::{StaticVec, Vector};
use shared_types::{MAX_OBJECTS, MAX_SEEN, SeenObject};

/// Movement below this is not reported as a change.
const MOVED_M: f32 = 0.05;

/// Last sighting of every object, plus the backlog of unreported changes.
#[derive(Debug, Clone)]
pub struct Sightings {
    table: Box<[SeenObject]>,
    /// The tick of each entry's last sighting (0 = never).
    seen_tick: Box<[u64]>,
    pending: heapless::Deque<u16, MAX_OBJECTS>,
    queued: Box<[bool]>,
}

impl Default for Sightings {
    fn default() -> Self {
        Sightings::new()
    }
}

impl Sightings {
    /// An empty table for `MAX_OBJECTS` ids.
    pub fn new() -> Sightings {
        Sightings {
            table: vec![SeenObject::default(); MAX_OBJECTS].into_boxed_slice(),
            seen_tick: vec![0; MAX_OBJECTS].into_boxed_slice(),
            pending: heapless::Deque::new(),
            queued: vec![false; MAX_OBJECTS].into_boxed_slice(),
        }
    }

    /// Takes in one frame's visible objects (already validated); returns
    /// whether anything new or changed was queued for reporting.
    pub fn ingest(&mut self, visible: &[SeenObject], tick: u64) -> bool {
        let mut changed = false;
        for s in visible {
            let i = s.id as usize;
            let Some(old) = self.table.get_mut(i) else {
                continue;
            };
            let differs = old.id != s.id
                || old.class != s.class
                || old.room != s.room
                || old.flags != s.flags
                || old.inside != s.inside
                || old.on != s.on
                || (old.x - s.x).hypot(old.y - s.y) > MOVED_M
                || (old.z - s.z).abs() > MOVED_M;
            self.seen_tick[i] = tick.max(1);
            if differs {
                *old = *s;
                if !self.queued[i] && self.pending.push_back(s.id).is_ok() {
                    self.queued[i] = true;
                }
                changed = true;
            }
        }
        changed
    }

    /// The last sighting of an object, if any.
    pub fn get(&self, id: u16) -> Option<&SeenObject> {
        self.table.get(id as usize).filter(|s| s.id == id)
    }

    /// Tick at which an object was last seen (0 = never).
    pub fn last_seen(&self, id: u16) -> u64 {
        self.seen_tick.get(id as usize).copied().unwrap_or(0)
    }

    /// Unreported changes waiting.
    pub fn backlog(&self) -> usize {
        self.pending.len()
    }

    /// Queues every object ever seen for reporting again (a full state for a
    /// coordinator that missed the deltas); returns how many are queued.
    /// No allocation: the queue holds every id at most once.
    pub fn requeue_all(&mut self) -> usize {
        for i in 0..self.table.len() {
            let known = self.seen_tick[i] > 0 && self.table[i].id as usize == i;
            if known && !self.queued[i] && self.pending.push_back(i as u16).is_ok() {
                self.queued[i] = true;
            }
        }
        self.pending.len()
    }

    /// Moves up to `MAX_SEEN` queued sightings into a report's vector.
    pub fn drain_into(&mut self, out: &mut StaticVec<SeenObject, MAX_SEEN>) {
        out.clear();
        while out.len() < MAX_SEEN {
            let Some(id) = self.pending.pop_front() else {
                break;
            };
            self.queued[id as usize] = false;
            if let Some(s) = self.get(id) {
                let _ = out.push(*s);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seen(id: u16, x: f32) -> SeenObject {
        SeenObject {
            id,
            class: 3,
            room: 0,
            x,
            ..SeenObject::default()
        }
    }

    #[test]
    fn only_changes_are_queued_and_capped() {
        let mut s = Sightings::new();
        let many: Vec<_> = (0..60).map(|i| seen(i, 1.0)).collect();
        assert!(s.ingest(&many, 1));
        assert!(!s.ingest(&many, 2), "unchanged sightings are not news");
        let mut out = StaticVec::new();
        s.drain_into(&mut out);
        assert_eq!(out.len(), MAX_SEEN);
        s.drain_into(&mut out);
        assert_eq!(out.len(), 60 - MAX_SEEN);
        s.drain_into(&mut out);
        assert_eq!(out.len(), 0);
        assert!(s.ingest(&[seen(5, 2.0)], 3), "moved");
        s.drain_into(&mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(s.get(5).map(|o| o.x), Some(2.0));
        assert_eq!(s.last_seen(5), 3);
        assert!(s.get(100).is_none());
        // A full state queues everything known once, whatever was sent.
        assert_eq!(s.requeue_all(), 60);
        assert_eq!(s.requeue_all(), 60, "never twice");
    }
}
