//! Velocity-level contact and joint-limit constraints, solved exactly where possible.
//!
//! Each physics step poses the classic time-stepping problem of Stewart-Trinkle / Anitescu:
//! find impulses `lambda` such that the end-of-step velocity `v+ = v_free + M^-1 J^T lambda`
//! satisfies, per contact, `lambda_n >= 0`, `(J_n v+ - b_n) >= 0` and their complementarity,
//! Coulomb's law in the tangent plane (`|lambda_t| <= mu lambda_n`, sticking unless at the
//! bound, and then opposing the sliding velocity), and per joint limit the same one-sided
//! conditions. With at most a few contacts the Delassus matrix `W = J M^-1 J^T` is tiny, so
//! the problem is solved by an active-set method on each contact's status (off, sticking, or
//! sliding along a direction), each try one small dense solve:
//!
//! 1. a search from every row sticking first tries all rows as equalities (Cholesky): in
//!    stance this is the exact answer;
//! 2. otherwise statuses change one normal at a time (a pulling sticking contact first tries
//!    to slide, a separating one lets go, a penetrating one comes back), a sliding contact
//!    whose velocity runs along its friction sticks, and sliding directions follow the
//!    sliding velocity (a damped fixed point on their angle, or secant steps: see
//!    [`SearchMode`]);
//! 3. if that has not settled after 32 tries (31 from the last step's statuses), projected
//!    Gauss-Seidel on the friction cone, started from the last iterate, for at most 64
//!    sweeps.
//!
//! Statuses persist from step to step (a foot that slid keeps sliding, in nearly the same
//! direction), so the caller passes the last step's answer ([`Problem::set_initial_status`],
//! [`Problem::final_status`]) and a search that does not start all sticking starts there,
//! without the cold try. A fallback's approximate answer is then polished: its statuses
//! searched exactly for a few tries (Gauss-Seidel's answer depends on the rows' order, so
//! without it mirror-image worlds part ways at the first fallback). Only a search from
//! sliding contacts uses the faster rules ([`SearchMode::WARM`]); the others keep the rules
//! they always had, and wherever everything sticks the answer is the cold try's numbers
//! (also where a warm search ends so, or falls back). So the golden recording's episodes,
//! whose touchdowns slide in cold solves, are unchanged bit for bit (`tests/golden.rs`;
//! replacing `hypot` could in principle move a cold search's last bits, and does not
//! there). The README's "Measured" section has the instruction counts under random
//! actions, step by step of the search's design.

// Index loops over small fixed-size arrays read like the equations they implement.
#![allow(clippy::needless_range_loop)]

/// Sweeps of the projected Gauss-Seidel fallback (it starts from the last active-set
/// iterate, which is close; never in stance, and in about 2% of the solves under random
/// actions before the warm search's rules, fewer after).
const PGS_MAX_SWEEPS: usize = 64;

/// Status iterations before falling back to projected Gauss-Seidel.
const MAX_STATUS_ITERATIONS: usize = 32;

/// How a status search turns sliding directions and when it lets a sliding contact stick.
#[derive(Clone, Copy, Debug)]
struct SearchMode {
    /// Secant steps on each direction's angle (else the damped fixed point alone).
    secant: bool,
    /// A sliding contact sticks when the velocity its try leaves has this much of its size
    /// along the friction impulse.
    stick_along: f64,
    /// A sliding direction is settled when the velocity it leaves opposes it to this angle,
    /// rad.
    tolerance_rad: f64,
}

impl SearchMode {
    /// A search from every row sticking (stance, touchdowns, the hold), or from contacts that
    /// let go but none that slid. Its numbers are the ones the golden recording pins bit for
    /// bit, so it keeps the rules it always had.
    const COLD: Self = Self {
        secant: false,
        stick_along: 0.99,
        tolerance_rad: 1e-7,
    };
    /// A search from the last step's statuses where a contact slid (exploration, walking):
    /// secant steps; a contact whose velocity runs within 45 degrees of its
    /// friction sticks (the search settles directions from less oblique ones, and spun
    /// them round for all its tries from more: within 8 degrees, 2% of the solves under
    /// random actions fell back); directions settled to 1e-5 rad (the friction force within
    /// 10 ppm of its direction).
    const WARM: Self = Self {
        secant: true,
        stick_along: std::f64::consts::FRAC_1_SQRT_2,
        tolerance_rad: 1e-5,
    };
}

/// Status iterations that polish the fallback's answer into an exact one.
const POLISH_ITERATIONS: usize = 8;

