//! Checks a task spec against the catalogue and the capacities, and resolves
//! class names to ids. Every rejection is a [`TaskError`] naming its field.

use super::{MAX_CARRY, MAX_TARGETS};
use crate::error::TaskError;
use shared_types::catalog::{self, ClassInfo, role};
use shared_types::task::{RelationSpec, TaskSpec};
use shared_types::{ClassId, MAX_GOALS, MAX_ROBOTS, Relation};

/// Checked, resolved task inputs.
pub(super) struct Resolved {
    /// Per predicate: relation, class to place, count, location class name.
    pub(super) goals: Vec<(Relation, ClassId, u16, &'static str)>,
    /// Every target and distractor, one entry per object.
    pub(super) targets: Vec<ClassId>,
    /// Every carry-container, one entry per object.
    pub(super) carries: Vec<ClassId>,
}

/// A class by name, or the error for `field`.
pub(super) fn lookup(
    field: String,
    name: &str,
) -> Result<(ClassId, &'static ClassInfo), TaskError> {
    let id = catalog::class_id(name).ok_or_else(|| TaskError::UnknownClass {
        field: field.clone(),
        name: name.to_string(),
    })?;
    let info = catalog::class(id).ok_or(TaskError::UnknownClass {
        field,
        name: name.to_string(),
    })?;
    Ok((id, info))
}

/// A [`TaskError::OutOfRange`] for `field`.
pub(super) fn out_of_range(field: &str, reason: impl Into<String>) -> TaskError {
    TaskError::OutOfRange {
        field: field.to_string(),
        reason: reason.into(),
    }
}

/// Checks every field of a spec; the first problem found is the error.
pub(super) fn resolve(spec: &TaskSpec) -> Result<Resolved, TaskError> {
    if spec.robots == 0 || spec.robots as usize > MAX_ROBOTS {
        return Err(out_of_range("robots", format!("must be 1-{MAX_ROBOTS}")));
    }
    if spec.horizon == 0 {
        return Err(out_of_range("horizon", "must be at least 1 frame"));
    }
    if spec.house.family > 1 {
        return Err(out_of_range("house.family", "must be 0 or 1"));
    }
    if let Some(rooms) = &spec.house.rooms
        && !(4..=8).contains(&rooms.len())
    {
        return Err(out_of_range("house.rooms", "a house has 4-8 rooms"));
    }
    if !(0.0..=1.0).contains(&spec.inside_closed) {
        return Err(out_of_range("inside-closed", "must be a fraction 0-1"));
    }
    if spec.goal.is_empty() {
        return Err(out_of_range("goal", "needs at least one predicate"));
    }
    if spec.goal.len() > MAX_GOALS {
        return Err(TaskError::TooMany {
            field: "goal".into(),
            requested: spec.goal.len(),
            capacity: MAX_GOALS,
        });
    }
    let mut goals = Vec::new();
    let mut targets = Vec::new();
    for (i, g) in spec.goal.iter().enumerate() {
        let (class, info) = lookup(format!("goal[{i}].class"), &g.class)?;
        if info.roles & (role::FURNITURE | role::CLOSED) != 0 {
            return Err(TaskError::WrongRole {
                field: format!("goal[{i}].class"),
                name: g.class.clone(),
                expected: "a movable object",
            });
        }
        let (_, loc) = lookup(format!("goal[{i}].location"), &g.location)?;
        let (relation, need, expected) = match g.relation {
            RelationSpec::On => (Relation::On, role::FURNITURE, "furniture with a surface"),
            RelationSpec::Inside => (Relation::Inside, role::CLOSED, "a closed container"),
        };
        if !loc.has(need) {
            return Err(TaskError::WrongRole {
                field: format!("goal[{i}].location"),
                name: g.location.clone(),
                expected,
            });
        }
        if g.count == 0 {
            return Err(out_of_range(
                &format!("goal[{i}].count"),
                "must be at least 1",
            ));
        }
        goals.push((relation, class, g.count, loc.name));
        targets.extend(std::iter::repeat_n(class, g.count as usize));
    }
    for (i, d) in spec.distractors.iter().enumerate() {
        let (class, info) = lookup(format!("distractors[{i}]"), d)?;
        if info.roles & (role::FURNITURE | role::CLOSED) != 0 {
            return Err(TaskError::WrongRole {
                field: format!("distractors[{i}]"),
                name: d.clone(),
                expected: "a movable object",
            });
        }
        targets.push(class);
    }
    if targets.len() > MAX_TARGETS {
        return Err(TaskError::TooMany {
            field: "goal".into(),
            requested: targets.len(),
            capacity: MAX_TARGETS,
        });
    }
    let mut carries = Vec::new();
    for (i, c) in spec.carry_containers.iter().enumerate() {
        let (class, info) = lookup(format!("carry-containers[{i}]"), c)?;
        if !info.has(role::CARRY) {
            return Err(TaskError::WrongRole {
                field: format!("carry-containers[{i}]"),
                name: c.clone(),
                expected: "a carry-container",
            });
        }
        carries.push(class);
    }
    if carries.len() > MAX_CARRY {
        return Err(TaskError::TooMany {
            field: "carry-containers".into(),
            requested: carries.len(),
            capacity: MAX_CARRY,
        });
    }
    if let Some(p) = &spec.placement {
        let t: usize = p.iter().map(|p| p.targets as usize).sum();
        let c: usize = p.iter().map(|p| p.containers as usize).sum();
        if t > targets.len() {
            return Err(TaskError::TooMany {
                field: "placement.targets".into(),
                requested: t,
                capacity: targets.len(),
            });
        }
        if c > carries.len() {
            return Err(TaskError::TooMany {
                field: "placement.containers".into(),
                requested: c,
                capacity: carries.len(),
            });
        }
    }
    Ok(Resolved {
        goals,
        targets,
        carries,
    })
}
