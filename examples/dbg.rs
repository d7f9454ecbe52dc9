use marineblue::{scene::Scene, sim::World, sim::controller::Target, sim::hand::HandJob, sim::frames};
fn main() {
    let scene = Scene::default_scene();
    let mut w = World::new(&scene, &shakmaty::Board::default(), 1);
    w.settle(1.0);
    println!("settled {}", w.clock.now_s());
    for round in 0..3 {
    let e2 = frames::square_center_mm(&scene, 4, 1);
    let (from, to_sq) = if round % 2 == 0 { (shakmaty::Square::E2, 3) } else { (shakmaty::Square::E4, 1) };
    let _ = e2;
    let e4 = frames::square_center_mm(&scene, 4, to_sq);
    let piece = w.piece_on(from).unwrap();
    w.hand.push(HandJob::Transfer { piece, to_mm: e4, scatter: true });
    let sweeps: [[f64; 5]; 4] = [
        [600.0, -300.0, 200.0, 400.0, -1200.0],
        [-600.0, 300.0, -200.0, -300.0, 600.0],
        [200.0, -700.0, 500.0, 200.0, -1200.0],
        [0.0, 0.0, 0.0, 0.0, 0.0],
    ];
    for s in &sweeps {
        let targets: Vec<Target> = s.iter().enumerate().map(|(channel, u)| Target { channel, units: *u }).collect();
        w.arm.controller.start_move(&targets);
        let mut n = 0;
        while w.arm.is_moving() && n < 5000 { w.step(); n += 1; }
        if n == 5000 { println!("STUCK ctrl {} joints {:?}", w.arm.controller.is_moving(), w.arm.true_joint_deg()); }
        println!("sweep steps {n} t={} hand {:?}", w.clock.now_s(), w.hand.position_mm());
    }
    let t = w.run_hand(30.0);
    println!("hand {t} board {}", w.true_board());
    }
}
