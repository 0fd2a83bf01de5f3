//! A simple scripted team that cheats: it reads the true world state and
//! carries one goal object at a time along grid paths. It is the
//! calibration baseline for horizons and the driver of benches and tests,
//! never a planner.

use crate::house::ObjKind;
use crate::world::{Place, World};
use glam::Vec2;
use shared_types::physical::{REACH_M, ROOM_INSET_M};
use shared_types::{
    Header, MotionMode, MotorCommand, Relation, SkillKind, SkillRequest, SkillResult,
};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Idle,
    ToObject,
    ToGoal,
}

#[derive(Clone, Copy, Debug)]
struct Job {
    object: u16,
    location: u16,
    relation: Relation,
}

#[derive(Clone, Debug)]
struct Bot {
    phase: Phase,
    job: Option<Job>,
    path: Vec<Vec2>,
    pending: Option<SkillRequest>,
    next_seq: u32,
    last_pos: Vec2,
    still: u32,
    retries: u32,
}

/// The scripted team: one state machine per robot.
#[derive(Clone, Debug)]
pub struct ScriptedTeam {
    bots: Vec<Bot>,
    given_up: Vec<bool>,
}

impl ScriptedTeam {
    /// A team for this world's robots.
    pub fn new(world: &World) -> ScriptedTeam {
        ScriptedTeam {
            bots: world
                .robots()
                .iter()
                .map(|r| Bot {
                    phase: Phase::Idle,
                    job: None,
                    path: Vec::new(),
                    pending: None,
                    next_seq: 1,
                    last_pos: r.pos,
                    still: 0,
                    retries: 0,
                })
                .collect(),
            given_up: vec![false; world.objects().len()],
        }
    }

    fn claimed(&self, id: u16) -> bool {
        self.bots
            .iter()
            .any(|b| b.job.is_some_and(|j| j.object == id))
    }