/// What a contact (or limit) does in an active-set try (and, as the solver's final answer,
/// the guess for the next step's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Status {
    /// Carries no impulse.
    Off,
    /// All its rows hold as equalities.
    Stick,
    /// Normal holds; friction on the cone's edge along this unit tangent direction.
    Slide([f64; 2]),
}

/// The search for a sliding contact's direction: the angle `a` at which the sliding velocity
/// the solve leaves points against the friction impulse, a root of `delta(a) = wanted(a) -
/// a`. The plain fixed point `a += delta` converges only linearly (slowly near the stick
/// boundary) and oscillates when sliding legs interact; a secant step on the last two tries
/// converges superlinearly, with the damped fixed point (its step halving whenever `delta`
/// changes sign) where the secant's slope is unusable.
#[derive(Clone, Copy, Debug)]
struct DirectionSearch {
    /// Damped fixed point's step.
    step: f64,
    /// The last step taken (NaN: none yet) and the `delta` it was taken from.
    prev_step: f64,
    prev_delta: f64,
}

impl DirectionSearch {
    const START: Self = Self {
        step: 1.0,
        prev_step: f64::NAN,
        prev_delta: 0.0,
    };

    /// The damped fixed point's turn for the correction `delta` (its step halves whenever
    /// `delta` changes sign).
    fn damped(&mut self, delta: f64) -> f64 {
        if delta * self.prev_delta < 0.0 {
            self.step *= 0.5;
        }
        self.prev_delta = delta;
        self.step * delta
    }

    /// The turn to try next from the current direction, whose correction is `delta`: the
    /// secant's, else the damped fixed point's.
    fn next(&mut self, delta: f64) -> f64 {
        let mut secant = None;
        if self.prev_step.is_finite() {
            let da = self.prev_step;
            let dd = delta - self.prev_delta;
            // The fixed point assumes slope -1; a slope near 0 or positive is unusable.
            if da.abs() > 1e-14 {
                let slope = dd / da;
                if slope < -0.05 {
                    let half_pi = std::f64::consts::FRAC_PI_2;
                    secant = Some((-delta / slope).clamp(-half_pi, half_pi));
                }
            }
        }
        let turn = match secant {
            Some(s) => {
                self.prev_delta = delta;
                s
            }
            None => self.damped(delta),
        };
        self.prev_step = turn;
        turn
    }
}

/// `a` moved into (-pi, pi].
fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let r = a.rem_euclid(TAU);
    if r > PI {
        r - TAU
    } else {
        r
    }
}

/// The angle of `(dot, cross)` (`atan2(cross, dot)`), by its series where it is small (the
/// direction search's last tries): the search's answer is where `cross` vanishes, which the
/// series keeps exactly.
fn angle_of(cross: f64, dot: f64) -> f64 {
    if dot > 0.0 && cross.abs() < 0.05 * dot {
        let x = cross / dot;
        let x2 = x * x;
        x * (1.0 - x2 * (1.0 / 3.0 - x2 * (1.0 / 5.0)))
    } else {
        cross.atan2(dot)
    }
}

enum Verdict {
    Solved,
    Changed,
}

/// How the cold try (every row sticking) went.
enum ColdTry {
    /// It is the answer.
    Answer,
    /// Its check changed some statuses.
    Changed,
    /// Its solve failed (`W` not positive definite).
    Unsolvable,
}

/// Most constraint rows one step can have (7 contact points x 3, 9 joint limits).
pub const MAX_ROWS: usize = 32;

/// What a row constrains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RowKind {
    /// Normal of contact `c`: `lambda >= 0`.
    Normal,
    /// Tangent of the contact whose normal row is at the given index (tangent rows follow
    /// their normal row directly): `|lambda_t| <= mu lambda_n` jointly with its sibling.
    Tangent {
        /// Index of the normal row of the same contact.
        normal_row: usize,
    },
    /// One-sided joint limit: `lambda >= 0`.
    Limit,
    /// Locked joint: `lambda` free.
    Bilateral,
}

