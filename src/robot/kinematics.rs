//! Forward and inverse kinematics of the MarineBlue arm (the paper, §3.3.1).
//!
//! Segments 1–3 turn about vertical axes in the arm plane; segment 4 tilts up
//! by α on segment 3 and the gripper hangs perpendicular to it, so segments 3
//! and 4 act in the plane as one segment of effective length
//! **l = l3 + l4·cos α + h·sin α**, and the grasp point's height is
//! plane + l4·sin α − h·cos α. For a target (x, y, z) the height fixes α, α
//! fixes l, and the planar 3-link problem is solved by sweeping the approach
//! angle γ (heading of the effective segment) in fixed steps, taking both
//! elbow solutions per γ, keeping those inside the joint limits and choosing
//! the one **closest to the ideal pose** (every servo mid-range), so a square
//! is always reached with the same servo set.
//!
//! Coordinates are the **robot frame**: origin on servo 1's axis at board
//! level, x towards the board, y to the left seen from the robot, z up, mm.
//! Angles are joint angles in degrees: θ1 heading of segment 1, θ2 and θ3
//! relative to the previous segment, α the tilt of segment 4 (up positive).
//!
//! ```
//! use marineblue::robot::kinematics::*;
//! let arm = ArmModel::example();
//! let r = arm.solve([250.0, 70.0], 30.0);
//! let sol = r.solution().expect("the paper's example target is reachable");
//! let p = arm.forward(sol.joints_deg);
//! assert!((p[0] - 250.0).abs() < 1e-6 && (p[1] - 70.0).abs() < 1e-6 && (p[2] - 30.0).abs() < 1e-6);
//! ```

use serde::{Deserialize, Serialize};

/// Travel of one joint, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointRange {
    pub min_deg: f64,
    pub max_deg: f64,
    /// The servo's mid-range (0 units) as a joint angle.
    pub mid_deg: f64,
}

impl JointRange {
    fn contains(&self, a: f64) -> bool {
        a >= self.min_deg - 1e-9 && a <= self.max_deg + 1e-9
    }
    fn half_span(&self) -> f64 {
        ((self.max_deg - self.min_deg) / 2.0).max(1e-9)
    }
    /// How far outside the range an angle is, degrees (0 inside).
    fn excess(&self, a: f64) -> f64 {
        (self.min_deg - a).max(a - self.max_deg).max(0.0)
    }
}

/// The arm as robot control knows it (from calibration or nominal figures).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmModel {
    pub l1_mm: f64,
    pub l2_mm: f64,
    pub l3_mm: f64,
    pub l4_mm: f64,
    /// h: tilt axis to grasp point along the gripper, mm.
    pub gripper_length_mm: f64,
    /// Height of the arm plane above the board, mm.
    pub plane_height_mm: f64,
    /// θ1, θ2, θ3, α.
    pub joints: [JointRange; 4],
    /// Step of the approach-angle sweep, degrees (the paper: 5).
    pub gamma_step_deg: f64,
}

/// Which way the elbow (joint 2) bends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Elbow {
    Left,
    Right,
}

/// One IK solution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Solution {
    /// θ1, θ2, θ3, α, degrees.
    pub joints_deg: [f64; 4],
    /// Approach angle γ = θ1 + θ2 + θ3, degrees.
    pub gamma_deg: f64,
    pub elbow: Elbow,
    /// Effective length of segments 3+4 used, mm.
    pub effective_l_mm: f64,
    /// Distance from the ideal pose: Σ ((θ − mid)/half-span)² over θ1..θ3.
    pub cost: f64,
}

/// What the IK says about a target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "kebab-case")]
pub enum IkResult {
    Reachable(Solution),
    /// Geometrically within reach, but every pose needs a joint past its limit.
    JointLimited {
        /// Smallest excess over all candidate poses, degrees.
        excess_deg: f64,
        /// Joint (1-based) that exceeds its limit in that best pose.
        joint: u8,
    },
    /// Out of reach at this height.
    Unreachable {
        distance_mm: f64,
        min_mm: f64,
        max_mm: f64,
    },
}

impl IkResult {
    pub fn solution(&self) -> Option<&Solution> {
        match self {
            IkResult::Reachable(s) => Some(s),
            _ => None,
        }
    }
    pub fn is_reachable(&self) -> bool {
        matches!(self, IkResult::Reachable(_))
    }
}

fn wrap_near(a: f64, centre: f64) -> f64 {
    let mut d = (a - centre) % 360.0;
    if d > 180.0 {
        d -= 360.0;
    } else if d < -180.0 {
        d += 360.0;
    }
    centre + d
}

