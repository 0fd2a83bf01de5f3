//! Runs the scripted team on every suite task and prints what it achieved.
use shared_types::task::Suite;
use sim::{World, WorldConfig, house, scripted, suite};
fn main() {
    for s in [Suite::Transport, Suite::Household] {
        for t in suite::suite_tasks(s) {
            let h = match house::build(&t) {
                Ok(h) => h,
                Err(e) => {
                    println!("{}: {e}", t.name);
                    continue;
                }
            };
            let across = h.bounds.max - h.bounds.min;
            let nobj = h.objects.len();
            let start = std::time::Instant::now();
            let w = scripted::run_episode(World::new(h, WorldConfig::default()));
            let st = w.status();
            println!(
                "{:<40} {:>5.1}x{:<5.1} objs {:>3} sat {}/{} finished {:>5} frames {} dist {:?} {:.2}s",
                t.name,
                across.x,
                across.y,
                nobj,
                st.satisfied,
                st.total,
                if st.finished_tick == u32::MAX {
                    -1
                } else {
                    st.finished_tick as i64
                },
                w.tick(),
                st.distance_m
                    .iter()
                    .take(2)
                    .map(|d| *d as i32)
                    .collect::<Vec<_>>(),
                start.elapsed().as_secs_f32()
            );
            if t.name.starts_with("transport-00") || t.name.starts_with("household-00") {
                let _ =
                    sim::svg::write_svg(&w, std::path::Path::new(&format!("/tmp/{}.svg", t.name)));
            }
        }
    }
}
