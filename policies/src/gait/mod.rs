//! Scripted gaits: the thesis's motions as controllers that produce the env's actions, so
//! they stand in for a policy anywhere one is accepted (the policy specs
//! `shift-and-lift` and `kick-and-swing`, `tripod_gym.gaits`). They are the baseline a learned gait has to beat.
//!
//! Both gaits move one leg at a time (the only static-to-dynamic gaits a tripod has, thesis
//! section 3.2.4), in the order a, b, c, then a, c, b (mirror images, so the sideways drift a
//! fixed a, b, c order builds up cancels in part: measured 0.13 -> 0.09 m in 10 s). One pass
//! over the three legs is a *cycle*. Every foot target is turned into joint angles by the
//! closed-form inverse kinematics of [`tripod_env::analysis::kinematics`], then into position-mode
//! actions around the nominal pose. The plan is made in the frame the robot was reset in and
//! does not read the robot's state (open loop, as the thesis's motion generator is); with
//! `follow_command` it reads the walk task's velocity command from the observation.
//!
//! # Footsteps and the repositioning types (fig. 3.10)
//!
//! Each cycle moves the body by a planar displacement (forward, lateral, turn) in its own
//! frame: the configured step or, with `follow_command`, the command times the cycle's
//! duration, clamped to `max_step_length_m` and `max_turn_step_rad` (the legs' reach). Each
//! swing puts its foot where the nominal stance of the cycle's goal pose has it, so a cycle
//! ends in the nominal stance again. The platform's pose during a three-leg stance is the
//! one that fits the feet best (their centroid, and the least-squares rotation onto the
//! nominal footprint), so the body follows its feet.
//!
//! The thesis's fig. 3.10 sketches four ways to reposition the swing leg; its text says D
//! "places one leg between the two stance legs", that B and C are "closely related" to A
//! and lead to a roll torque from the swing leg, and that D is the special case where the
//! centre of mass passes the support line. We read them (the figure itself is not in our
//! copy) by the direction of the step relative to the two stance feet's support line, see
//! [`Repositioning::classify`]: **A** away from the line (the leading leg stepping out),
//! **B** / **C** along it, counter-clockwise / clockwise about the support triangle (rolling
//! the swing leg sideways), **D** towards and possibly across it (between the stance legs).
//! A walk is a composition of them: straight ahead is A, C, B (legs a, b, c), backwards is
//! D, B, C, turning on the spot is B, B, B (counter-clockwise) or C, C, C, and any command
//! mixes them. Every swing's type is counted ([`ScriptedGait::repositioning_counts`]).
//!
//! # The two gaits
//!
//! [`GaitKind::ShiftAndLift`] is the thesis's "move the centre of pressure towards the
//! support line, then reposition the free leg" (section 3.2.1): with all feet planted the
//! platform moves (minimum-jerk, `shift_secs`) from the feet's centroid a fraction
//! `shift_fraction` of the way towards the midpoint of the two stance feet, then the free
//! foot swings (`swing_secs`, half-sine lift, minimum-jerk step). A full shift (fraction 1)
//! is out of reach for this robot's legs and mass distribution, as the thesis found (the
//! whole-robot centre of mass moves only ~0.74x the platform's shift, and hip yaw binds);
//! with a partial shift the robot tips briefly towards the swinging leg and the landing
//! catches it, so the swing must be fast (the default 0.16 s).
//!
//! [`GaitKind::KickAndSwing`] is the gait the literature prefers for tripods (thesis
//! sections 3.2.4 and 5; its refs. 12, 17 and 23): rather than moving the centre of pressure
//! onto the support line, the swing leg first *kicks* (`kick_secs`): it extends while its
//! foot is planted and rolls the robot about the stance feet's line towards that line, so
//! that after lift-off the two-leg stance rises, stops short of the support line and falls
//! back, giving the swing leg the whole rise and fall (`swing_secs`) to reposition. The kick
//! is planned with the two-leg pendulum of [`tripod_env::analysis::pendulum::two_leg_stance`]
//! built from the robot's real mass distribution (the thesis's eqs. 3.94-3.96, which need
//! the kick's angular velocity `phi'_0 = -w phi_0 tanh(w T / 2)` in the small-angle case; we
//! solve the nonlinear pendulum for it by bisection): the angular velocity that brings the
//! pendulum back to its three-leg angle `phi_0` exactly at touchdown. Its planned roll is
//! fed forward into the stance legs' inverse kinematics (the body rotates about the stance
//! feet's line); the swing foot leaves the roll behind over the first 30% of the swing and is
//! then placed relative to the level body, so its clearance does not depend on how well the
//! real roll follows the plan. It does not follow it fully: servo lag and the knee's action
//! range make the real kick ~30% weaker than planned (measured), so the robot lands early.
//! A partial shift makes up for it (`shift_fraction` 0.3 by default; with none the robot
//! drags its feet and covers half the distance, measured 0.16 against 0.32 m in 10 s), the
//! thesis's "constraint on the kicking force ... for a model deviating from the simple
//! model". The kick is planned once per leg for the straight-ahead pose (turning changes the
//! pose a little; the plan does not re-solve for it).

