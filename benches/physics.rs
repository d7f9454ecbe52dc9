//! `cargo bench --bench physics`: the physics figure of `marineblue bench`,
//! as a cargo bench (no extra harness dependency; the workload asserts its result).

fn main() {
    let scene = marineblue::scene::Scene::default_scene();
    match marineblue::bench::physics(&scene) {
        Ok((factor, us, sim_s)) => {
            println!("physics_realtime_factor {factor:.1}  ({us:.1} µs/step over {sim_s:.1} sim s)")
        }
        Err(e) => {
            eprintln!("bench failed: {e}");
            std::process::exit(1);
        }
    }
}
