use shared_types::task::Suite;
use sim::{World, WorldConfig, house, scripted};
fn main() {
    let idx: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    let t = sim::suite::suite_tasks(Suite::Transport).remove(idx);
    let h = house::build(&t).unwrap();
    let mut w = World::new(h, WorldConfig::default());
    let mut team = scripted::ScriptedTeam::new(&w);
    let mut cmds = Vec::new();
    let mut last = [0u32; 2];
    while !w.done() {
        team.commands(&w, &mut cmds);
        w.step(&cmds);
        for r in 0..2 {
            let f = &w.frames()[r];
            if f.skill_seq != last[r] {
                last[r] = f.skill_seq;
                let c = cmds[r].skill;
                let rp = w.robots()[r].pos;
                println!("t{} r{} kind {} target {} -> {:?} dist {:.2} pos {:?} objpos {:?}", w.tick(), r, c.kind, c.target, f.skill_result(), w.reach_distance(r, c.target), rp, w.objects()[c.target as usize].pos);
            }
        }
    }
    sim::svg::write_svg(&w, std::path::Path::new("/tmp/dbg.svg")).unwrap();
}