/// A small dense constraint problem: `W` (row-major, `n x n` used), the velocity each row
/// must gain `r = b - J v_free`, and row kinds.
pub struct Problem {
    /// Number of rows.
    pub n: usize,
    /// Delassus matrix `J M^-1 J^T`.
    pub w: [[f64; MAX_ROWS]; MAX_ROWS],
    /// Required velocity change per row.
    pub r: [f64; MAX_ROWS],
    /// Row kinds.
    pub kind: [RowKind; MAX_ROWS],
    /// Friction coefficient.
    pub mu: f64,
    /// Factorisation workspace (kept so a step allocates and clears nothing).
    scratch: [[f64; MAX_ROWS]; MAX_ROWS],
    /// The status each unilateral row's search starts from (reset to sticking by
    /// [`Problem::clear_initial_status`]).
    initial: [Status; MAX_ROWS],
    /// The statuses of the last solve's answer.
    last: [Status; MAX_ROWS],
}

impl Problem {
    /// An empty problem.
    pub fn new(mu: f64) -> Self {
        Self {
            n: 0,
            w: [[0.0; MAX_ROWS]; MAX_ROWS],
            r: [0.0; MAX_ROWS],
            kind: [RowKind::Normal; MAX_ROWS],
            mu,
            scratch: [[0.0; MAX_ROWS]; MAX_ROWS],
            initial: [Status::Stick; MAX_ROWS],
            last: [Status::Stick; MAX_ROWS],
        }
    }

    /// Every row's search starts sticking (the cold start; the rows in use, `n` of them).
    pub fn clear_initial_status(&mut self) {
        self.initial[..self.n].fill(Status::Stick);
    }

    /// Row `row` (a normal or limit row) starts its search at `status` (a contact's tangent
    /// rows follow their normal's).
    pub fn set_initial_status(&mut self, row: usize, status: Status) {
        self.initial[row] = status;
    }

    /// The status of unilateral row `row` in the last solve's answer.
    pub fn final_status(&self, row: usize) -> Status {
        self.last[row]
    }

    fn residual(&self, lambda: &[f64; MAX_ROWS], i: usize) -> f64 {
        let mut s = 0.0;
        for (k, l) in lambda.iter().enumerate().take(self.n) {
            s += self.w[i][k] * l;
        }
        s - self.r[i]
    }

    /// Whether a row's contact or limit can be dropped from the active set (bilateral rows
    /// and tangents follow their normal).
    fn is_unilateral(&self, i: usize) -> bool {
        matches!(self.kind[i], RowKind::Normal | RowKind::Limit)
    }

    /// Rows that belong to unilateral row `i`: itself and, for a normal, its tangents, which
    /// by construction follow it directly.
    fn group_of(&self, i: usize) -> std::ops::Range<usize> {
        let mut end = i + 1;
        while end < self.n
            && matches!(self.kind[end], RowKind::Tangent { normal_row } if normal_row == i)
        {
            end += 1;
        }
        i..end
    }

    /// `W lambda = r` on all rows (no index indirection).
    fn solve_all(&mut self, lambda: &mut [f64; MAX_ROWS]) -> bool {
        let m = self.n;
        let mut scale = 0.0_f64;
        for i in 0..m {
            scale = scale.max(self.w[i][i]);
        }
        let eps = 1e-10 * scale.max(1e-300);
        let a = &mut self.scratch;
        for i in 0..m {
            a[i][..m].copy_from_slice(&self.w[i][..m]);
            a[i][i] += eps;
        }
        let mut x = self.r;
        if !cholesky_solve(a, m, &mut x) {
            return false;
        }
        lambda[..m].copy_from_slice(&x[..m]);
        true
    }