mod config;
mod kick;
mod plan;
mod repositioning;

use std::f64::consts::PI;

use nalgebra::{
    Isometry3, Point3, Rotation2, Translation3, Unit, UnitQuaternion, Vector2, Vector3,
};
use tripod_env::action::ActionMap;
use tripod_env::analysis::kinematics::{KneeBranch, LegGeometry};
use tripod_env::analysis::pendulum::two_leg_stance;
use tripod_env::motor::ControlMode;
use tripod_env::observation::ObservationLayout;
use tripod_env::robot::{RobotModel, NUM_JOINTS, NUM_LEGS, NUM_LINKS};
use tripod_env::{EnvConfig, Error, Result};

pub use config::{GaitConfig, GaitKind};
use kick::{KickPlan, SWING_ROLL_RELEASE};
use plan::{centroid, level_pose, min_jerk, Phase, Pose2, ORDER};
pub use repositioning::Repositioning;
use repositioning::MIN_STEP_M;

/// A scripted gait (see the module docs). One instance per env; call
/// [`ScriptedGait::reset`] whenever that env resets and [`ScriptedGait::act`] once per step.
#[derive(Clone, Debug)]
pub struct ScriptedGait {
    cfg: GaitConfig,
    model: RobotModel,
    geometry: LegGeometry,
    nominal: [f64; 3],
    action_map: ActionMap,
    control_dt_secs: f64,
    /// Base height above the foot centres at the nominal pose, m.
    standing_height_m: f64,
    /// Where the walk task's command sits in the observation.
    command_offset: Option<usize>,
    /// The nominal stance's feet in the base frame (horizontal).
    nominal_feet: [Vector2<f64>; NUM_LEGS],
    /// Per swing leg (kick-and-swing only).
    kicks: Option<[KickPlan; NUM_LEGS]>,
    // The plan, in the reset frame (x, y horizontal; the foot centres on z = 0).
    feet: [Vector2<f64>; NUM_LEGS],
    body: Pose2,
    height_m: f64,
    /// Planned roll about the stance feet's line, positive towards the swing leg, rad.
    roll_rad: f64,
    cycle_goal: Pose2,
    phase: Phase,
    phase_secs: f64,
    leg: usize,
    order_index: usize,
    body_from: Pose2,
    body_to: Pose2,
    foot_from: Vector2<f64>,
    foot_to: Vector2<f64>,
    /// Whether this swing moves its foot (a standing command moves none).
    stepping: bool,
    last_repositioning: Option<Repositioning>,
    repositioning_counts: [u64; 4],
    unreachable_targets: u64,
}

impl ScriptedGait {
    /// A gait for envs made with `env` (position control mode required).
    pub fn new(env: &EnvConfig, cfg: GaitConfig) -> Result<Self> {
        env.validate()?;
        cfg.validate()?;
        if env.motor.mode != ControlMode::Position {
            return Err(Error::invalid(
                "motor.mode",
                format!("{:?}", env.motor.mode).to_lowercase(),
                "the scripted gaits command joint positions: use position",
            ));
        }
        let model = RobotModel::new(&env.robot);
        let geometry = LegGeometry::of(&env.robot);
        let nominal = env.robot.nominal_pose_rad;
        let standing_height_m = -geometry.foot_pos(nominal).z;
        let nominal_feet = std::array::from_fn(|leg| {
            let p = model.foot_pos_in_base(leg, nominal);
            Vector2::new(p.x, p.y)
        });
        let command_offset = if cfg.follow_command {
            ObservationLayout::for_task(env.task.kind)
                .block("command")
                .map(|b| b.offset)
        } else {
            None
        };
        let mut g = Self {
            cfg,
            model,
            geometry,
            nominal,
            action_map: ActionMap::of(env),
            control_dt_secs: env.sim.control_dt_secs(),
            standing_height_m,
            command_offset,
            nominal_feet,
            kicks: None,
            feet: nominal_feet,
            body: Pose2::IDENTITY,
            height_m: standing_height_m,
            roll_rad: 0.0,
            cycle_goal: Pose2::IDENTITY,
            phase: Phase::Lower,
            phase_secs: 0.0,
            leg: 0,
            order_index: 0,
            body_from: Pose2::IDENTITY,
            body_to: Pose2::IDENTITY,
            foot_from: Vector2::zeros(),
            foot_to: Vector2::zeros(),
            stepping: true,
            last_repositioning: None,
            repositioning_counts: [0; 4],
            unreachable_targets: 0,
        };
        if g.cfg.kick_secs > 0.0 {
            g.kicks = Some(g.plan_kicks(env.sim.gravity_m_per_s2));
        }
        g.reset();
        Ok(g)
    }

