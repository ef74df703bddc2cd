//! rapier3d backend: ten rigid bodies and nine revolute impulse joints on a ground half-space.
//!
//! Why impulse joints rather than a multibody: measured on the target machine with rapier3d
//! 0.36.1, a multibody tripod step cost ~120 us at 4 solver iterations (75% of it rebuilding
//! and factoring the mass matrix every substep) and ~50 us at 1 iteration, while impulse
//! joints with 8 iterations and joint warm-starting cost ~41 us and held the standing pose
//! (with rapier's default iterations they sagged). So: impulse joints, warm-started. With the
//! motors' damping integrated implicitly (a force-based velocity motor per joint) and the
//! link-inertia floor of `sim.min_link_inertia_kg_m2`, 6 substeps hold the pose with foot
//! forces steady to 0.01 N (`sim.rapier.substeps`).
//!
//! Mass properties come only from the config (colliders have zero density), so the model the
//! analysis sees and the bodies rapier integrates are the same. Motor torques are applied as
//! an exact equal-and-opposite torque pair on child and parent, reset every step. The
//! reflected rotor inertia is added to the child's principal inertia about the joint axis.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::glamx::{Quat, Vec3};
use rapier3d::na::Unit;
use rapier3d::prelude::*;

use super::{InitialState, JointDrive, PhysicsBackend, PhysicsParams, RobotState};
use crate::robot::{RobotModel, JOINTS_PER_LEG, NUM_JOINTS, NUM_LEGS, NUM_LINKS};

const GROUND: Group = Group::GROUP_1;
const PLATFORM: Group = Group::GROUP_2;
const LEG_GROUPS: [Group; NUM_LEGS] = [Group::GROUP_3, Group::GROUP_4, Group::GROUP_5];

fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vec3::new(t.x as f32, t.y as f32, t.z as f32),
        Quat::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

fn to_iso(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    let q = p.rotation;
    Isometry3::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::new_normalize(Quaternion::new(
            q.w as f64, q.x as f64, q.y as f64, q.z as f64,
        )),
    )
}

fn to_vec(v: Vec3) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

fn to_glam(v: &Vector3<f64>) -> Vec3 {
    Vec3::new(v.x as f32, v.y as f32, v.z as f32)
}

/// `a` moved into [-pi, pi] by one turn at most (enough for angles and one-step differences).
fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if a > PI {
        a - TAU
    } else if a < -PI {
        a + TAU
    } else {
        a
    }
}

/// Joint frame whose x axis is the joint axis (rapier's revolute joints turn about frame x).
fn align_x_to(axis: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), axis).unwrap_or_else(UnitQuaternion::identity)
}

struct JointInfo {
    handle: ImpulseJointHandle,
    /// Damping currently set on the joint's motor constraint (None: no motor yet).
    damping: Option<f32>,
    parent: usize,
    child: usize,
    /// Joint frame in the parent body's frame.
    frame_in_parent: Pose,
    /// Joint frame in the child body's frame.
    frame_in_child: Pose,
}

/// The rapier3d world of one tripod.
pub struct RapierBackend {
    world: PhysicsWorld,
    bodies: [RigidBodyHandle; NUM_LINKS],
    joints: Vec<JointInfo>,
    feet: [ColliderHandle; NUM_LEGS],
    /// Platform and hip colliders: touching the ground with these ends an episode.
    body_colliders: [ColliderHandle; 1 + NUM_LEGS],
    ground: ColliderHandle,
    masses: [f64; NUM_LINKS],
    shank_length: f32,
    gravity: f64,
    dt: f64,
    prev_linvel: [Vec3; NUM_LINKS],
    state: RobotState,
    model: RobotModel,
}