    /// Solves the problem; returns the impulses (first `n` entries used).
    pub fn solve(&mut self) -> [f64; MAX_ROWS] {
        let mut lambda = [0.0; MAX_ROWS];
        if self.n == 0 {
            return lambda;
        }
        // Active sets on contact status (off, sticking, sliding in a direction), each try one
        // small linear solve. A search that starts with every row sticking (stance) starts
        // with the cold try: all rows as equalities, symmetric positive definite, solved by
        // Cholesky; in stance it is the answer. One that starts from the last step's other
        // statuses starts there: a foot that slid usually slides on, in nearly the same
        // direction, and the cold try would be wasted.
        let mut status = [Status::Stick; MAX_ROWS];
        let mut search = [DirectionSearch::START; MAX_ROWS];
        let warm = (0..self.n).any(|i| self.is_unilateral(i) && self.initial[i] != Status::Stick);
        // (A search that slid is warm: stance skips the scan.)
        let slid = warm
            && (0..self.n).any(|i| {
                self.kind[i] == RowKind::Normal && matches!(self.initial[i], Status::Slide(_))
            });
        let mode = if slid {
            SearchMode::WARM
        } else {
            SearchMode::COLD
        };
        let solved = if warm {
            for i in (0..self.n).filter(|&i| self.is_unilateral(i)) {
                status[i] = match self.initial[i] {
                    // Only a contact with tangent rows can slide.
                    Status::Slide(_) if self.group_of(i).len() != 3 => Status::Stick,
                    s => s,
                };
            }
            self.solve_status(&status, &mut lambda)
        } else {
            match self.cold_try(&mut status, &mut search, mode, &mut lambda) {
                ColdTry::Answer => return lambda,
                ColdTry::Changed => self.solve_status(&status, &mut lambda),
                ColdTry::Unsolvable => false,
            }
        };
        // (Each check is a try, 32 in all counting a cold start's first; a warm one skips
        // that try.)
        let tries = MAX_STATUS_ITERATIONS - 1;
        if self.settle(&mut status, &mut search, mode, &mut lambda, solved, tries) {
            self.last[..self.n].copy_from_slice(&status[..self.n]);
            if warm && status[..self.n].iter().all(|s| *s == Status::Stick) {
                // Everything sticks: the cold try's answer, which a cold start would have
                // returned (Cholesky's numbers, not the status solve's).
                self.solve_all(&mut lambda);
            }
            return lambda;
        }
        if warm {
            // Before falling back, the cold try a cold start would have made (where
            // everything sticks, its numbers are the answer).
            let mut stick = [0.0; MAX_ROWS];
            let mut status = [Status::Stick; MAX_ROWS];
            if let ColdTry::Answer = self.cold_try(&mut status, &mut search, mode, &mut stick) {
                return stick;
            }
        }
        self.project_all(&mut lambda);
        self.pgs(&mut lambda);
        // Polish: the statuses projected Gauss-Seidel's approximate answer shows, searched
        // exactly from there (a few tries); kept only if that settles.
        let mut polished = lambda;
        status = self.status_of(&lambda);
        let mut search = [DirectionSearch::START; MAX_ROWS];
        let solved = self.solve_status(&status, &mut polished);
        let tries = POLISH_ITERATIONS;
        if self.settle(
            &mut status,
            &mut search,
            SearchMode {
                secant: true,
                ..mode
            },
            &mut polished,
            solved,
            tries,
        ) {
            self.last[..self.n].copy_from_slice(&status[..self.n]);
            return polished;
        }
        self.last = self.status_of(&lambda);
        lambda
    }

    /// The cold try into `lambda`, checked from `status` (every row sticking); on an answer
    /// `self.last` holds its statuses, on a change `status` holds the changed ones.
    fn cold_try(
        &mut self,
        status: &mut [Status; MAX_ROWS],
        search: &mut [DirectionSearch; MAX_ROWS],
        mode: SearchMode,
        lambda: &mut [f64; MAX_ROWS],
    ) -> ColdTry {
        if !self.solve_all(lambda) {
            return ColdTry::Unsolvable;
        }
        match self.next_status(status, search, mode, lambda) {
            Verdict::Solved => {
                self.last[..self.n].copy_from_slice(&status[..self.n]);
                ColdTry::Answer
            }
            Verdict::Changed => ColdTry::Changed,
        }
    }

    /// Up to `tries` checks of the status solution in `lambda` (`solved`: whether its solve
    /// succeeded), each check that changes the statuses followed by their solve; true once a
    /// check finds it consistent (`status` then holds the answer's statuses).
    fn settle(
        &mut self,
        status: &mut [Status; MAX_ROWS],
        search: &mut [DirectionSearch; MAX_ROWS],
        mode: SearchMode,
        lambda: &mut [f64; MAX_ROWS],
        mut solved: bool,
        tries: usize,
    ) -> bool {
        for _ in 0..tries {
            if !solved {
                return false;
            }
            if let Verdict::Solved = self.next_status(status, search, mode, lambda) {
                return true;
            }
            solved = self.solve_status(status, lambda);
        }
        false
    }

    /// The statuses an approximate answer (the fallback's) shows: no normal impulse is off,
    /// friction on the cone's edge slides along it, anything else sticks.
    fn status_of(&self, lambda: &[f64; MAX_ROWS]) -> [Status; MAX_ROWS] {
        let mut status = [Status::Stick; MAX_ROWS];
        for i in (0..self.n).filter(|&i| self.is_unilateral(i)) {
            status[i] = if lambda[i] <= 0.0 {
                Status::Off
            } else if self.group_of(i).len() == 3 {
                let (t1, t2) = (lambda[i + 1], lambda[i + 2]);
                let t = norm2(t1, t2);
                if t > 0.0 && t >= self.mu * lambda[i] * (1.0 - 1e-9) {
                    Status::Slide([t1 / t, t2 / t])
                } else {
                    Status::Stick
                }
            } else {
                Status::Stick
            };
        }
        status
    }

