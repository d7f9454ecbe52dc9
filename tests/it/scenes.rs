//! Every shipped scene loads, validates and is fully reachable.

use marineblue::scene::{self, Scene};

use crate::support::*;

#[test]
fn every_shipped_scene_loads_and_checks_ok() {
    let scenes = shipped_scenes();
    assert!(
        scenes.len() >= 3,
        "default plus at least two variants: {scenes:?}"
    );
    for path in scenes {
        let s = Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(!s.name.is_empty(), "{}: has a name", path.display());
        let report = scene::check(&path);
        assert!(report.ok, "{}: {:?}", path.display(), report.errors);
        assert_eq!(report.reachable_squares, 64, "{}", path.display());
        assert_eq!(
            report.reachable_off_board,
            report.off_board_places,
            "{}",
            path.display()
        );
    }
}

#[test]
fn compiled_in_default_equals_the_file() {
    assert_eq!(Scene::default_scene(), default_scene());
}

#[test]
fn variants_differ_from_the_default_where_they_say() {
    let base = default_scene();
    let worn = Scene::load(&repo_path("scenes/worn-servos.toml")).unwrap();
    assert!(worn.arm.servos[0].backlash_deg > base.arm.servos[0].backlash_deg);
    assert_eq!(worn.board, base.board);
    let dim = Scene::load(&repo_path("scenes/dim.toml")).unwrap();
    assert!(dim.lights.intensity < base.lights.intensity);
    assert_eq!(dim.arm, base.arm);
}