impl RapierBackend {
    /// Builds the world with the robot at `init`, at rest unless `init` gives a velocity.
    pub fn new(params: &PhysicsParams, init: &InitialState) -> Self {
        let model = &params.model;
        let cfg = model.config();
        let mut world = PhysicsWorld::new();
        world.gravity = Vec3::new(0.0, 0.0, -params.sim.gravity_m_per_s2 as f32);
        let ip = &mut world.integration_parameters;
        ip.dt = params.sim.physics_dt_secs as f32;
        ip.num_solver_iterations = params.sim.rapier.substeps;
        ip.num_internal_pgs_iterations = params.sim.rapier.pgs_iterations;
        ip.num_internal_stabilization_iterations = params.sim.rapier.stabilization_iterations;
        ip.warmstart_joints = true;
        // Feet move a few mm per step; recycling stale contact points (up to 5 cm by default)
        // would blur touchdown and lift-off, which is what gaits are made of.
        ip.contact_recycling = false;

        let friction = params.contact.friction_coefficient as f32;
        let restitution = params.contact.restitution as f32;
        let ground = world.colliders.insert(
            ColliderBuilder::halfspace(Unit::new_unchecked(Vec3::Z))
                .friction(friction)
                .restitution(restitution)
                .collision_groups(InteractionGroups::new(
                    GROUND,
                    Group::ALL,
                    InteractionTestMode::And,
                )),
        );

        let poses_in_base = model.link_poses_in_base(&init.joint_pos_rad);
        let linvel = to_glam(&init.linvel_in_world_m_per_s);
        let mut masses = [0.0; NUM_LINKS];
        let bodies: [RigidBodyHandle; NUM_LINKS] = std::array::from_fn(|link| {
            let li = model.link_inertial(link);
            let inertia = params.simulated_inertia_diag_kg_m2(link);
            masses[link] = li.mass_kg;
            let mprops = MassProperties::new(
                Vec3::new(
                    li.com_in_link_m[0] as f32,
                    li.com_in_link_m[1] as f32,
                    li.com_in_link_m[2] as f32,
                ),
                li.mass_kg as f32,
                Vec3::new(inertia[0] as f32, inertia[1] as f32, inertia[2] as f32),
            );
            let pose = init.world_from_base * poses_in_base[link];
            let rb = RigidBodyBuilder::dynamic()
                .pose(to_pose(&pose))
                .additional_mass_properties(mprops)
                .linvel(linvel)
                .can_sleep(false)
                .ccd_enabled(false)
                .build();
            world.bodies.insert(rb)
        });

        // Collision filtering: every robot part touches the ground; different legs (and the
        // platform) touch each other only with `self_collision`.
        let all_legs = LEG_GROUPS[0] | LEG_GROUPS[1] | LEG_GROUPS[2];
        let groups_for = |leg: Option<usize>| {
            let membership = leg.map_or(PLATFORM, |l| LEG_GROUPS[l]);
            let mut filter = GROUND;
            if cfg.self_collision {
                filter |= match leg {
                    Some(l) => (all_legs & !LEG_GROUPS[l]) | PLATFORM,
                    None => all_legs,
                };
            }
            InteractionGroups::new(membership, filter, InteractionTestMode::And)
        };
        let collider = |shape: ColliderBuilder,
                        body: usize,
                        groups: InteractionGroups,
                        world: &mut PhysicsWorld| {
            world.colliders.insert_with_parent(
                shape
                    .density(0.0)
                    .friction(friction)
                    .restitution(restitution)
                    .collision_groups(groups),
                bodies[body],
                &mut world.bodies,
            )
        };
        let half_t = (cfg.platform_thickness_m / 2.0) as f32;
        let platform_collider =
            collider(
                ColliderBuilder::cylinder(half_t, cfg.platform_radius_m as f32)
                    .rotation(Vec3::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0)),
                0,
                groups_for(None),
                &mut world,
            );
        let hw = (cfg.link_width_m / 2.0) as f32;
        let r = cfg.foot_radius_m as f32;
        let mut hips = [platform_collider; NUM_LEGS];
        let mut feet = [platform_collider; NUM_LEGS];
        let no_contact = InteractionGroups::new(Group::NONE, Group::NONE, InteractionTestMode::And);
        for leg in 0..NUM_LEGS {
            let g = if params.contact.leg_collides[leg] {
                groups_for(Some(leg))
            } else {
                no_contact
            };
            let lengths = [
                cfg.hip_length_m as f32,
                cfg.thigh_length_m as f32,
                (cfg.shank_length_m as f32 - r).max(r),
            ];
            for (k, len) in lengths.iter().enumerate() {
                let handle = collider(
                    ColliderBuilder::cuboid(len / 2.0, hw, hw).translation(Vec3::new(
                        len / 2.0,
                        0.0,
                        0.0,
                    )),
                    1 + 3 * leg + k,
                    g,
                    &mut world,
                );
                if k == 0 {
                    hips[leg] = handle;
                }
            }
            feet[leg] = collider(
                ColliderBuilder::ball(r).translation(Vec3::new(
                    cfg.shank_length_m as f32,
                    0.0,
                    0.0,
                )),
                3 + 3 * leg,
                g,
                &mut world,
            );
        }

