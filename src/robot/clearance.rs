//! Clearance the robot checks itself: robot control's own model of segment
//! 4, the palm, the two fingers and a carried piece — from the drawings and
//! the calibrated arm, never the twin's bodies — swept along a planned path
//! against the pieces it believes stand on the board (nominal sizes, the
//! positions it believes), with parry3d distance queries.
//!
//! Frame: the robot frame of [`ArmModel::forward`] (x, y from servo 1's
//! axis, z up from the board's top), mm.

use parry3d::math::{Pose, Rotation, Vector};
use parry3d::query;
use parry3d::shape::{Cuboid, Cylinder, Shape};

use super::kinematics::ArmModel;

/// The drawing's figures of the parts the sweep models.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyDrawing {
    pub segment_width_mm: f64,
    pub segment_thickness_mm: f64,
    pub finger_length_mm: f64,
    pub finger_thickness_mm: f64,
    pub finger_width_mm: f64,
    /// The palm ends this far above the grasp point, mm.
    pub palm_above_grasp_mm: f64,
}

/// A piece the robot believes stands somewhere: an upright cylinder.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Centre of its base, robot frame, mm.
    pub centre_mm: [f64; 2],
    pub diameter_mm: f64,
    pub height_mm: f64,
    /// What it is called in reports (its square).
    pub label: String,
}

/// A piece in the gripper: hangs with its top `grip_below_top_mm` above
/// the grasp point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Carried {
    pub diameter_mm: f64,
    pub height_mm: f64,
    pub grip_below_top_mm: f64,
}

/// One pose of the arm as the sweep sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmState {
    pub joints_deg: [f64; 4],
    /// Opening between the finger faces, mm.
    pub opening_mm: f64,
    pub carried: Option<Carried>,
}

/// The smallest clearance found and to what.
#[derive(Debug, Clone, PartialEq)]
pub struct Nearest {
    /// mm; 0 where a part touches or enters a piece.
    pub clearance_mm: f64,
    /// Which part of the arm: "segment 4", "palm", "finger", "carried piece".
    pub part: &'static str,
    /// The obstacle's label.
    pub obstacle: String,
}

fn m(v: f64) -> f32 {
    v as f32
}

/// The arm's parts at one pose: (name, pose, shape) of segment 4, the
/// palm and the two fingers; the carried piece as a cylinder, if any.
struct Parts {
    boxes: Vec<(&'static str, Pose, Cuboid)>,
    carried: Option<(Pose, Cylinder)>,
}

fn parts(arm: &ArmModel, body: &BodyDrawing, state: &ArmState) -> Parts {
    let [t1, t2, t3, alpha] = state.joints_deg.map(f64::to_radians);
    let (h1, h2, h3) = (t1, t1 + t2, t1 + t2 + t3);
    let wrist = [
        arm.l1_mm * h1.cos() + arm.l2_mm * h2.cos() + arm.l3_mm * h3.cos(),
        arm.l1_mm * h1.sin() + arm.l2_mm * h2.sin() + arm.l3_mm * h3.sin(),
    ];
    let tilt = Rotation::from_rotation_z(m(h3)) * Rotation::from_rotation_y(-m(alpha));
    let along4 = tilt * Vector::X;
    let down = tilt * Vector::NEG_Z;
    let across = tilt * Vector::Y;
    let tilt_axis = Vector::new(m(wrist[0]), m(wrist[1]), m(arm.plane_height_mm));
    let (w, t) = (body.segment_width_mm / 2.0, body.segment_thickness_mm / 2.0);
    let l4 = arm.l4_mm;
    let end4 = tilt_axis + along4 * m(l4);
    let palm_len = (arm.gripper_length_mm - body.palm_above_grasp_mm).max(1.0);
    let grasp = end4 + down * m(arm.gripper_length_mm);
    let finger_len = body.finger_length_mm + body.palm_above_grasp_mm;
    let finger_centre = grasp + down * m(finger_len / 2.0 - body.palm_above_grasp_mm);
    let off = m(state.opening_mm / 2.0 + body.finger_thickness_mm / 2.0);
    let cuboid = |x: f64, y: f64, z: f64| Cuboid::new(Vector::new(m(x), m(y), m(z)));
    let finger = cuboid(
        body.finger_width_mm / 2.0,
        body.finger_thickness_mm / 2.0,
        finger_len / 2.0,
    );
    let boxes = vec![
        (
            "segment 4",
            Pose::from_parts(tilt_axis + along4 * m(l4 / 2.0), tilt),
            cuboid(l4 / 2.0, w, t),
        ),
        (
            "palm",
            Pose::from_parts(end4 + down * m(palm_len / 2.0), tilt),
            cuboid(t, w, palm_len / 2.0),
        ),
        (
            "finger",
            Pose::from_parts(finger_centre + across * off, tilt),
            finger,
        ),
        (
            "finger",
            Pose::from_parts(finger_centre - across * off, tilt),
            finger,
        ),
    ];
    let carried = state.carried.map(|c| {
        // Hangs upright under the grasp point (the cups hold it so).
        let top = grasp.z as f64 + c.grip_below_top_mm;
        let centre = Vector::new(grasp.x, grasp.y, m(top - c.height_mm / 2.0));
        (
            Pose::from_parts(centre, upright()),
            Cylinder::new(m(c.height_mm / 2.0), m(c.diameter_mm / 2.0)),
        )
    });
    Parts { boxes, carried }
}

/// parry3d's cylinders stand along y; pieces stand along z.
fn upright() -> Rotation {
    Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2)
}