    /// Solves the equalities of a status assignment: rows of sticking contacts and active
    /// limits hold exactly, a sliding contact's tangential impulse is `mu lambda_n u`, rows of
    /// contacts that are off carry nothing.
    fn solve_status(&mut self, status: &[Status; MAX_ROWS], lambda: &mut [f64; MAX_ROWS]) -> bool {
        let n = self.n;
        // Each unknown's row and, for a sliding normal, its direction (that column is W's
        // normal column plus mu times its tangent columns along the direction).
        let mut unknown = [0usize; MAX_ROWS];
        let mut slide: [Option<[f64; 2]>; MAX_ROWS] = [None; MAX_ROWS];
        let mut m = 0;
        let mut i = 0;
        while i < n {
            let group = self.group_of(i);
            match status[i] {
                Status::Off => {}
                Status::Stick => {
                    for k in group.clone() {
                        unknown[m] = k;
                        m += 1;
                    }
                }
                Status::Slide(u) => {
                    unknown[m] = i;
                    slide[m] = Some(u);
                    m += 1;
                }
            }
            i = group.end;
        }
        let mut scale = 0.0_f64;
        for i in 0..n {
            scale = scale.max(self.w[i][i]);
        }
        let eps = 1e-10 * scale.max(1e-300);
        let a = &mut self.scratch;
        let mut x = [0.0; MAX_ROWS];
        for e in 0..m {
            let re = unknown[e];
            let w = &self.w[re];
            let columns = unknown[..m].iter().zip(&slide[..m]);
            for (a, (&rc, slide)) in a[e][..m].iter_mut().zip(columns) {
                *a = match slide {
                    Some(u) => w[rc] + self.mu * (u[0] * w[rc + 1] + u[1] * w[rc + 2]),
                    None => w[rc],
                };
            }
            a[e][e] += eps;
            x[e] = self.r[re];
        }
        if !lu_solve(a, m, &mut x) {
            return false;
        }
        lambda[..n].iter_mut().for_each(|l| *l = 0.0);
        for e in 0..m {
            let re = unknown[e];
            lambda[re] = x[e];
            if let Some(u) = slide[e] {
                lambda[re + 1] = self.mu * u[0] * x[e];
                lambda[re + 2] = self.mu * u[1] * x[e];
            }
        }
        true
    }