        let mut joints = Vec::with_capacity(NUM_JOINTS);
        for leg in 0..NUM_LEGS {
            let mount = model.mount_in_base(leg);
            for j in 0..JOINTS_PER_LEG {
                let axis = RobotModel::joint_axis_in_child(j);
                let align = Isometry3::from_parts(Translation3::identity(), align_x_to(&axis));
                // Joint frame at zero angle, in parent coordinates: the child's frame at q = 0.
                let child_at_zero_in_parent = match j {
                    0 => mount,
                    1 => Isometry3::translation(cfg.hip_length_m, 0.0, 0.0),
                    _ => Isometry3::translation(cfg.thigh_length_m, 0.0, 0.0),
                };
                let parent = if j == 0 { 0 } else { 1 + 3 * leg + j - 1 };
                let child = 1 + 3 * leg + j;
                let mut info = JointInfo {
                    handle: ImpulseJointHandle::invalid(),
                    damping: None,
                    parent,
                    child,
                    frame_in_parent: to_pose(&(child_at_zero_in_parent * align)),
                    frame_in_child: to_pose(&align),
                };
                let limits = cfg.joint_limits.of_joint(j);
                let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                    .local_frame1(info.frame_in_parent)
                    .local_frame2(info.frame_in_child)
                    .limits(JointAxis::AngX, [limits[0] as f32, limits[1] as f32])
                    .contacts_enabled(false)
                    .build();
                info.handle =
                    world
                        .impulse_joints
                        .insert(bodies[parent], bodies[child], joint, true);
                joints.push(info);
            }
        }

        let mut backend = Self {
            world,
            bodies,
            joints,
            feet,
            body_colliders: [platform_collider, hips[0], hips[1], hips[2]],
            ground,
            masses,
            shank_length: cfg.shank_length_m as f32,
            gravity: params.sim.gravity_m_per_s2,
            dt: params.sim.physics_dt_secs,
            prev_linvel: [linvel; NUM_LINKS],
            state: RobotState::default(),
            model: model.clone(),
        };
        backend.read_state(false);
        backend
    }

    /// Refreshes `self.state` from the rapier sets; `after_step` enables the quantities that
    /// need a completed step (contact impulses, momentum rates).
    fn read_state(&mut self, after_step: bool) {
        let platform = &self.world.bodies[self.bodies[0]];
        let base_pose = *platform.position();
        let state = &mut self.state;
        state.world_from_base = to_iso(&base_pose);
        state.base_linvel_in_world_m_per_s =
            to_vec(platform.velocity_at_point(base_pose.translation));
        state.base_angvel_in_world_rad_per_s = to_vec(platform.angvel());

        for (j, info) in self.joints.iter().enumerate() {
            let parent = &self.world.bodies[self.bodies[info.parent]];
            let child = &self.world.bodies[self.bodies[info.child]];
            let rot1 = *parent.rotation() * info.frame_in_parent.rotation;
            let rot2 = *child.rotation() * info.frame_in_child.rotation;
            let rel = rot1.inverse() * rot2;
            let angle = wrap_angle(2.0 * (rel.x as f64).atan2(rel.w as f64));
            // Joint velocity by finite difference of the angle over the step, as an encoder-based
            // driver measures it: the bodies' relative angular velocity right after rapier's
            // step still carries position-correction residue of ~0.5 rad/s on the light links.
            state.joint_vel_rad_per_s[j] = if after_step {
                wrap_angle(angle - state.joint_pos_rad[j]) / self.dt
            } else {
                (child.angvel() - parent.angvel()).dot(rot2 * Vec3::X) as f64
            };
            state.joint_pos_rad[j] = angle;
        }

        let mut com = Vector3::zeros();
        let mut mass = 0.0;
        for link in 0..NUM_LINKS {
            let rb = &self.world.bodies[self.bodies[link]];
            state.world_from_links[link] = to_iso(rb.position());
            com += to_vec(rb.center_of_mass()) * self.masses[link];
            mass += self.masses[link];
        }
        state.com_in_world_m = com / mass;

        let base_z = base_pose.rotation * Vec3::Z;
        let narrow = &self.world.narrow_phase;
        for leg in 0..NUM_LEGS {
            let shank = &self.world.bodies[self.bodies[3 + 3 * leg]];
            let foot = shank
                .position()
                .transform_point(Vec3::new(self.shank_length, 0.0, 0.0));
            state.foot_pos_in_world_m[leg] = to_vec(foot);
            state.foot_vel_in_world_m_per_s[leg] = to_vec(shank.velocity_at_point(foot));
            let normal = if after_step {
                narrow
                    .contact_pair(self.feet[leg], self.ground)
                    .map_or(0.0, |p| p.total_impulse_magnitude() as f64)
                    / self.dt
            } else {
                0.0
            };
            state.foot_normal_force_n[leg] = normal;
            if after_step {
                // Weight cell: Newton's second law on the leg's three links gives the force the
                // platform exerts on the leg; the cell reads its opposite along the platform
                // normal. Ground friction is left out of the balance (it lies in the ground
                // plane, so it matters only as far as the platform tilts).
                let mut momentum_rate = Vec3::ZERO;
                let mut leg_mass = 0.0;
                for k in 0..JOINTS_PER_LEG {
                    let link = 1 + 3 * leg + k;
                    let rb = &self.world.bodies[self.bodies[link]];
                    momentum_rate += (rb.linvel() - self.prev_linvel[link])
                        * (self.masses[link] / self.dt) as f32;
                    leg_mass += self.masses[link];
                }
                let ground_force = Vector3::new(0.0, 0.0, normal);
                let gravity = Vector3::new(0.0, 0.0, -leg_mass * self.gravity);
                let from_platform = to_vec(momentum_rate) - gravity - ground_force;
                state.leg_load_n[leg] = -from_platform.dot(&to_vec(base_z));
            }
        }
        state.body_ground_contact = after_step
            && self.body_colliders.iter().any(|c| {
                narrow
                    .contact_pair(*c, self.ground)
                    .is_some_and(|p| p.total_impulse_magnitude() > 1e-6)
            });
        for link in 0..NUM_LINKS {
            self.prev_linvel[link] = self.world.bodies[self.bodies[link]].linvel();
        }
    }

    /// The model the world was built from.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }
}