fn obstacle_shape(o: &Obstacle) -> (Pose, Cylinder) {
    (
        Pose::from_parts(
            Vector::new(m(o.centre_mm[0]), m(o.centre_mm[1]), m(o.height_mm / 2.0)),
            upright(),
        ),
        Cylinder::new(m(o.height_mm / 2.0), m(o.diameter_mm / 2.0)),
    )
}

/// The smallest clearance between the arm at `state` and `obstacles`
/// (`None` with no obstacles); of equal clearances, the first part of the
/// first obstacle, in order.
///
/// Most pairs of a part and a piece are far apart: a pair whose bounding
/// spheres are farther apart than the nearest pair's exact distance cannot
/// be the nearest and is not queried (the answer is the same as querying
/// every pair).
pub fn clearance(
    arm: &ArmModel,
    body: &BodyDrawing,
    state: &ArmState,
    obstacles: &[Obstacle],
) -> Option<Nearest> {
    let Parts { boxes, carried } = parts(arm, body, state);
    let mut shapes: Vec<(&'static str, Pose, &dyn Shape, f32)> = boxes
        .iter()
        .map(|(name, pose, shape)| {
            (
                *name,
                *pose,
                shape as &dyn Shape,
                shape.half_extents.length(),
            )
        })
        .collect();
    if let Some((pose, shape)) = &carried {
        let r = Vector::new(shape.radius, shape.half_height, 0.0).length();
        shapes.push(("carried piece", *pose, shape as &dyn Shape, r));
    }
    let shaped: Vec<(Pose, Cylinder, f32)> = obstacles
        .iter()
        .map(|o| {
            let (pose, shape) = obstacle_shape(o);
            let r = Vector::new(shape.radius, shape.half_height, 0.0).length();
            (pose, shape, r)
        })
        .collect();
    // Lower bounds of every pair's distance, obstacle by obstacle, part by part.
    let bound = |(_, pa, _, ra): &(&str, Pose, &dyn Shape, f32),
                 (po, _, ro): &(Pose, Cylinder, f32)| {
        (pa.translation - po.translation).length() - ra - ro
    };
    let exact = |(_, pa, sa, _): &(&str, Pose, &dyn Shape, f32),
                 (po, so, _): &(Pose, Cylinder, f32)| {
        query::distance(pa, *sa, po, so).ok().map(|d| d.distance)
    };
    let pairs = || {
        shaped
            .iter()
            .enumerate()
            .flat_map(|(k, o)| shapes.iter().enumerate().map(move |(j, a)| (k, j, a, o)))
    };
    // An upper bound of the least distance: the exact distance of the pair
    // whose spheres are nearest.
    let (k0, j0, a0, o0) = pairs().min_by(|x, y| bound(x.2, x.3).total_cmp(&bound(y.2, y.3)))?;
    let first = exact(a0, o0);
    let upper = first.unwrap_or(f32::INFINITY) + BOUND_SLACK_MM;
    let mut best: Option<(f32, usize, usize)> = None;
    for (k, j, a, o) in pairs() {
        if bound(a, o) > upper || best.is_some_and(|(d, ..)| bound(a, o) > d + BOUND_SLACK_MM) {
            continue;
        }
        let d = if (k, j) == (k0, j0) {
            first
        } else {
            exact(a, o)
        };
        if let Some(d) = d {
            if best.is_none_or(|(b, ..)| d < b) {
                best = Some((d, k, j));
            }
        }
    }
    best.map(|(d, k, j)| Nearest {
        clearance_mm: f64::from(d),
        part: shapes[j].0,
        obstacle: obstacles[k].label.clone(),
    })
}

/// The smallest clearance along a straight move in joint space from `a` to
/// `b`, sampled every `SWEEP_STEP_DEG` of the largest joint change (and at
/// both ends).
pub fn sweep(
    arm: &ArmModel,
    body: &BodyDrawing,
    a: &ArmState,
    b: &ArmState,
    obstacles: &[Obstacle],
) -> Option<Nearest> {
    let span = (0..4)
        .map(|i| (b.joints_deg[i] - a.joints_deg[i]).abs())
        .fold(0.0, f64::max)
        .max((b.opening_mm - a.opening_mm).abs());
    let n = ((span / SWEEP_STEP_DEG).ceil() as usize).clamp(1, 400);
    let mut best: Option<Nearest> = None;
    for k in 0..=n {
        let f = k as f64 / n as f64;
        let state = ArmState {
            joints_deg: std::array::from_fn(|i| {
                a.joints_deg[i] + f * (b.joints_deg[i] - a.joints_deg[i])
            }),
            opening_mm: a.opening_mm + f * (b.opening_mm - a.opening_mm),
            carried: a.carried.and(b.carried),
        };
        if let Some(c) = clearance(arm, body, &state, obstacles) {
            if best
                .as_ref()
                .is_none_or(|b| c.clearance_mm < b.clearance_mm)
            {
                best = Some(c);
            }
        }
    }
    best
}

/// How far, mm, a pair's sphere bound may overshoot its exact distance
/// (f32 rounding and GJK's tolerance) and the pair still be queried.
const BOUND_SLACK_MM: f32 = 0.01;

/// Sampling of a swept move, degrees of the largest joint change.
pub const SWEEP_STEP_DEG: f64 = 1.0;

#[cfg(test)]
mod tests {
    use super::*;

    fn body() -> BodyDrawing {
        BodyDrawing {
            segment_width_mm: 14.0,
            segment_thickness_mm: 6.0,
            finger_length_mm: 12.0,
            finger_thickness_mm: 2.5,
            finger_width_mm: 12.0,
            palm_above_grasp_mm: 13.0,
        }
    }

    /// Every pair queried, in order: what `clearance` must equal.
    fn clearance_of_every_pair(
        arm: &ArmModel,
        body: &BodyDrawing,
        state: &ArmState,
        obstacles: &[Obstacle],
    ) -> Option<(f64, &'static str, String)> {
        let Parts { boxes, carried } = parts(arm, body, state);
        let mut best: Option<(f64, &'static str, String)> = None;
        for o in obstacles {
            let (op, os) = obstacle_shape(o);
            let mut all: Vec<(&'static str, Option<f32>)> = boxes
                .iter()
                .map(|(n, p, s)| (*n, query::distance(p, s, &op, &os).ok().map(|d| d.distance)))
                .collect();
            if let Some((p, s)) = &carried {
                all.push((
                    "carried piece",
                    query::distance(p, s, &op, &os).ok().map(|d| d.distance),
                ));
            }
            for (part, d) in all {
                if let Some(d) = d.map(f64::from) {
                    if best.as_ref().is_none_or(|b| d < b.0) {
                        best = Some((d, part, o.label.clone()));
                    }
                }
            }
        }
        best
    }

    #[test]
    fn pairs_left_out_by_their_bounds_never_change_the_nearest() {
        let arm = ArmModel::example();
        // A board of pieces 25 mm apart in front of the arm, some touching.
        let obstacles: Vec<Obstacle> = (0..32)
            .map(|i| Obstacle {
                centre_mm: [
                    150.0 + 25.0 * f64::from(i % 8),
                    -100.0 + 25.0 * f64::from(i / 8) * 2.0,
                ],
                diameter_mm: 20.0,
                height_mm: if i % 3 == 0 { 46.0 } else { 30.0 },
                label: format!("o{i}"),
            })
            .collect();
        let mut checked = 0;
        for x in (140..=330).step_by(19) {
            for y in (-110..=110).step_by(23) {
                for height in [5.0, 17.0, 60.0] {
                    let target = [f64::from(x), f64::from(y)];
                    let Some(sol) = arm.solve(target, height).solution().copied() else {
                        continue;
                    };
                    for carried in [
                        None,
                        Some(Carried {
                            diameter_mm: 20.0,
                            height_mm: 40.0,
                            grip_below_top_mm: 8.0,
                        }),
                    ] {
                        let state = ArmState {
                            joints_deg: sol.joints_deg,
                            opening_mm: 24.0,
                            carried,
                        };
                        let got = clearance(&arm, &body(), &state, &obstacles)
                            .map(|n| (n.clearance_mm, n.part, n.obstacle));
                        assert_eq!(
                            got,
                            clearance_of_every_pair(&arm, &body(), &state, &obstacles)
                        );
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 200, "{checked}");
    }

    #[test]
    fn a_neighbour_closer_to_the_fingers_has_less_clearance_and_one_inside_none() {
        let arm = ArmModel::example();
        let target = [220.0, 0.0];
        let sol = *arm.solve(target, 17.0).solution().unwrap();
        let state = ArmState {
            joints_deg: sol.joints_deg,
            opening_mm: 30.0,
            carried: None,
        };
        let at = |dy: f64| Obstacle {
            centre_mm: [target[0], target[1] + dy],
            diameter_mm: 20.0,
            height_mm: 46.0,
            label: "x".into(),
        };
        let far = clearance(&arm, &body(), &state, &[at(40.0)]).unwrap();
        let near = clearance(&arm, &body(), &state, &[at(30.0)]).unwrap();
        let inside = clearance(&arm, &body(), &state, &[at(0.0)]).unwrap();
        assert!(far.clearance_mm > near.clearance_mm, "{far:?} {near:?}");
        assert!(
            near.clearance_mm > 0.0 && inside.clearance_mm == 0.0,
            "{near:?} {inside:?}"
        );
        assert!(clearance(&arm, &body(), &state, &[]).is_none());
    }
}