    /// Checks a status solution and changes the status where it is inconsistent: the most
    /// violated normal or limit first (one at a time, as an active-set method must), else
    /// every friction inconsistency at once.
    fn next_status(
        &self,
        status: &mut [Status; MAX_ROWS],
        search: &mut [DirectionSearch; MAX_ROWS],
        mode: SearchMode,
        lambda: &[f64; MAX_ROWS],
    ) -> Verdict {
        let n = self.n;
        let tol = 1e-12;
        let mut worst: Option<(usize, f64)> = None;
        for i in 0..n {
            if !self.is_unilateral(i) {
                continue;
            }
            let violation = match status[i] {
                Status::Off => -self.residual(lambda, i),
                _ => -lambda[i],
            };
            if violation > tol * (1.0 + self.r[i].abs()) && worst.is_none_or(|(_, v)| violation > v)
            {
                worst = Some((i, violation));
            }
        }
        if let Some((i, _)) = worst {
            status[i] = match status[i] {
                Status::Off => Status::Stick,
                // A sticking contact that pulls is usually dragged by its own friction: let it
                // slide before letting it go.
                Status::Stick if self.group_of(i).len() == 3 => {
                    let (t1, t2) = (lambda[i + 1], lambda[i + 2]);
                    let t = norm2(t1, t2);
                    if t > 0.0 {
                        Status::Slide([t1 / t, t2 / t])
                    } else {
                        Status::Off
                    }
                }
                _ => Status::Off,
            };
            return Verdict::Changed;
        }
        let mut changed = false;
        for i in 0..n {
            if self.kind[i] != RowKind::Normal || self.group_of(i).len() != 3 {
                continue;
            }
            let (t1, t2) = (lambda[i + 1], lambda[i + 2]);
            match status[i] {
                Status::Off => {}
                Status::Stick => {
                    let t = norm2(t1, t2);
                    if t > self.mu * lambda[i] * (1.0 + 1e-9) + 1e-15 {
                        status[i] = Status::Slide([t1 / t, t2 / t]);
                        changed = true;
                    }
                }
                Status::Slide(u) => {
                    // Sliding velocity must oppose the friction impulse.
                    let w1 = self.residual(lambda, i + 1);
                    let w2 = self.residual(lambda, i + 2);
                    let speed = norm2(w1, w2);
                    let along = w1 * u[0] + w2 * u[1];
                    // Friction too strong for sliding: the velocity it leaves runs along the
                    // impulse, not against it, so the contact sticks (if it cannot, the stick
                    // check turns it back to sliding, along the sticking impulse). Velocities
                    // less oblique than that only mean the direction is not settled yet.
                    if speed <= 1e-12 || along > mode.stick_along * speed {
                        status[i] = Status::Stick;
                        changed = true;
                    } else if mode.secant {
                        // The angle from u to the wanted direction -w / |w|.
                        let (cross, dot) = (u[1] * w1 - u[0] * w2, -(u[0] * w1 + u[1] * w2));
                        let delta = angle_of(cross, dot);
                        if delta.abs() > mode.tolerance_rad {
                            let step = search[i].next(delta);
                            let (sin, cos) = step.sin_cos();
                            let turned = [u[0] * cos - u[1] * sin, u[0] * sin + u[1] * cos];
                            // (Renormalised: rounding would otherwise add up.)
                            let norm = norm2(turned[0], turned[1]);
                            status[i] = Status::Slide([turned[0] / norm, turned[1] / norm]);
                            changed = true;
                        }
                    } else {
                        // Move the direction's angle towards the one the sliding velocity
                        // asks for, halving the step whenever the correction changes sign:
                        // the plain fixed point oscillates when sliding legs interact.
                        let current = u[1].atan2(u[0]);
                        let wanted = (-w2).atan2(-w1);
                        let delta = wrap_pi(wanted - current);
                        if delta.abs() > mode.tolerance_rad {
                            let angle = current + search[i].damped(delta);
                            status[i] = Status::Slide([angle.cos(), angle.sin()]);
                            changed = true;
                        }
                    }
                }
            }
        }
        if changed {
            Verdict::Changed
        } else {
            Verdict::Solved
        }
    }

    fn project_all(&self, lambda: &mut [f64; MAX_ROWS]) {
        for i in 0..self.n {
            if self.is_unilateral(i) {
                lambda[i] = lambda[i].max(0.0);
            }
        }
        for i in 0..self.n {
            if self.kind[i] == RowKind::Normal {
                self.project_tangents(i, lambda);
            }
        }
    }

    fn project_tangents(&self, normal_row: usize, lambda: &mut [f64; MAX_ROWS]) {
        let bound = self.mu * lambda[normal_row];
        let mut t2 = 0.0;
        for k in self.group_of(normal_row) {
            if k != normal_row {
                t2 += lambda[k] * lambda[k];
            }
        }
        let t = t2.sqrt();
        if t > bound {
            let s = if t > 0.0 { bound / t } else { 0.0 };
            for k in self.group_of(normal_row).skip(1) {
                lambda[k] *= s;
            }
        }
    }

    /// Projected Gauss-Seidel on the friction cone until the impulses change by less than
    /// 1e-12 of their size (or [`PGS_MAX_SWEEPS`] sweeps).
    fn pgs(&self, lambda: &mut [f64; MAX_ROWS]) {
        for _ in 0..PGS_MAX_SWEEPS {
            let mut change = 0.0_f64;
            let mut size = 0.0_f64;
            for i in 0..self.n {
                let wii = self.w[i][i];
                if wii <= 0.0 {
                    continue;
                }
                let old = lambda[i];
                let mut new = old - self.residual(lambda, i) / wii;
                match self.kind[i] {
                    RowKind::Normal | RowKind::Limit => new = new.max(0.0),
                    RowKind::Bilateral => {}
                    RowKind::Tangent { .. } => {}
                }
                lambda[i] = new;
                if let RowKind::Tangent { normal_row } = self.kind[i] {
                    self.project_tangents(normal_row, lambda);
                }
                change = change.max((lambda[i] - old).abs());
                size = size.max(lambda[i].abs());
            }
            if change <= 1e-12 * size.max(1e-12) {
                break;
            }
        }
    }
}

