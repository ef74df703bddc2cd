//! Observation layout and building, shared by the simulation and (later) the real robot:
//! both produce [`SensorReadings`], and only readings, the last action, estimates made from
//! readings alone ([`crate::odometry`]) and the task's command enter the observation. Nothing
//! privileged (true height, true velocity) does.

use serde::Serialize;

use crate::odometry::LegOdometry;
use crate::robot::{NUM_JOINTS, NUM_LEGS};
use crate::sensors::SensorReadings;
use crate::task::{TaskKind, TaskState};

/// One named block of the flat observation vector.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct ObservationBlock {
    /// Block name.
    pub name: &'static str,
    /// Index of its first entry.
    pub offset: usize,
    /// Number of entries.
    pub size: usize,
    /// Unit of its entries.
    pub unit: &'static str,
}

/// The observation's blocks, derived from the task (never hard-coded elsewhere).
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct ObservationLayout {
    /// Blocks in order; offsets are contiguous.
    pub blocks: Vec<ObservationBlock>,
    /// Total length.
    pub dim: usize,
}

impl ObservationLayout {
    /// The layout for a task.
    pub fn for_task(kind: TaskKind) -> Self {
        let mut blocks = Vec::new();
        let mut offset = 0;
        let mut push = |name, size, unit| {
            blocks.push(ObservationBlock {
                name,
                offset,
                size,
                unit,
            });
            offset += size;
        };
        push("joint_pos_from_nominal", NUM_JOINTS, "rad");
        push("joint_vel", NUM_JOINTS, "rad/s");
        push("imu_gravity_in_base", 3, "1 (unit vector)");
        push("imu_angvel_in_base", 3, "rad/s");
        push("leg_load", NUM_LEGS, "N");
        push("foot_contact", NUM_LEGS, "1 (0 or 1)");
        push("last_action", NUM_JOINTS, "1 (action space)");
        if kind.task().leg_odometry() {
            push(
                "leg_odometry_velocity",
                3,
                "m/s, m/s, rad/s (heading frame: forward, lateral, yaw rate; low-passed)",
            );
        }
        if let Some((name, size, unit)) = kind.command_block() {
            push(name, size, unit);
        }
        Self {
            blocks,
            dim: offset,
        }
    }

    /// The block called `name`.
    pub fn block(&self, name: &str) -> Option<&ObservationBlock> {
        self.blocks.iter().find(|b| b.name == name)
    }
}

/// Writes the observation for `readings` into `out` (length `layout.dim`, block order of
/// [`ObservationLayout::for_task`]); `odometry` is the estimator the caller advanced with
/// these readings (read only by tasks that observe it).
pub fn build_observation(
    kind: TaskKind,
    readings: &SensorReadings,
    nominal_pose_rad: [f64; 3],
    last_action: &[f32; NUM_JOINTS],
    odometry: Option<&LegOdometry>,
    task: &TaskState,
    out: &mut [f32],
) {
    debug_assert_eq!(odometry.is_some(), kind.task().leg_odometry());
    let mut i = 0;
    let mut put = |v: f64| {
        out[i] = v as f32;
        i += 1;
    };
    for j in 0..NUM_JOINTS {
        put(readings.joint_pos_rad[j] - nominal_pose_rad[j % 3]);
    }
    readings.joint_vel_rad_per_s.iter().for_each(|v| put(*v));
    readings.imu_gravity_in_base.iter().for_each(|v| put(*v));
    readings
        .imu_angvel_in_base_rad_per_s
        .iter()
        .for_each(|v| put(*v));
    readings.leg_load_n.iter().for_each(|v| put(*v));
    readings
        .foot_contact
        .iter()
        .for_each(|c| put(if *c { 1.0 } else { 0.0 }));
    last_action.iter().for_each(|a| put(*a as f64));
    if let Some(odometry) = odometry {
        odometry.velocity().iter().for_each(|v| put(*v));
    }
    kind.task().write_observation(task, &mut out[i..]);
}
