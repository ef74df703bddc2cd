//! The thesis's analytic models as executable oracles: the answers robot designers ask for
//! directly (which torques does this pose need, how is the weight shared, do my motors
//! suffice, how long until it tips) and the yardstick the simulation is tested against.
//!
//! - [`kinematics`]: leg forward kinematics (eq. 3.4), the foot Jacobian (eq. 3.6, corrected),
//!   closed-form inverse kinematics with both knee branches, straight-line foot paths;
//! - [`statics`]: three-leg stance: centre of pressure, normal-force split for any support
//!   triangle (eq. 3.9), stance-leg joint torques by virtual work (eqs. 3.5, 3.81-3.87);
//! - [`motor`]: motor feasibility of a torque-speed demand;
//! - [`pendulum`]: two-leg stance as an inverted pendulum (eqs. 3.15-3.18, 3.94-3.96) and
//!   tipping times;
//! - [`vhc`]: virtual holonomic constraints for the planar two-leg models (eqs. 2.26-2.30).
//!
//! ## Assumptions
//! Each function names the assumptions of the thesis's table 1.1 it makes:
//! - **A1** the robot consists of rigid links; **A2** the feet are points (here: the
//!   centre of a small sphere, contact directly below it on flat ground); **A3** the ground
//!   is flat and rigid; **A4** impacts are instantaneous; **A5** feet in stance do not slip
//!   (friction suffices); **A6** statics: the robot moves slowly enough that inertial forces
//!   are negligible; **A7** the platform stays level unless stated; **A8** small angles
//!   where a linearisation is named; **A9** the centre of mass is at the platform centre
//!   (the thesis's small-displacement assumption, which it found to fail: we never make it,
//!   every centre of mass here is the exact one from all link masses).
//!
//! Sign conventions are the thesis's (eq. 3.4): in a leg's mount frame x points radially
//! out, z up; positive hip pitch and knee angles move the foot down. Torques returned are
//! what the **motors apply** to the child link (the thesis's `tau = J^T f` with `f` the
//! ground force on the foot is the load's generalised force, its negative).

pub mod kinematics;
pub mod motor;
pub mod pendulum;
pub mod statics;
pub mod vhc;