    /// A gait by name (`shift-and-lift`, `kick-and-swing`) with its defaults.
    pub fn by_name(env: &EnvConfig, name: &str) -> Result<Self> {
        let kind = GaitKind::from_name(name)
            .ok_or_else(|| Error::invalid("gait", name, "one of shift-and-lift, kick-and-swing"))?;
        Self::new(env, GaitConfig::for_kind(kind))
    }

    /// The gait's parameters.
    pub fn config(&self) -> &GaitConfig {
        &self.cfg
    }

    /// Plans each leg's kick in the straight-ahead pose it swings from: lowered, level, the
    /// platform shifted as configured, the feet in the nominal stance.
    fn plan_kicks(&self, gravity_m_per_s2: f64) -> [KickPlan; NUM_LEGS] {
        let height = self.standing_height_m - self.cfg.lower_m;
        std::array::from_fn(|leg| {
            let nominal_centroid = centroid(&self.nominal_feet);
            let stance_mid = (0..NUM_LEGS)
                .filter(|&l| l != leg)
                .map(|l| self.nominal_feet[l])
                .sum::<Vector2<f64>>()
                / 2.0;
            let body = Pose2 {
                xy: self.cfg.shift_fraction * (stance_mid - nominal_centroid),
                yaw: 0.0,
            };
            let world_from_base = level_pose(body, height);
            let feet = self.nominal_feet.map(|f| Point3::new(f.x, f.y, 0.0));
            let (q, _) = self.ik(&world_from_base, &feet);
            let (pendulum, phi0) = two_leg_stance(
                &self.model,
                &q,
                leg,
                gravity_m_per_s2,
                &[[0.0; 3]; NUM_LINKS],
            );
            KickPlan::solve(&pendulum, phi0, self.cfg.kick_secs, self.cfg.swing_secs)
        })
    }

    /// The planned angular velocity about the stance feet's line at each leg's lift-off,
    /// rad/s (kick-and-swing; negative: towards the line); `None` without a kick.
    pub fn planned_kick_rates_rad_per_s(&self) -> Option<[f64; NUM_LEGS]> {
        self.kicks
            .as_ref()
            .map(|k| std::array::from_fn(|leg| k[leg].rate_rad_per_s))
    }

    /// Restarts the plan from the reset pose (robot at the origin, nominal pose).
    pub fn reset(&mut self) {
        self.feet = self.nominal_feet;
        self.body = Pose2::IDENTITY;
        self.cycle_goal = Pose2::IDENTITY;
        self.height_m = self.standing_height_m;
        self.roll_rad = 0.0;
        self.phase = Phase::Lower;
        self.phase_secs = 0.0;
        self.order_index = 0;
        self.leg = ORDER[0];
        self.last_repositioning = None;
        self.repositioning_counts = [0; 4];
    }

    /// This cycle's body displacement (in the body frame at the cycle's start).
    fn cycle_step(&self, obs: Option<&[f32]>) -> Pose2 {
        let c = &self.cfg;
        let command = self
            .command_offset
            .and_then(|o| obs.and_then(|obs| obs.get(o..o + 3)));
        let (xy, yaw) = match command {
            Some(cmd) if cmd.iter().all(|v| v.is_finite()) => {
                // Constant body-frame velocity v and yaw rate w over the cycle T: the body
                // moves along an arc, whose chord is v T sinc(w T / 2) turned by w T / 2.
                let t = self.cycle_secs();
                let yaw = f64::from(cmd[2]) * t;
                let half = 0.5 * yaw;
                let sinc = if half.abs() < 1e-9 {
                    1.0
                } else {
                    half.sin() / half
                };
                let v = Vector2::new(f64::from(cmd[0]), f64::from(cmd[1]));
                (Rotation2::new(half) * v * (t * sinc), yaw)
            }
            _ => (
                c.step_length_m * Vector2::new(c.heading_rad.cos(), c.heading_rad.sin()),
                c.turn_step_rad,
            ),
        };
        let scale = if xy.norm() > c.max_step_length_m {
            c.max_step_length_m / xy.norm()
        } else {
            1.0
        };
        Pose2 {
            xy: xy * scale,
            yaw: yaw.clamp(-c.max_turn_step_rad, c.max_turn_step_rad),
        }
    }