/// Solves `A x = b` in place for the leading `m x m` block of a symmetric positive-definite
/// `A` (overwritten by its Cholesky factor); false if `A` is not positive definite. The
/// diagonal's reciprocals are kept so the substitutions multiply instead of dividing.
fn cholesky_solve(a: &mut [[f64; MAX_ROWS]; MAX_ROWS], m: usize, x: &mut [f64; MAX_ROWS]) -> bool {
    let mut inv_diag = [0.0; MAX_ROWS];
    for j in 0..m {
        let (upper, lower) = a.split_at_mut(j + 1);
        let row_j = &mut upper[j];
        let d = row_j[j] - dot(&row_j[..j], &row_j[..j]);
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        row_j[j] = d;
        inv_diag[j] = 1.0 / d;
        for row_i in lower.iter_mut().take(m - j - 1) {
            row_i[j] = (row_i[j] - dot(&row_i[..j], &row_j[..j])) * inv_diag[j];
        }
    }
    for i in 0..m {
        x[i] = (x[i] - dot(&a[i][..i], &x[..i])) * inv_diag[i];
    }
    for i in (0..m).rev() {
        let mut s = x[i];
        for k in i + 1..m {
            s -= a[k][i] * x[k];
        }
        x[i] = s * inv_diag[i];
    }
    true
}

/// Solves `A x = b` in place for the leading `m x m` block of `A` by Gaussian elimination
/// with partial pivoting; false if `A` is singular.
fn lu_solve(a: &mut [[f64; MAX_ROWS]; MAX_ROWS], m: usize, x: &mut [f64; MAX_ROWS]) -> bool {
    for col in 0..m {
        let mut pivot = col;
        for r in col + 1..m {
            if a[r][col].abs() > a[pivot][col].abs() {
                pivot = r;
            }
        }
        if a[pivot][col].abs() <= 1e-300 || a[pivot][col].is_nan() {
            return false;
        }
        let (upper, lower) = a.split_at_mut(col + 1);
        let prow = &mut upper[col];
        if pivot != col {
            // Columns left of `col` are never read again: swap only the rest (whole rows
            // cost a 256-byte copy each).
            prow[col..m].swap_with_slice(&mut lower[pivot - col - 1][col..m]);
            x.swap(col, pivot);
        }
        let prow = &*prow;
        let inv = 1.0 / prow[col];
        for (k, row) in lower.iter_mut().take(m - col - 1).enumerate() {
            let f = row[col] * inv;
            if f != 0.0 {
                for (r, p) in row[col..m].iter_mut().zip(&prow[col..m]) {
                    *r -= f * p;
                }
                x[col + 1 + k] -= f * x[col];
            }
        }
    }
    for i in (0..m).rev() {
        let mut s = x[i];
        for (a, x) in a[i][i + 1..m].iter().zip(&x[i + 1..m]) {
            s -= a * x;
        }
        x[i] = s / a[i][i];
        if !x[i].is_finite() {
            return false;
        }
    }
    true
}