impl ArmModel {
    /// The default scene's nominal arm, with ±80° joints around its mid-range.
    pub fn example() -> ArmModel {
        let j = |mid: f64| JointRange {
            min_deg: mid - 80.0,
            max_deg: mid + 80.0,
            mid_deg: mid,
        };
        ArmModel {
            l1_mm: 130.0,
            l2_mm: 145.0,
            l3_mm: 30.0,
            l4_mm: 80.0,
            gripper_length_mm: 30.0,
            plane_height_mm: 80.0,
            joints: [j(-45.0), j(45.0), j(75.0), j(0.0)],
            gamma_step_deg: 5.0,
        }
    }

    /// The model of an arm of lengths l1, l2, l3, l4 and h (mm) with its
    /// segments' plane at `plane_height_mm` and this joint travel; the
    /// paper's 5° approach sweep.
    pub fn from_lengths(
        lengths_mm: [f64; 5],
        plane_height_mm: f64,
        joints: [JointRange; 4],
    ) -> ArmModel {
        let l = lengths_mm;
        ArmModel {
            l1_mm: l[0],
            l2_mm: l[1],
            l3_mm: l[2],
            l4_mm: l[3],
            gripper_length_mm: l[4],
            plane_height_mm,
            joints,
            gamma_step_deg: 5.0,
        }
    }

    /// Grasp point (x, y, z) of a pose, robot frame, mm.
    pub fn forward(&self, joints_deg: [f64; 4]) -> [f64; 3] {
        let [t1, t2, t3, a] = joints_deg.map(f64::to_radians);
        let (h1, h2, h3) = (t1, t1 + t2, t1 + t2 + t3);
        let l = self.l3_mm + self.l4_mm * a.cos() + self.gripper_length_mm * a.sin();
        [
            self.l1_mm * h1.cos() + self.l2_mm * h2.cos() + l * h3.cos(),
            self.l1_mm * h1.sin() + self.l2_mm * h2.sin() + l * h3.sin(),
            self.plane_height_mm + self.l4_mm * a.sin() - self.gripper_length_mm * a.cos(),
        ]
    }

    /// Tilt α (degrees) that puts the grasp point at height `z_mm`, on the
    /// branch where the gripper reaches forward; `None` if out of range.
    pub fn alpha_for_height(&self, z_mm: f64) -> Option<f64> {
        let r = self.l4_mm.hypot(self.gripper_length_mm);
        let s = (z_mm - self.plane_height_mm) / r;
        if !s.is_finite() || s.abs() > 1.0 {
            return None;
        }
        let psi = self.gripper_length_mm.atan2(self.l4_mm);
        Some((psi + s.asin()).to_degrees())
    }

    /// Effective length of segments 3+4 at tilt α, mm.
    pub fn effective_length_mm(&self, alpha_deg: f64) -> f64 {
        let a = alpha_deg.to_radians();
        self.l3_mm + self.l4_mm * a.cos() + self.gripper_length_mm * a.sin()
    }

    /// Inverse kinematics for a grasp point at `xy_mm` (robot frame) and height `z_mm`.
    /// Never panics, never returns NaN: bad input is [`IkResult::Unreachable`].
    pub fn solve(&self, xy_mm: [f64; 2], z_mm: f64) -> IkResult {
        self.solve_constrained(xy_mm, z_mm, None)
    }

    /// As [`ArmModel::solve`] with the approach angle and elbow fixed: a vertical
    /// move keeps the same servo set all the way down (the paper's Figures 6–7).
    /// Where the kept angle cannot reach (the effective length changed with
    /// α), the nearest approach angle that can, in 0.5° steps up to ±45°.
    pub fn solve_keeping(
        &self,
        xy_mm: [f64; 2],
        z_mm: f64,
        gamma_deg: f64,
        elbow: Elbow,
    ) -> IkResult {
        let first = self.solve_constrained(xy_mm, z_mm, Some((gamma_deg, elbow)));
        if first.is_reachable() {
            return first;
        }
        for k in 1..=90 {
            for sign in [1.0, -1.0] {
                let r = self.solve_constrained(
                    xy_mm,
                    z_mm,
                    Some((gamma_deg + sign * 0.5 * k as f64, elbow)),
                );
                if r.is_reachable() {
                    return r;
                }
            }
        }
        self.solve(xy_mm, z_mm)
    }