    fn stance_legs(&self) -> [usize; 2] {
        let mut it = (0..NUM_LEGS).filter(|&l| l != self.leg);
        [it.next().unwrap_or(0), it.next().unwrap_or(0)]
    }

    /// The body pose that fits the feet best: their centroid and the least-squares rotation
    /// of the nominal footprint onto them (unwrapped near the current yaw).
    fn fitted_body(&self) -> Pose2 {
        let feet_centroid = centroid(&self.feet);
        let nominal_centroid = centroid(&self.nominal_feet);
        let rot = Rotation2::new(self.body.yaw);
        let (mut cross, mut dot) = (0.0, 0.0);
        for leg in 0..NUM_LEGS {
            let n = rot * (self.nominal_feet[leg] - nominal_centroid);
            let f = self.feet[leg] - feet_centroid;
            cross += n.perp(&f);
            dot += n.dot(&f);
        }
        let yaw = self.body.yaw + cross.atan2(dot);
        // The footprint need not be centred on the base (mount angles are configurable).
        Pose2 {
            xy: feet_centroid - Rotation2::new(yaw) * nominal_centroid,
            yaw,
        }
    }

    fn start_shift(&mut self, obs: Option<&[f32]>) {
        self.phase = Phase::Shift;
        self.phase_secs = 0.0;
        self.roll_rad = 0.0;
        if self.order_index.is_multiple_of(NUM_LEGS) {
            // A new cycle: its goal is the last one's moved by this cycle's step.
            self.cycle_goal = self.cycle_goal.then(self.cycle_step(obs));
        }
        self.body_from = self.body;
        self.foot_from = self.feet[self.leg];
        self.foot_to = self.cycle_goal.apply(self.nominal_feet[self.leg]);
        // A foot already where it should be (a standing command) is not lifted: the robot
        // then stands still, recentring over its feet, instead of stepping in place.
        self.stepping = (self.foot_to - self.foot_from).norm() >= MIN_STEP_M;
        let fitted = self.fitted_body();
        let [s0, s1] = self.stance_legs();
        let stance_mid = (self.feet[s0] + self.feet[s1]) / 2.0;
        let fraction = if self.stepping {
            self.cfg.shift_fraction
        } else {
            0.0
        };
        self.body_to = Pose2 {
            xy: fitted.xy + fraction * (stance_mid - centroid(&self.feet)),
            yaw: fitted.yaw,
        };
    }

    fn start_swing(&mut self) {
        self.phase = Phase::Swing;
        self.phase_secs = 0.0;
        let [s0, s1] = self.stance_legs();
        self.last_repositioning =
            Repositioning::classify([self.feet[s0], self.feet[s1]], self.foot_from, self.foot_to);
        if let Some(r) = self.last_repositioning {
            self.repositioning_counts[r as usize] += 1;
        }
    }

    /// Which leg swings next (or now), and the phase's name (`lower`, `shift`, `kick`,
    /// `swing`).
    pub fn state(&self) -> (usize, &'static str) {
        let name = match self.phase {
            Phase::Lower => "lower",
            Phase::Shift => "shift",
            Phase::Kick => "kick",
            Phase::Swing => "swing",
        };
        (self.leg, name)
    }

    /// The type of the current or last swing's repositioning (`None` before the first or
    /// for a step shorter than 1 mm).
    pub fn last_repositioning(&self) -> Option<Repositioning> {
        self.last_repositioning
    }

    /// How many swings since the reset were of each type, in the order A, B, C, D.
    pub fn repositioning_counts(&self) -> [u64; 4] {
        self.repositioning_counts
    }