/// `|(a, b)|`. Impulses and velocities here are far from overflow or underflow, where
/// `f64::hypot` spends its care (it cost 2% of a step under random actions).
#[inline]
fn norm2(a: f64, b: f64) -> f64 {
    (a * a + b * b).sqrt()
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pulling_contact_leaves_the_active_set() {
        // Two decoupled normals: one must push (r > 0), the other would pull (r < 0).
        let mut p = Problem::new(1.0);
        p.n = 2;
        p.w[0][0] = 2.0;
        p.w[1][1] = 1.0;
        p.w[0][1] = 0.5;
        p.w[1][0] = 0.5;
        p.r[0] = 1.0;
        p.r[1] = -1.0;
        let l = p.solve();
        assert!(l[1] == 0.0 && (l[0] - 0.5).abs() < 1e-9, "{l:?}");
        // Complementarity: the free row separates.
        assert!(p.residual(&l, 1) >= 0.0);
    }

    #[test]
    fn sliding_contact_sits_on_the_cone() {
        // One contact, unit W: wants normal impulse 1 and tangential 3 > mu = 0.5.
        let mut p = Problem::new(0.5);
        p.n = 3;
        for i in 0..3 {
            p.w[i][i] = 1.0;
        }
        p.kind[1] = RowKind::Tangent { normal_row: 0 };
        p.kind[2] = RowKind::Tangent { normal_row: 0 };
        p.r = [0.0; MAX_ROWS];
        p.r[0] = 1.0;
        p.r[1] = 3.0;
        let l = p.solve();
        assert!((l[0] - 1.0).abs() < 1e-9);
        assert!((l[1] - 0.5).abs() < 1e-9 && l[2].abs() < 1e-12, "{l:?}");
    }

    /// Two coupled contacts that both slide (off-diagonal W couples their tangents).
    fn two_sliding_contacts() -> Problem {
        let mut p = Problem::new(0.4);
        p.n = 6;
        for i in 0..6 {
            p.w[i][i] = 1.0;
        }
        for (a, b, w) in [(1, 4, 0.3), (2, 5, -0.2), (0, 3, 0.25), (1, 5, 0.1)] {
            p.w[a][b] = w;
            p.w[b][a] = w;
        }
        for c in [0, 3] {
            p.kind[c + 1] = RowKind::Tangent { normal_row: c };
            p.kind[c + 2] = RowKind::Tangent { normal_row: c };
        }
        p.r[..6].copy_from_slice(&[1.0, 2.0, 1.0, 0.8, -1.5, 0.5]);
        p
    }

    #[test]
    fn a_warm_start_finds_the_cold_starts_answer() {
        let mut cold = two_sliding_contacts();
        let expected = cold.solve();
        let statuses = [cold.final_status(0), cold.final_status(3)];
        assert!(
            statuses.iter().all(|s| matches!(s, Status::Slide(_))),
            "{statuses:?}"
        );
        // From the answer's own statuses, from stale directions, and from a contact that
        // was off: the same impulses, to the warm search's tolerance (a direction settled to
        // within it moves these O(1) impulses by about as much, times the legs' coupling).
        let bound = 10.0 * SearchMode::WARM.tolerance_rad;
        let turned = |s: Status, by: f64| match s {
            Status::Slide(u) => {
                let (sin, cos) = by.sin_cos();
                Status::Slide([u[0] * cos - u[1] * sin, u[0] * sin + u[1] * cos])
            }
            other => other,
        };
        for (a, b) in [
            (statuses[0], statuses[1]),
            (turned(statuses[0], 0.3), turned(statuses[1], -0.5)),
            (Status::Off, turned(statuses[1], 2.0)),
        ] {
            let mut warm = two_sliding_contacts();
            warm.set_initial_status(0, a);
            warm.set_initial_status(3, b);
            let got = warm.solve();
            for i in 0..6 {
                assert!(
                    (got[i] - expected[i]).abs() < bound,
                    "row {i}: {got:?} vs {expected:?}"
                );
            }
            assert!(matches!(warm.final_status(3), Status::Slide(_)));
        }
    }

    #[test]
    fn a_warm_search_that_ends_sticking_gives_the_cold_numbers() {
        // One contact, coupled W, that sticks (a tangential impulse of about 0.14 against
        // mu n of about 0.5).
        let sticking = || {
            let mut p = Problem::new(0.5);
            p.n = 3;
            for i in 0..3 {
                p.w[i][i] = 1.0 + 0.1 * i as f64;
            }
            for (a, b, w) in [(0, 1, 0.2), (1, 2, -0.1), (0, 2, 0.05)] {
                p.w[a][b] = w;
                p.w[b][a] = w;
            }
            p.kind[1] = RowKind::Tangent { normal_row: 0 };
            p.kind[2] = RowKind::Tangent { normal_row: 0 };
            p.r[..3].copy_from_slice(&[1.0, 0.3, -0.1]);
            p
        };
        let mut cold = sticking();
        let expected = cold.solve();
        assert_eq!(cold.final_status(0), Status::Stick);
        // (The status solve's numbers for the same statuses differ in the last bits: this
        // test would see a warm search that returned those.)
        let mut lu = [0.0; MAX_ROWS];
        assert!(sticking().solve_status(&[Status::Stick; MAX_ROWS], &mut lu));
        assert_ne!(lu, expected);
        // Last step it slid, or was off: the search starts there and ends sticking, with the
        // cold try's numbers to the last bit (the golden recording depends on it).
        for start in [
            Status::Slide([0.0, 1.0]),
            Status::Slide([-1.0, 0.0]),
            Status::Off,
        ] {
            let mut warm = sticking();
            warm.set_initial_status(0, start);
            assert_eq!(warm.solve(), expected, "from {start:?}");
            assert_eq!(warm.final_status(0), Status::Stick);
        }
    }

    #[test]
    fn a_cold_start_is_the_default_and_clears() {
        let mut p = two_sliding_contacts();
        p.set_initial_status(0, Status::Off);
        p.clear_initial_status();
        assert_eq!(p.solve(), two_sliding_contacts().solve());
    }
}