impl PhysicsBackend for RapierBackend {
    fn step(&mut self, drive: &JointDrive, base_impulse_ns: Option<Vector3<f64>>) {
        for h in &self.bodies {
            self.world.bodies[*h].reset_torques(false);
        }
        for (j, info) in self.joints.iter_mut().enumerate() {
            // The viscous part goes to a force-based velocity motor (target 0) on the joint's
            // free axis: rapier solves it as a soft constraint, i.e. implicitly. A zero
            // coefficient cannot be expressed (it would lock the joint), so a motor is created
            // on first use and idles at a negligible 1e-9 N m s/rad.
            let damping = drive.damping_nm_s_per_rad[j] as f32;
            if damping > 0.0 || info.damping.is_some() {
                let damping = damping.max(1e-9);
                if info.damping != Some(damping) {
                    if let Some(joint) = self.world.impulse_joints.get_mut(info.handle, false) {
                        joint
                            .data
                            .set_motor_model(JointAxis::AngX, MotorModel::ForceBased);
                        joint
                            .data
                            .set_motor(JointAxis::AngX, 0.0, 0.0, 0.0, damping);
                    }
                    info.damping = Some(damping);
                }
            }
            let child_rot = *self.world.bodies[self.bodies[info.child]].rotation();
            let axis = child_rot * info.frame_in_child.rotation * Vec3::X;
            let torque = axis * drive.torque_nm[j] as f32;
            self.world.bodies[self.bodies[info.child]].add_torque(torque, true);
            self.world.bodies[self.bodies[info.parent]].add_torque(-torque, true);
        }
        if let Some(impulse) = base_impulse_ns {
            self.world.bodies[self.bodies[0]].apply_impulse(to_glam(&impulse), true);
            self.prev_linvel[0] = self.world.bodies[self.bodies[0]].linvel();
        }
        self.world.step();
        self.state.time_secs += self.dt;
        self.read_state(true);
    }

    fn state(&self) -> &RobotState {
        &self.state
    }
}