    /// The planned body pose now: level at the planned height and yaw, rolled about the
    /// stance feet's line by `roll_rad`.
    fn world_from_base(&self, roll_rad: f64) -> Isometry3<f64> {
        let level = level_pose(self.body, self.height_m);
        if roll_rad == 0.0 {
            return level;
        }
        let [s0, s1] = self.stance_legs();
        let (b, c) = (self.feet[s0], self.feet[s1]);
        let line = (c - b).normalize();
        let mut towards_swing = Vector2::new(-line.y, line.x);
        if towards_swing.dot(&(self.foot_from - b)) < 0.0 {
            towards_swing = -towards_swing;
        }
        // Rotating by +roll about z x n moves points on the swing side (+n) down.
        let axis = Unit::new_normalize(Vector3::z().cross(&Vector3::new(
            towards_swing.x,
            towards_swing.y,
            0.0,
        )));
        let pivot = Vector3::new(b.x, b.y, 0.0);
        let roll = Isometry3::from_parts(
            Translation3::from(pivot),
            UnitQuaternion::from_axis_angle(&axis, roll_rad),
        ) * Translation3::from(-pivot);
        roll * level
    }

    /// Joint angles putting the feet (reset frame) where asked with the body at
    /// `world_from_base`, and how many legs' targets were out of reach (clamped to it).
    fn ik(
        &self,
        world_from_base: &Isometry3<f64>,
        feet: &[Point3<f64>; NUM_LEGS],
    ) -> ([f64; NUM_JOINTS], u64) {
        let mut q = [0.0; NUM_JOINTS];
        let mut unreachable = 0;
        for leg in 0..NUM_LEGS {
            let (ql, reached) = self.ik_leg(world_from_base, leg, &feet[leg]);
            unreachable += u64::from(!reached);
            q[3 * leg..3 * leg + 3].copy_from_slice(&ql);
        }
        (q, unreachable)
    }

    /// One leg's joint angles for its foot at `foot` (reset frame), and whether the target
    /// was within reach (else the leg is stretched towards it).
    fn ik_leg(
        &self,
        world_from_base: &Isometry3<f64>,
        leg: usize,
        foot: &Point3<f64>,
    ) -> ([f64; 3], bool) {
        let in_base = world_from_base.inverse_transform_point(foot);
        let in_mount: Vector3<f64> = (self.model.mount_in_base(leg).inverse() * in_base).coords;
        match self.geometry.inverse(in_mount, KneeBranch::Down, None) {
            Ok(ql) => (ql, true),
            Err(_) => (self.reachable_towards(in_mount), false),
        }
    }

    /// The leg stretched (or folded) as far as it goes towards `target` (mount frame): the
    /// nearest reachable point on the line from the pitch axis to the target.
    fn reachable_towards(&self, target: Vector3<f64>) -> [f64; 3] {
        let g = &self.geometry;
        let horizontal = target.x.hypot(target.y).max(1e-9);
        let (rho, depth) = (horizontal - g.d1, -target.z);
        let dist = rho.hypot(depth).max(1e-9);
        let reach = dist.clamp((g.d2 - g.d3).abs() + 1e-9, g.d2 + g.d3 - 1e-9) / dist;
        let radial = Vector2::new(target.x, target.y) / horizontal * (g.d1 + rho * reach);
        let clamped = Vector3::new(radial.x, radial.y, -depth * reach);
        g.inverse(clamped, KneeBranch::Down, None)
            .unwrap_or(self.nominal)
    }

    /// How many leg targets since construction (counted per control step and leg) lay out
    /// of the leg's reach and were clamped
    /// to it (a sign of a step or lift too large for the legs).
    pub fn unreachable_targets(&self) -> u64 {
        self.unreachable_targets
    }

    /// The joint-angle targets for the plan at its current time, rad.
    pub fn joint_targets_rad(&self) -> [f64; NUM_JOINTS] {
        self.targets_and_unreachable().0
    }

    fn targets_and_unreachable(&self) -> ([f64; NUM_JOINTS], u64) {
        let mut feet = self.feet.map(|f| Point3::new(f.x, f.y, 0.0));
        let body = self.world_from_base(self.roll_rad);
        let mut swing_body = body;
        if self.phase == Phase::Swing && self.stepping {
            let s = (self.phase_secs / self.cfg.swing_secs).clamp(0.0, 1.0);
            feet[self.leg].z = self.cfg.lift_height_m * (PI * s).sin();
            // The swing foot leaves the planned roll behind over the first 30% of the swing
            // and is then placed relative to the level body: the real roll lags the plan
            // (servo lag, a weaker kick), and in the body frame the clearance does not
            // depend on it; the foot comes down as the body rolls back to level.
            swing_body =
                self.world_from_base(self.roll_rad * (1.0 - min_jerk(s / SWING_ROLL_RELEASE)));
        }
        let mut q = [0.0; NUM_JOINTS];
        let mut unreachable = 0;
        for leg in 0..NUM_LEGS {
            let pose = if leg == self.leg { &swing_body } else { &body };
            let (ql, reached) = self.ik_leg(pose, leg, &feet[leg]);
            unreachable += u64::from(!reached);
            q[3 * leg..3 * leg + 3].copy_from_slice(&ql);
        }
        (q, unreachable)
    }

