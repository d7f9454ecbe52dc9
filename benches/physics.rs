//! `cargo bench --bench physics`: the physics figure of `marineblue bench`,
//! as a cargo bench (no extra harness dependency; the workload asserts its result).

fn main() {
    let scene = marineblue::scene::Scene::default_scene();
    match marineblue::bench::run(&scene) {
        Ok(r) => println!(
            "physics_realtime_factor {:.1}  ({:.1} µs/step over {:.1} sim s)",
            r.physics_realtime_factor, r.physics_us_per_step, r.physics_sim_seconds
        ),
        Err(e) => {
            eprintln!("bench failed: {e}");
            std::process::exit(1);
        }
    }
}