    fn pick_job(&self, world: &World, r: usize) -> Option<Job> {
        let me = world.robots()[r].pos;
        let mut best: Option<(f32, Job)> = None;
        for g in &world.house().goals {
            if world.goal_progress(g) >= g.count {
                continue;
            }
            for o in &world.house().objects {
                if o.class != g.class
                    || o.kind != ObjKind::Target
                    || self.given_up[o.id as usize]
                    || self.claimed(o.id)
                    || world.satisfies(o.id, g.relation, g.location)
                    || matches!(world.objects()[o.id as usize].place, Place::Held { .. })
                {
                    continue;
                }
                let d = world.objects()[o.id as usize].pos.truncate().distance(me);
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((
                        d,
                        Job {
                            object: o.id,
                            location: g.location,
                            relation: g.relation,
                        },
                    ));
                }
            }
        }
        best.map(|(_, j)| j)
    }

    fn plan(world: &World, from: Vec2, target: u16) -> Vec<Vec2> {
        let house = world.house();
        let spec = &house.objects[target as usize];
        let reach = REACH_M - 0.12;
        let path = match spec.kind {
            ObjKind::Furniture | ObjKind::Closed => {
                let fp = spec.footprint();
                let room = Some(spec.room);
                house.grid.path(from, |p| {
                    fp.distance(p) <= reach && house.room_at(p, ROOM_INSET_M) == room
                })
            }
            _ => {
                let o = &world.objects()[target as usize];
                let at = o.pos.truncate();
                let room = Some(o.room);
                house.grid.path(from, |p| {
                    p.distance(at) <= reach && house.room_at(p, ROOM_INSET_M) == room
                })
            }
        };
        path.unwrap_or_default()
    }

    /// Fills one command per robot for the world's current tick.
    pub fn commands(&mut self, world: &World, out: &mut Vec<MotorCommand>) {
        out.clear();
        let tick = world.tick();
        for r in 0..self.bots.len() {
            let cmd = self.command(world, r, tick);
            out.push(cmd);
        }
    }

    fn command(&mut self, world: &World, r: usize, tick: u64) -> MotorCommand {
        let frame = &world.frames()[r];
        let pos = world.robots()[r].pos;
        let mut cmd = MotorCommand {
            header: Header::new(r as u32, tick + 1, tick),
            robot: r as u8,
            ..Default::default()
        };
        // a pending skill: wait for its answer
        if let Some(req) = self.bots[r].pending {
            if frame.skill_seq < req.seq {
                cmd.skill = req;
                return cmd;
            }
            let kind = SkillKind::from_tag(req.kind).unwrap_or(SkillKind::None);
            self.bots[r].pending = None;
            let ok = frame.skill_result == SkillResult::Ok.tag();
            let Some(job) = self.bots[r].job else {
                return cmd;
            };
            match (kind, ok) {
                (SkillKind::Open, true) => {}
                (SkillKind::Grasp, true) => {
                    self.bots[r].retries = 0;
                    self.bots[r].phase = Phase::ToGoal;
                    self.bots[r].path = Self::plan(world, pos, job.location);
                }
                (SkillKind::PutOn | SkillKind::PutIn, true) => {
                    self.bots[r].retries = 0;
                    self.bots[r].phase = Phase::Idle;
                    self.bots[r].job = None;
                }
                (_, false) => {
                    self.bots[r].retries += 1;
                    let target = if self.bots[r].phase == Phase::ToGoal {
                        job.location
                    } else {
                        job.object
                    };
                    if self.bots[r].retries <= 3 {
                        self.bots[r].path = Self::plan(world, pos, target);
                    } else if !world.robots()[r].hands.contains(&job.object) {
                        self.bots[r].retries = 0;
                        self.given_up[job.object as usize] = true;
                        self.bots[r].job = None;
                        self.bots[r].phase = Phase::Idle;
                    }
                }
                _ => {}
            }
        }
        if self.bots[r].phase == Phase::Idle {
            match self.pick_job(world, r) {
                Some(job) => {
                    self.bots[r].job = Some(job);
                    self.bots[r].phase = Phase::ToObject;
                    self.bots[r].path = Self::plan(world, pos, job.object);
                }
                None => return cmd,
            }
        }
        let Some(job) = self.bots[r].job else {
            return cmd;
        };
        // follow the path
        let bot = &mut self.bots[r];
        while bot.path.first().is_some_and(|w| w.distance(pos) < 0.06) {
            bot.path.remove(0);
        }
        if let Some(&w) = bot.path.first() {
            if pos.distance(bot.last_pos) < 0.005 {
                bot.still += 1;
            } else {
                bot.still = 0;
            }
            bot.last_pos = pos;
            if bot.still > 30 {
                // stuck: plan again from here
                bot.still = 0;
                let target = if bot.phase == Phase::ToGoal {
                    job.location
                } else {
                    job.object
                };
                bot.path = Self::plan(world, pos, target);
                if let Some(&w) = bot.path.first() {
                    cmd.mode = MotionMode::Waypoint.tag();
                    cmd.vx = w.x;
                    cmd.vy = w.y;
                }
                return cmd;
            }
            cmd.mode = MotionMode::Waypoint.tag();
            cmd.vx = w.x;
            cmd.vy = w.y;
            return cmd;
        }
        // arrived: act
        let kind = match bot.phase {
            Phase::ToObject => match world.objects()[job.object as usize].place {
                Place::InClosed(c) if !world.objects()[c as usize].open => {
                    let seq = bot.next_seq;
                    bot.next_seq += 1;
                    cmd.skill = skill(seq, SkillKind::Open, c, u16::MAX);
                    bot.pending = Some(cmd.skill);
                    return cmd;
                }
                _ => SkillKind::Grasp,
            },
            Phase::ToGoal => match job.relation {
                Relation::Inside if !world.objects()[job.location as usize].open => SkillKind::Open,
                Relation::Inside => SkillKind::PutIn,
                Relation::On => SkillKind::PutOn,
            },
            Phase::Idle => return cmd,
        };
        let seq = bot.next_seq;
        bot.next_seq += 1;
        cmd.skill = skill(seq, kind, target_of(kind, job), job.object);
        if kind == SkillKind::Grasp {
            cmd.skill.object = u16::MAX;
        }
        bot.pending = Some(cmd.skill);
        cmd
    }
}

fn target_of(kind: SkillKind, job: Job) -> u16 {
    match kind {
        SkillKind::Grasp => job.object,
        _ => job.location,
    }
}

fn skill(seq: u32, kind: SkillKind, target: u16, object: u16) -> SkillRequest {
    SkillRequest {
        seq,
        kind: kind.tag(),
        target,
        object,
        ..Default::default()
    }
}

/// Runs a whole episode with the scripted team; returns the final world.
pub fn run_episode(mut world: World) -> World {
    let mut team = ScriptedTeam::new(&world);
    let mut cmds = Vec::with_capacity(world.robot_count());
    while !world.done() {
        team.commands(&world, &mut cmds);
        world.step(&cmds);
    }
    world
}