    /// The action for the next control step (position targets around the nominal pose,
    /// scaled to [-1, 1]); advances the plan by one control period. `obs` is the env's
    /// current observation: the gait reads the walk command from it at the start of each
    /// cycle (with `follow_command`); without it the configured step is used.
    pub fn act(&mut self, obs: Option<&[f32]>) -> [f32; NUM_JOINTS] {
        self.advance(self.control_dt_secs, obs);
        let (q, unreachable) = self.targets_and_unreachable();
        self.unreachable_targets += unreachable;
        self.action_map.action_for_targets(&q)
    }

    fn advance(&mut self, dt: f64, obs: Option<&[f32]>) {
        self.phase_secs += dt;
        let c = &self.cfg;
        match self.phase {
            Phase::Lower => {
                let s = min_jerk(self.phase_secs / c.settle_secs);
                self.height_m = self.standing_height_m - c.lower_m * s;
                if self.phase_secs >= c.settle_secs {
                    self.start_shift(obs);
                }
            }
            Phase::Shift => {
                let s = min_jerk(self.phase_secs / c.shift_secs);
                self.body = Pose2 {
                    xy: self.body_from.xy + (self.body_to.xy - self.body_from.xy) * s,
                    yaw: self.body_from.yaw + (self.body_to.yaw - self.body_from.yaw) * s,
                };
                if self.phase_secs >= c.shift_secs {
                    self.body = self.body_to;
                    if self.kicks.is_some() && self.stepping {
                        self.phase = Phase::Kick;
                        self.phase_secs = 0.0;
                    } else {
                        self.start_swing();
                    }
                }
            }
            Phase::Kick => {
                if let Some(k) = &self.kicks {
                    self.roll_rad = k[self.leg].roll_in_kick(self.phase_secs, c.kick_secs);
                }
                if self.phase_secs >= c.kick_secs {
                    self.start_swing();
                }
            }
            Phase::Swing => {
                let s = min_jerk(self.phase_secs / c.swing_secs);
                self.feet[self.leg] = self.foot_from + (self.foot_to - self.foot_from) * s;
                if let (Some(k), true) = (&self.kicks, self.stepping) {
                    self.roll_rad = k[self.leg].roll_in_swing(self.phase_secs);
                }
                if self.phase_secs >= c.swing_secs {
                    self.feet[self.leg] = self.foot_to;
                    self.order_index = (self.order_index + 1) % ORDER.len();
                    self.leg = ORDER[self.order_index];
                    self.start_shift(obs);
                }
            }
        }
    }

    /// Planned walking speed once under way with the configured step (no command), m/s.
    pub fn planned_speed_m_per_s(&self) -> f64 {
        self.cfg.step_length_m / self.cycle_secs()
    }

    /// Duration of a cycle as executed, s: each phase lasts whole control periods, the
    /// first at which its clock reaches its configured duration (so a 0.25 s swing at 50 Hz
    /// takes 0.26 s); the walk command is scaled by this.
    pub fn cycle_secs(&self) -> f64 {
        let c = &self.cfg;
        let kick = if c.kick_secs > 0.0 {
            self.phase_duration_secs(c.kick_secs)
        } else {
            0.0
        };
        NUM_LEGS as f64
            * (self.phase_duration_secs(c.shift_secs)
                + kick
                + self.phase_duration_secs(c.swing_secs))
    }