    fn solve_constrained(
        &self,
        xy_mm: [f64; 2],
        z_mm: f64,
        keep: Option<(f64, Elbow)>,
    ) -> IkResult {
        let d = xy_mm[0].hypot(xy_mm[1]);
        let unreachable = |min: f64, max: f64| IkResult::Unreachable {
            distance_mm: if d.is_finite() { d } else { f64::MAX },
            min_mm: min,
            max_mm: max,
        };
        if !d.is_finite() || !z_mm.is_finite() {
            return unreachable(0.0, 0.0);
        }
        let Some(alpha) = self.alpha_for_height(z_mm) else {
            return unreachable(0.0, 0.0);
        };
        let jr = &self.joints;
        if !jr[3].contains(alpha) {
            return IkResult::JointLimited {
                excess_deg: jr[3].excess(alpha),
                joint: 4,
            };
        }
        let l = self.effective_length_mm(alpha);
        let (l1, l2) = (self.l1_mm, self.l2_mm);
        let max_reach = l1 + l2 + l;
        let min_reach = ((l1 - l2).abs() - l).max(0.0);
        if d > max_reach || d < min_reach {
            return unreachable(min_reach, max_reach);
        }
        let step = if self.gamma_step_deg > 0.0 {
            self.gamma_step_deg
        } else {
            5.0
        };
        let n = (360.0 / step).ceil() as usize;
        let mut best: Option<Solution> = None;
        let mut least_excess: Option<(f64, u8)> = None;
        // One kept approach angle, or the sweep: no allocation on this hot path.
        let count = if keep.is_some() { 1 } else { n };
        for k in 0..count {
            let g = match keep {
                Some((g, _)) => g,
                None => -180.0 + k as f64 * step,
            };
            let gr = g.to_radians();
            let wx = xy_mm[0] - l * gr.cos();
            let wy = xy_mm[1] - l * gr.sin();
            let c = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
            if !(-1.0..=1.0).contains(&c) {
                continue;
            }
            for elbow in [Elbow::Left, Elbow::Right] {
                if keep.is_some_and(|(_, e)| e != elbow) {
                    continue;
                }
                let t2 = match elbow {
                    Elbow::Left => c.acos(),
                    Elbow::Right => -c.acos(),
                };
                let t1 = wy.atan2(wx) - (l2 * t2.sin()).atan2(l1 + l2 * t2.cos());
                let t3 = gr - t1 - t2;
                let angles = [
                    wrap_near(t1.to_degrees(), jr[0].mid_deg),
                    wrap_near(t2.to_degrees(), jr[1].mid_deg),
                    wrap_near(t3.to_degrees(), jr[2].mid_deg),
                ];
                let mut worst = (0.0, 0u8);
                for (i, a) in angles.iter().enumerate() {
                    let e = jr[i].excess(*a);
                    if e > worst.0 {
                        worst = (e, i as u8 + 1);
                    }
                }
                if worst.0 > 0.0 {
                    if least_excess.is_none_or(|(e, _)| worst.0 < e) {
                        least_excess = Some(worst);
                    }
                    continue;
                }
                let cost: f64 = angles
                    .iter()
                    .zip(jr.iter())
                    .map(|(a, r)| ((a - r.mid_deg) / r.half_span()).powi(2))
                    .sum();
                if best.is_none_or(|b| cost < b.cost) {
                    best = Some(Solution {
                        joints_deg: [angles[0], angles[1], angles[2], alpha],
                        gamma_deg: g,
                        elbow,
                        effective_l_mm: l,
                        cost,
                    });
                }
            }
        }
        match (best, least_excess) {
            (Some(s), _) => IkResult::Reachable(s),
            (None, Some((excess_deg, joint))) => IkResult::JointLimited { excess_deg, joint },
            (None, None) => unreachable(min_reach, max_reach),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_inverts_solve_over_the_board() {
        let arm = ArmModel::example();
        for i in 0..8 {
            for j in 0..8 {
                let xy = [115.0 + 30.0 * i as f64, -105.0 + 30.0 * j as f64];
                for z in [18.0, 60.0, 95.0] {
                    let r = arm.solve(xy, z);
                    let s = r.solution().unwrap_or_else(|| panic!("{xy:?} {z}: {r:?}"));
                    let p = arm.forward(s.joints_deg);
                    assert!(
                        (p[0] - xy[0]).abs() < 1e-6
                            && (p[1] - xy[1]).abs() < 1e-6
                            && (p[2] - z).abs() < 1e-6
                    );
                }
            }
        }
    }

    #[test]
    fn nonsense_targets_are_results_not_panics() {
        let arm = ArmModel::example();
        assert!(matches!(
            arm.solve([f64::NAN, 0.0], 20.0),
            IkResult::Unreachable { .. }
        ));
        assert!(matches!(
            arm.solve([1e6, 0.0], 20.0),
            IkResult::Unreachable { .. }
        ));
        assert!(matches!(
            arm.solve([200.0, 0.0], 1e4),
            IkResult::Unreachable { .. }
        ));
        assert!(
            !arm.solve([0.0, 0.0], 20.0).is_reachable()
                || arm.solve([0.0, 0.0], 20.0).solution().is_some()
        );
    }

    #[test]
    fn same_square_same_pose() {
        let arm = ArmModel::example();
        let a = arm.solve([250.0, 70.0], 20.0);
        let b = arm.solve([250.0, 70.0], 20.0);
        assert_eq!(a, b);
    }
}