    /// How long a phase of `secs` runs: the clock advanced exactly as in `advance`.
    fn phase_duration_secs(&self, secs: f64) -> f64 {
        let mut clock = 0.0;
        let mut steps = 0u32;
        loop {
            clock += self.control_dt_secs;
            steps += 1;
            if clock >= secs {
                return f64::from(steps) * self.control_dt_secs;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tripod_env::analysis::pendulum::{small_angle_phi, RollingPendulum};
    use tripod_env::task::TaskKind;

    fn walk_env() -> EnvConfig {
        let mut env = EnvConfig::default();
        env.task.kind = TaskKind::Walk;
        env
    }

    #[test]
    fn targets_start_at_the_nominal_pose_and_stay_within_the_joint_limits() {
        let env = EnvConfig::default();
        for kind in GaitKind::ALL {
            let mut g = ScriptedGait::new(&env, GaitConfig::for_kind(kind)).unwrap();
            let q0 = g.joint_targets_rad();
            for (j, qj) in q0.iter().enumerate() {
                assert!(
                    (qj - env.robot.nominal_pose_rad[j % 3]).abs() < 1e-9,
                    "{kind:?} joint {j}"
                );
            }
            let mut seen_swing = [false; NUM_LEGS];
            for _ in 0..500 {
                let a = g.act(None);
                assert!(a.iter().all(|x| x.is_finite() && x.abs() <= 1.0));
                let q = g.joint_targets_rad();
                for (j, qj) in q.iter().enumerate() {
                    let [lo, hi] = env.robot.joint_limits.of_joint(j % 3);
                    assert!(
                        (lo..=hi).contains(qj),
                        "{kind:?} joint {j} at {qj} outside [{lo}, {hi}]"
                    );
                }
                let (leg, phase) = g.state();
                if phase == "swing" {
                    seen_swing[leg] = true;
                }
            }
            assert_eq!(
                seen_swing, [true; NUM_LEGS],
                "{kind:?}: every leg swings in 10 s"
            );
        }
    }

    #[test]
    fn bad_parameters_and_modes_are_refused() {
        let env = EnvConfig::default();
        let bad = GaitConfig {
            shift_fraction: 1.5,
            ..Default::default()
        };
        assert!(ScriptedGait::new(&env, bad).is_err());
        let mut torque = EnvConfig::default();
        torque.motor.mode = ControlMode::Torque;
        assert!(ScriptedGait::new(&torque, GaitConfig::default()).is_err());
        assert!(ScriptedGait::by_name(&env, "moonwalk").is_err());
        assert!(GaitConfig::from_toml_str(GaitKind::ShiftAndLift, "no_such = 1").is_err());
        assert!(GaitConfig::from_toml_str(GaitKind::ShiftAndLift, "kind = \"hop\"").is_err());
        assert!(GaitConfig::from_toml_str(GaitKind::ShiftAndLift, "kick_secs = -1.0").is_err());
    }

    #[test]
    fn overrides_apply_over_the_chosen_gaits_defaults() {
        let k = GaitConfig::from_toml_str(GaitKind::KickAndSwing, "step_length_m = 0.05").unwrap();
        assert_eq!(k.kind, GaitKind::KickAndSwing);
        assert_eq!(k.step_length_m, 0.05);
        assert_eq!(k.kick_secs, GaitConfig::kick_and_swing().kick_secs);
        let by_key =
            GaitConfig::from_toml_str(GaitKind::ShiftAndLift, "kind = \"kick-and-swing\"").unwrap();
        assert_eq!(by_key, GaitConfig::kick_and_swing());
    }

    #[test]
    fn repositioning_types_follow_the_step_direction() {
        // Stance feet on the y axis, swing foot at +x: out is A, in is D, +y is
        // counter-clockwise about the triangle (B), -y clockwise (C).
        let stance = [Vector2::new(0.0, -1.0), Vector2::new(0.0, 1.0)];
        let from = Vector2::new(1.0, 0.0);
        let class =
            |dx: f64, dy: f64| Repositioning::classify(stance, from, from + Vector2::new(dx, dy));
        assert_eq!(class(0.1, 0.02), Some(Repositioning::A));
        assert_eq!(class(-0.1, 0.02), Some(Repositioning::D));
        assert_eq!(class(0.02, 0.1), Some(Repositioning::B));
        assert_eq!(class(0.02, -0.1), Some(Repositioning::C));
        assert_eq!(class(0.0, 0.0005), None);
    }

    /// Runs `cycles` full cycles open loop and returns the counts of each type.
    fn counts_after(cfg: GaitConfig, cycles: usize, obs: Option<&[f32]>) -> [u64; 4] {
        let env = walk_env();
        let mut g = ScriptedGait::new(&env, cfg).unwrap();
        let steps = ((g.cfg.settle_secs + cycles as f64 * g.cycle_secs()) / g.control_dt_secs)
            .ceil() as usize;
        for _ in 0..steps {
            g.act(obs);
        }
        g.repositioning_counts()
    }

    #[test]
    fn walks_compose_the_repositioning_types() {
        let [a, b, c, d] = counts_after(GaitConfig::default(), 2, None);
        // Straight ahead: leg a steps out (A), b and c along their support lines (C, B).
        assert_eq!((a, b, c, d), (2, 2, 2, 0));
        let back = GaitConfig {
            heading_rad: PI,
            ..Default::default()
        };
        let [a, b, c, d] = counts_after(back, 2, None);
        // Backwards: a steps between b and c (D), b and c along their lines (B, C).
        assert_eq!((a, b, c, d), (0, 2, 2, 2));
        let turn = GaitConfig {
            step_length_m: 0.0,
            turn_step_rad: 0.2,
            ..Default::default()
        };
        let [a, b, c, d] = counts_after(turn, 2, None);
        assert_eq!(
            (a, b, c, d),
            (0, 6, 0, 0),
            "turning left: every foot counter-clockwise"
        );
    }

    #[test]
    fn the_walk_command_sets_the_step() {
        let env = walk_env();
        let layout = ObservationLayout::for_task(TaskKind::Walk);
        let off = layout.block("command").unwrap().offset;
        let mut obs = vec![0.0f32; layout.dim];
        // Turning right on the spot at 0.1 rad/s: clockwise footsteps only.
        obs[off + 2] = -0.1;
        let [a, b, c, d] = counts_after(GaitConfig::default(), 2, Some(&obs));
        assert_eq!((a, b, c, d), (0, 0, 6, 0));
        // A fast forward command is clamped to the largest step.
        obs[off] = 1.0;
        obs[off + 2] = 0.0;
        let g = ScriptedGait::new(&env, GaitConfig::default()).unwrap();
        let step = g.cycle_step(Some(&obs));
        assert!((step.xy.norm() - g.cfg.max_step_length_m).abs() < 1e-12);
        // follow_command off: the configured step.
        let fixed = ScriptedGait::new(
            &env,
            GaitConfig {
                follow_command: false,
                ..Default::default()
            },
        )
        .unwrap();
        assert!((fixed.cycle_step(Some(&obs)).xy.x - 0.06).abs() < 1e-12);
    }

    #[test]
    fn the_kick_returns_the_pendulum_to_its_stance_angle_at_touchdown() {
        let g = ScriptedGait::new(&EnvConfig::default(), GaitConfig::kick_and_swing()).unwrap();
        let rates = g.planned_kick_rates_rad_per_s().unwrap();
        let kicks = g.kicks.as_ref().unwrap();
        for leg in 0..NUM_LEGS {
            let k = &kicks[leg];
            assert!(
                rates[leg] < 0.0,
                "leg {leg}: the kick rolls towards the support line"
            );
            let end = *k.roll_rad.last().unwrap();
            // Bisection to 2^-60 of the bracket; what is left is the 1 ms sampling.
            assert!(end.abs() < 1e-6, "leg {leg}: roll at touchdown {end}");
            // It rises, stops short of the support line, and falls back.
            let peak = k.roll_rad.iter().copied().fold(f64::INFINITY, f64::min);
            assert!(peak < k.roll_rad[0]);
        }
        // The legs are symmetric: the same kick for each.
        assert!((rates[0] - rates[1]).abs() < 1e-6 * rates[0].abs());
    }

    #[test]
    fn the_kick_agrees_with_the_small_angle_solution_for_small_angles() {
        // Eq. 3.96 for a point mass: returning to phi0 after T needs
        // phi'0 = -w phi0 tanh(w T / 2), w = sqrt(g / d). At phi0 = 0.01 rad the
        // linearisation is good to ~1e-4 relative (sin x ~ x); with no kick phase.
        let p = RollingPendulum {
            mass_kg: 1.0,
            gravity_m_per_s2: 9.81,
            com_distance_m: 0.3,
            foot_radius_m: 0.0,
            inertia_com_kg_m2: 0.0,
        };
        let (phi0, t) = (0.01, 0.3);
        let k = KickPlan::solve(&p, phi0, 0.0, t);
        let w = (9.81f64 / 0.3).sqrt();
        let expect = -w * phi0 * (w * t / 2.0).tanh();
        assert!(
            (k.rate_rad_per_s / expect - 1.0).abs() < 1e-3,
            "{} vs {expect}",
            k.rate_rad_per_s
        );
        let back = small_angle_phi(phi0, expect, 9.81, 0.3, t);
        assert!((back - phi0).abs() < 1e-12);
    }
}
