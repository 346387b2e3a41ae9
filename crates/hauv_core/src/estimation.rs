//! From measurements to the state a law uses (docs/model.md §13): Fossen's nonlinear
//! passive observer or an extended Kalman filter on the nominal 3-DOF model, one per run,
//! in plain scalar code compiled once (not per law and lane width: the perfect-sensor loop,
//! which has no estimator, stays the kernel it was).
//!
//! Both estimate `[x, y, psi, u, v, r, b_x, b_y, b_n]`: the pose, the body velocity and a
//! slowly varying earth-fixed force `b` (the current's drag the model does not know, the
//! model's error) that enters the body as `R(psi)^T b`, as in Fossen (2011, §11.4). Their model
//! is the nominal vehicle (the controller's), driven by the force the thrusters were
//! commanded (`T u`, inside the known limits) and the current the law is handed.

use crate::dynamics::Vehicle;
use crate::error::{check, HauvError, Result};
use crate::integrator::rk4_step;
use crate::kinematics::wrap_angle;
use crate::scenario::MAX_POSITION_M;
use crate::simulation::MAX_SPEED;
use crate::lanes::sin_cos;
use crate::seeds::sensor_generator;
use crate::sensors::{normal, Quantity, RunSensors, Sensors, MEASURED};
use nalgebra::{SMatrix, SVector, Vector2, Vector3, Vector6};

/// Names and order of the estimation metrics (runs with sensors other than perfect ones).
pub const ESTIMATION_METRIC_NAMES: [&str; 3] =
    ["max_estimation_error_m", "rms_estimation_error_m", "max_heading_estimation_error_deg"];

/// Estimated states: pose, body velocity, earth-fixed bias force.
pub const STATES: usize = 9;
type State = SVector<f64, STATES>;
type Covariance = SMatrix<f64, STATES, STATES>;

/// Which estimator, and its tuning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EstimatorSpec {
    /// Fossen and Strand's nonlinear passive observer (1999), wave filtering off: injections
    /// of the pose innovation with gains `K2 = 3 w`, `K3 = 3 m_i w^2`, `K4 = m_i w^3` per axis
    /// (a triple pole at `-bandwidth` of each axis' linearised error), plus, where velocity
    /// is measured, `velocity_gain (nu_meas - nu_hat)`.
    Passive {
        /// w, rad/s.
        bandwidth: f64,
        /// 1/s.
        velocity_gain: f64,
        /// Standard deviations of the initial error: position m, heading rad, velocity m/s,
        /// yaw rate rad/s (the start estimate is the truth plus a draw of them).
        initial_sigma: [f64; 4],
    },
    /// An extended Kalman filter on the nominal model: RK4 for the mean, the Jacobian by
    /// central differences, `Phi = I + F dt + (F dt)^2 / 2`, sequential scalar updates.
    Ekf {
        /// White force noise on the body axes (N, N, N m; per sqrt(Hz)).
        force_noise: [f64; 3],
        /// Random walk of the bias force (N, N, N m per sqrt(s)).
        bias_noise: [f64; 3],
        /// As the passive observer's; also the initial covariance.
        initial_sigma: [f64; 4],
        /// Initial standard deviation of the bias force (N, N, N m).
        bias_sigma: [f64; 3],
    },
}

impl EstimatorSpec {
    pub fn validate(&self) -> Result<()> {
        // Bounded so that their squares (variances) stay finite.
        let nonneg = |name, values: &[f64]| {
            values
                .iter()
                .try_for_each(|&v| check(name, v, |v| (0.0..=1e100).contains(&v), "every value must be finite, >= 0 and <= 1e100").map(drop))
        };
        match self {
            Self::Passive { bandwidth, velocity_gain, initial_sigma } => {
                check("bandwidth", *bandwidth, |w| w > 0.0, "must be finite and > 0 (rad/s)")?;
                check("velocity_gain", *velocity_gain, |k| k >= 0.0, "must be finite and >= 0 (1/s)")?;
                nonneg("initial_sigma", initial_sigma)
            }
            Self::Ekf { force_noise, bias_noise, initial_sigma, bias_sigma } => {
                nonneg("force_noise", force_noise)?;
                nonneg("bias_noise", bias_noise)?;
                nonneg("initial_sigma", initial_sigma)?;
                nonneg("bias_sigma", bias_sigma)
            }
        }
    }

    /// Gains the estimator's RK4 step at `dt` keeps stable (RK4 is stable for a real
    /// eigenvalue up to 2.78 / dt; the largest injections are 3 bandwidth and velocity_gain).
    pub fn check_step(&self, dt: f64) -> Result<()> {
        if let Self::Passive { bandwidth, velocity_gain, .. } = self {
            check("bandwidth", *bandwidth, |w| 3.0 * w * dt <= 2.5, "must keep the observer's step stable: 3 bandwidth dt <= 2.5")?;
            check("velocity_gain", *velocity_gain, |k| k * dt <= 2.5, "must keep the observer's step stable: velocity_gain dt <= 2.5")?;
        }
        Ok(())
    }

    fn initial_sigma(&self) -> [f64; 4] {
        match self {
            Self::Passive { initial_sigma, .. } | Self::Ekf { initial_sigma, .. } => *initial_sigma,
        }
    }
}

/// What a loop measures and how it estimates, checked against its step.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimation {
    pub sensors: Sensors,
    /// `None`: the law reads the latest measurements themselves.
    pub estimator: Option<EstimatorSpec>,
}

impl Estimation {
    pub fn new(sensors: Sensors, estimator: Option<EstimatorSpec>, dt: f64) -> Result<Self> {
        sensors.validate(dt)?;
        if let Some(e) = &estimator {
            e.validate()?;
            e.check_step(dt)?;
        } else if !sensors.measures_the_state() {
            return Err(HauvError::Parameter {
                name: "estimator",
                value: "None".into(),
                allowed: "without an estimator the law reads the measurements themselves, so the sensors must measure \
                          position, heading, velocity and yaw rate; give an estimator (hauv.Estimator.passive() or .ekf())",
            });
        }
        Ok(Self { sensors, estimator })
    }

    /// Whether the loop is today's: the truth, and no estimator.
    pub fn is_trivial(&self) -> bool {
        self.sensors.is_perfect() && self.estimator.is_none()
    }
}

/// The estimation metrics of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimationMetrics {
    /// Largest horizontal distance between the position the law used and the truth, m.
    pub max_estimation_error_m: f64,
    /// Its root mean square over the control steps, m.
    pub rms_estimation_error_m: f64,
    /// Largest |heading the law used - true heading|, deg.
    pub max_heading_estimation_error_deg: f64,
}

impl EstimationMetrics {
    pub fn nan() -> Self {
        Self::from_array([f64::NAN; 3])
    }

    pub fn to_array(&self) -> [f64; 3] {
        [self.max_estimation_error_m, self.rms_estimation_error_m, self.max_heading_estimation_error_deg]
    }

    pub fn from_array(a: [f64; 3]) -> Self {
        Self { max_estimation_error_m: a[0], rms_estimation_error_m: a[1], max_heading_estimation_error_deg: a[2] }
    }
}

/// One run's sensors and estimator while it goes.
#[derive(Debug, Clone)]
struct RunEstimate {
    sensors: RunSensors,
    x: State,
    /// The EKF's covariance (unused by the passive observer).
    p: Covariance,
    /// Its estimate went non-finite (the run then counts as diverged).
    broken: bool,
    /// The normalised estimation error squared of the pose and velocity after this step's
    /// update (EKF; NaN otherwise).
    nees: f64,
    /// The passive observer's innovations `[x, y, psi, u, v, r]` at each channel's latest
    /// sample (measurement less the estimate then), injected until the next is due.
    innovation: [f64; 6],
    max_pos: f64,
    sum_pos2: f64,
    max_heading: f64,
}

/// The sensors and estimators of a pack's runs, and what they hand each law this step.
#[derive(Debug, Clone)]
pub(crate) struct EstimationBank<'a> {
    spec: &'a Estimation,
    nominal: &'a Vehicle,
    dt: f64,
    periods: [usize; 5],
    runs: Vec<RunEstimate>,
    /// What each run's law sees at this step: its state estimate (or latest measurements).
    pub(crate) seen: Vec<[f64; 6]>,
    /// The current each run's law and estimator are given.
    pub(crate) current: Vec<[f64; 2]>,
    steps: usize,
    /// The passive observer's gains per axis: K2, K3, K4 (x, y, psi).
    gains: [[f64; 3]; 3],
    /// Each run's truth, true current and force at this step, row by row: made once, so
    /// that a step allocates nothing.
    truth_rows: Vec<[f64; 6]>,
    current_rows: Vec<[f64; 2]>,
    force_rows: Vec<[f64; 3]>,
}

impl<'a> EstimationBank<'a> {
    /// Runs of `seeds`, each starting at `start` (at rest); each estimate starts at the truth
    /// plus a draw of the estimator's initial error (after the sensors' biases, in its run's
    /// sensor stream).
    pub(crate) fn new(spec: &'a Estimation, nominal: &'a Vehicle, dt: f64, seeds: &[u64], start: &Vector6<f64>) -> Self {
        let periods =
            std::array::from_fn(|i| spec.sensors.channels[i].as_ref().map_or(1, |c| c.period_steps(dt)));
        let mut truth = [0.0; MEASURED];
        truth[..6].copy_from_slice(start.as_slice());
        let runs = seeds
            .iter()
            .map(|&seed| {
                let sensors =
                    RunSensors::new(&spec.sensors, std::array::from_fn(|c| sensor_generator(seed, c as u64)), &truth);
                // The initial error from a stream of its own, drawn with or without an
                // estimator (so that the sensors' noise is the same either way).
                let mut start_rng = sensor_generator(seed, 5);
                let drawn: [f64; 6] = std::array::from_fn(|_| normal(&mut start_rng));
                let mut x = State::zeros();
                x.fixed_rows_mut::<6>(0).copy_from(start);
                let mut p = Covariance::zeros();
                if let Some(e) = &spec.estimator {
                    let s = e.initial_sigma();
                    let sigma = [s[0], s[0], s[1], s[2], s[2], s[3]];
                    for (i, sd) in sigma.iter().enumerate() {
                        x[i] += sd * drawn[i];
                        p[(i, i)] = sd * sd;
                    }
                    if let EstimatorSpec::Ekf { bias_sigma, .. } = e {
                        for (i, sd) in bias_sigma.iter().enumerate() {
                            p[(6 + i, 6 + i)] = sd * sd;
                        }
                    }
                }
                RunEstimate {
                    sensors,
                    x,
                    p,
                    broken: false,
                    nees: f64::NAN,
                    innovation: [0.0; 6],
                    max_pos: 0.0,
                    sum_pos2: 0.0,
                    max_heading: 0.0,
                }
            })
            .collect::<Vec<_>>();
        let m = nominal.mass();
        let (m_plane, m_yaw) = (0.5 * (m[(0, 0)] + m[(1, 1)]), m[(2, 2)]);
        let w = match spec.estimator {
            Some(EstimatorSpec::Passive { bandwidth, .. }) => bandwidth,
            _ => 0.0,
        };
        // A mass per axis that is the same for x and y keeps the injections rotation-invariant.
        let mass = [m_plane, m_plane, m_yaw];
        let gains = [[3.0 * w; 3], mass.map(|mi| 3.0 * mi * w * w), mass.map(|mi| mi * w * w * w)];
        let n = runs.len();
        Self {
            spec,
            nominal,
            dt,
            periods,
            runs,
            seen: vec![[0.0; 6]; n],
            current: vec![[0.0; 2]; n],
            steps: 0,
            gains,
            truth_rows: vec![[0.0; 6]; n],
            current_rows: vec![[0.0; 2]; n],
            force_rows: vec![[0.0; 3]; n],
        }
    }

    /// [`Self::observe`] on a pack's lanes (component-major, as the kernel's registers hold
    /// them): `seen` and `handed` get each lane's state and current for its law, spare
    /// lanes (beyond the runs) the first run's.
    #[inline(never)]
    #[cold]
    pub(crate) fn observe_lanes<const L: usize>(
        &mut self,
        k: usize,
        truth: &[[f64; L]; 6],
        vc: &[[f64; L]; 2],
        seen: &mut [[f64; L]; 6],
        handed: &mut [[f64; L]; 2],
    ) {
        let n = self.runs.len();
        let (mut rows, mut water) = (std::mem::take(&mut self.truth_rows), std::mem::take(&mut self.current_rows));
        for i in 0..n {
            rows[i] = std::array::from_fn(|r| truth[r][i]);
            water[i] = std::array::from_fn(|r| vc[r][i]);
        }
        self.observe(k, &rows, &water);
        (self.truth_rows, self.current_rows) = (rows, water);
        for i in 0..L {
            let run = if i < n { i } else { 0 };
            for r in 0..6 {
                seen[r][i] = self.seen[run][r];
            }
            for r in 0..2 {
                handed[r][i] = self.current[run][r];
            }
        }
    }

    /// [`Self::predict`] on a pack's lanes: the estimators' input is the force `T u` of the
    /// thrusters' commands `u`, each clamped into the box `[lo, hi]` the allocator knows
    /// (what the vehicle knows it asked for, not the failures it has not learnt of).
    #[inline(never)]
    #[cold]
    pub(crate) fn predict_lanes<const N: usize, const L: usize>(
        &mut self,
        k: usize,
        t: &SMatrix<f64, 3, N>,
        u: &[[f64; L]; N],
        lo: &[[f64; L]; N],
        hi: &[[f64; L]; N],
    ) {
        let mut forces = std::mem::take(&mut self.force_rows);
        for (i, f) in forces.iter_mut().enumerate() {
            let asked = SVector::<f64, N>::from_fn(|j, _| u[j][i].max(lo[j][i]).min(hi[j][i]));
            *f = (t * asked).into();
        }
        self.predict(k, &forces);
        self.force_rows = forces;
    }

    /// Control step k: each run's sensors sample the truth (state and true current), its
    /// estimator takes in what came, and `seen` and `current` are what its law gets.
    pub(crate) fn observe(&mut self, k: usize, truth: &[[f64; 6]], vc: &[[f64; 2]]) {
        let t = k as f64 * self.dt;
        let sensors = &self.spec.sensors;
        self.steps += 1;
        for (i, run) in self.runs.iter_mut().enumerate() {
            let mut y = [0.0; MEASURED];
            y[..6].copy_from_slice(&truth[i]);
            y[6..].copy_from_slice(&vc[i]);
            run.sensors.sample(sensors, &self.periods, k, t, &y);
            self.current[i] = if sensors.channel(Quantity::Current).is_some() {
                [run.sensors.held[6], run.sensors.held[7]]
            } else if sensors.current_known {
                vc[i]
            } else {
                [0.0, 0.0]
            };
            match &self.spec.estimator {
                None => self.seen[i].copy_from_slice(&run.sensors.held[..6]),
                Some(EstimatorSpec::Ekf { .. }) => {
                    ekf_update(run, sensors);
                    self.seen[i].copy_from_slice(&run.x.as_slice()[..6]);
                    run.nees = nees(&run.x, &run.p, &truth[i]);
                }
                Some(EstimatorSpec::Passive { .. }) => {
                    for q in [Quantity::Position, Quantity::Heading, Quantity::Velocity, Quantity::YawRate] {
                        if run.sensors.sampled[q as usize] {
                            for &c in q.components() {
                                let d = run.sensors.held[c] - run.x[c];
                                run.innovation[c] = if c == 2 { wrap_angle(d) } else { d };
                            }
                        }
                    }
                    self.seen[i].copy_from_slice(&run.x.as_slice()[..6]);
                }
            }
            let s = &self.seen[i];
            let within = |v: f64, bound: f64| v.abs() <= bound; // false for NaN
            let sane = within(s[0], MAX_POSITION_M)
                && within(s[1], MAX_POSITION_M)
                && within(s[2], crate::error::MAX_ANGLE)
                && (3..6).all(|j| within(s[j], MAX_SPEED));
            if !sane {
                // An estimator that blew up (its estimate beyond the bounds a diverged run
                // leaves): its run is over, counted as diverged, its law handed the truth.
                run.broken = true;
                self.seen[i] = truth[i];
            }
            let s = &self.seen[i];
            let d = ((s[0] - truth[i][0]).powi(2) + (s[1] - truth[i][1]).powi(2)).sqrt();
            run.max_pos = run.max_pos.max(d);
            run.sum_pos2 += d * d;
            run.max_heading = run.max_heading.max(wrap_angle(s[2] - truth[i][2]).abs());
        }
    }

    /// After the law, step k: each estimator moves on to step k + 1 under the body force
    /// its run's thrusters were commanded.
    pub(crate) fn predict(&mut self, k: usize, tau: &[[f64; 3]]) {
        let (dt, v) = (self.dt, self.nominal);
        for (i, run) in self.runs.iter_mut().enumerate() {
            let tau = Vector3::from(tau[i]);
            let vc = Vector2::from(self.current[i]);
            match &self.spec.estimator {
                None => {}
                Some(EstimatorSpec::Ekf { force_noise, bias_noise, .. }) => {
                    let f = jacobian(v, &run.x, &tau, &vc);
                    let fdt = f * dt;
                    let phi = Covariance::identity() + fdt + fdt * fdt * 0.5;
                    run.x = rk4_step(&run.x, dt, &|x: &State| model(v, x, &tau, &vc));
                    let mut q = Covariance::zeros();
                    // Force noise enters nu_dot through M^-1: Q_nu = M^-1 S M^-T dt.
                    let mi = v.mass_inv();
                    let s = nalgebra::Matrix3::from_diagonal(&Vector3::from(force_noise.map(|n| n * n)));
                    q.fixed_view_mut::<3, 3>(3, 3).copy_from(&(mi * s * mi.transpose() * dt));
                    for (j, n) in bias_noise.iter().enumerate() {
                        q[(6 + j, 6 + j)] = n * n * dt;
                    }
                    let p = phi * run.p * phi.transpose() + q;
                    run.p = (p + p.transpose()) * 0.5;
                }
                Some(EstimatorSpec::Passive { velocity_gain, .. }) => {
                    // Each channel's innovation is injected for one of its periods after its
                    // sample (none after a lost one), held rather than recomputed against the
                    // moving estimate: a fix of 1 s ago would otherwise pull the estimate back
                    // to where the vehicle was (a heading fix in a turn, by tens of degrees).
                    let sensors = &run.sensors;
                    let fresh = |q| if sensors.fresh(q, k) { 1.0 } else { 0.0 };
                    let on = [
                        fresh(Quantity::Position),
                        fresh(Quantity::Position),
                        fresh(Quantity::Heading),
                        fresh(Quantity::Velocity),
                        fresh(Quantity::Velocity),
                        fresh(Quantity::YawRate),
                    ];
                    let y: [f64; 6] = std::array::from_fn(|c| on[c] * run.innovation[c]);
                    let (gains, kv) = (&self.gains, *velocity_gain);
                    let rhs = |x: &State| passive(v, x, &tau, &vc, gains, kv, &y);
                    run.x = rk4_step(&run.x, dt, &rhs);
                }
            }
        }
    }

    /// What run i's step recorded: the state its law saw, this step's measurements (NaN
    /// for a channel that gave none) and its NEES.
    pub(crate) fn record(&self, i: usize) -> ([f64; 6], [f64; MEASURED], f64) {
        let run = &self.runs[i];
        let mut measured = [f64::NAN; MEASURED];
        for q in Quantity::ALL {
            if run.sensors.sampled[q as usize] {
                for &c in q.components() {
                    measured[c] = run.sensors.held[c];
                }
            }
        }
        (self.seen[i], measured, run.nees)
    }

    /// Whether run i's estimate has gone non-finite.
    pub(crate) fn broken(&self, i: usize) -> bool {
        self.runs[i].broken
    }

    pub(crate) fn finish(&self, i: usize) -> EstimationMetrics {
        let run = &self.runs[i];
        EstimationMetrics {
            max_estimation_error_m: run.max_pos,
            rms_estimation_error_m: (run.sum_pos2 / self.steps.max(1) as f64).sqrt(),
            max_heading_estimation_error_deg: run.max_heading.to_degrees(),
        }
    }
}

/// The estimators' model: the nominal plant under `tau` plus the bias force `R(psi)^T b`,
/// with the bias constant.
fn model(v: &Vehicle, x: &State, tau: &Vector3<f64>, vc: &Vector2<f64>) -> State {
    let (s, c) = sin_cos(x[2]);
    let bias = Vector3::new(c * x[6] + s * x[7], -s * x[6] + c * x[7], x[8]);
    let pose_velocity: Vector6<f64> = x.fixed_rows::<6>(0).into();
    let d = v.derivative(&pose_velocity, &(tau + bias), vc);
    let mut out = State::zeros();
    out.fixed_rows_mut::<6>(0).copy_from(&d);
    out
}

/// The model's Jacobian by central differences (the quadratic drag's |.| has a kink that an
/// analytic Jacobian would have to pick a side of, too).
fn jacobian(v: &Vehicle, x: &State, tau: &Vector3<f64>, vc: &Vector2<f64>) -> Covariance {
    let mut f = Covariance::zeros();
    for j in 0..STATES {
        let h = 1e-6 * x[j].abs().max(1.0);
        let (mut up, mut down) = (*x, *x);
        up[j] += h;
        down[j] -= h;
        let col = (model(v, &up, tau, vc) - model(v, &down, tau, vc)) / (2.0 * h);
        f.set_column(j, &col);
    }
    f
}

/// Measurement noise variance floor, so that an exact channel's update stays finite.
const MIN_VARIANCE: f64 = 1e-12;

/// The EKF's sequential scalar updates with the channels that sampled this step: each
/// component is a state component, so its row of H is a unit vector.
fn ekf_update(run: &mut RunEstimate, sensors: &Sensors) {
    for q in [Quantity::Position, Quantity::Heading, Quantity::Velocity, Quantity::YawRate] {
        let Some(c) = sensors.channel(q) else { continue };
        if !run.sensors.sampled[q as usize] {
            continue;
        }
        // The channel's bias, constant over the run, is not in the state: counted as noise,
        // which keeps the filter from growing surer than a biased sensor allows (its NEES
        // is then about consistent, not exactly: a bias is not white).
        let r = c.sigma * c.sigma + c.bias_sigma * c.bias_sigma + MIN_VARIANCE;
        for &i in q.components() {
            let innovation = run.sensors.held[i] - run.x[i];
            let innovation = if i == 2 { wrap_angle(innovation) } else { innovation };
            let s = run.p[(i, i)] + r;
            let pi: State = run.p.column(i).into();
            run.x += pi * (innovation / s);
            // P - P_i P_i^T / S: each product is commutative, so P stays symmetric exactly.
            run.p -= pi * pi.transpose() / s;
        }
    }
}

/// `e^T P^-1 e` over the pose and velocity (heading error wrapped); NaN if P is not
/// positive definite.
fn nees(x: &State, p: &Covariance, truth: &[f64; 6]) -> f64 {
    let mut e = Vector6::from_fn(|i, _| truth[i] - x[i]);
    e[2] = wrap_angle(e[2]);
    let p6: SMatrix<f64, 6, 6> = p.fixed_view::<6, 6>(0, 0).into();
    match p6.cholesky() {
        Some(ch) => ch.l().solve_lower_triangular(&e).map_or(f64::NAN, |z| z.norm_squared()),
        None => f64::NAN,
    }
}

/// The passive observer's right-hand side: the model plus the injections of the innovations
/// `y` (`[x, y, psi, u, v, r]`, zero for a channel that is not fresh).
fn passive(
    v: &Vehicle,
    x: &State,
    tau: &Vector3<f64>,
    vc: &Vector2<f64>,
    gains: &[[f64; 3]; 3],
    velocity_gain: f64,
    y: &[f64; 6],
) -> State {
    let mut d = model(v, x, tau, vc);
    let [k2, k3, k4] = gains;
    let (s, c) = sin_cos(x[2]);
    // R(psi)^T K3 y: the earth-fixed injection into the body axes.
    let (ex, ey) = (k3[0] * y[0], k3[1] * y[1]);
    let body = Vector3::new(c * ex + s * ey, -s * ex + c * ey, k3[2] * y[2]);
    let accel = v.mass_inv() * body;
    for i in 0..3 {
        d[i] += k2[i] * y[i];
        d[3 + i] += accel[i] + velocity_gain * y[3 + i];
        d[6 + i] = k4[i] * y[i];
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::Channel;

    fn bank_parts() -> (Estimation, Vehicle) {
        let mut sensors = Sensors::perfect();
        for c in sensors.channels[..4].iter_mut() {
            *c = Some(Channel { rate_hz: Some(10.0), sigma: 0.05, bias_sigma: 0.0, dropout: 0.0, gaps: vec![] });
        }
        let ekf = EstimatorSpec::Ekf {
            force_noise: [1.0; 3],
            bias_noise: [0.1; 3],
            initial_sigma: [0.1, 0.02, 0.01, 0.01],
            bias_sigma: [5.0; 3],
        };
        (Estimation::new(sensors, Some(ekf), 0.01).unwrap(), Vehicle::paper())
    }

    #[test]
    fn the_jacobian_matches_a_finer_difference_and_the_model_its_parts() {
        let v = Vehicle::paper();
        let x = State::from_column_slice(&[1.0, -2.0, 0.7, 0.3, -0.2, 0.1, 3.0, -4.0, 1.0]);
        let (tau, vc) = (Vector3::new(10.0, -5.0, 2.0), Vector2::new(0.3, 0.2));
        let f = jacobian(&v, &x, &tau, &vc);
        for j in 0..STATES {
            let h = 1e-4;
            let (mut up, mut down) = (x, x);
            up[j] += h;
            down[j] -= h;
            let col = (model(&v, &up, &tau, &vc) - model(&v, &down, &tau, &vc)) / (2.0 * h);
            assert!((f.column(j) - col).norm() < 1e-5 * (1.0 + col.norm()), "column {j}");
        }
        // The bias in the body frame: at psi = 0 it is b itself.
        let mut x0 = State::zeros();
        x0[6] = 7.0;
        let d = model(&v, &x0, &Vector3::zeros(), &Vector2::zeros());
        let plain = v.derivative(&Vector6::zeros(), &Vector3::new(7.0, 0.0, 0.0), &Vector2::zeros());
        assert_eq!(d.fixed_rows::<6>(0), plain.fixed_rows::<6>(0));
    }

    #[test]
    fn phi_carries_a_small_error_as_the_model_step_does_to_second_order_in_dt() {
        // Phi = I + F dt + (F dt)^2 / 2 against the difference of two RK4 steps of the model
        // from states 1e-6 apart, in a current (its drag couples heading and velocity). F is
        // taken at the step's start, so Phi is right to O(dt^2): halving dt quarters the miss.
        let v = Vehicle::paper();
        let (tau, vc) = (Vector3::new(30.0, -10.0, 5.0), Vector2::new(0.25, 0.43));
        let x = State::from_column_slice(&[0.3, -0.2, 1.2, 0.05, -0.1, 0.2, 10.0, -5.0, 2.0]);
        let f = jacobian(&v, &x, &tau, &vc);
        let miss = |dt: f64| {
            let phi = Covariance::identity() + f * dt + f * dt * f * dt * 0.5;
            let step = |x: &State| rk4_step(x, dt, &|y: &State| model(&v, y, &tau, &vc));
            (0..STATES)
                .map(|j| {
                    let mut d = State::zeros();
                    d[j] = 1e-6;
                    ((step(&(x + d)) - step(&(x - d))) / 2e-6 - phi.column(j)).norm()
                })
                .fold(0.0, f64::max)
        };
        let (coarse, fine) = (miss(0.01), miss(0.005));
        assert!(coarse < 1e-3, "{coarse}");
        assert!(fine < coarse / 3.0, "{coarse} -> {fine}");
    }

    #[test]
    fn a_scalar_update_is_the_kalman_update_of_its_row() {
        let (spec, v) = bank_parts();
        let mut bank = EstimationBank::new(&spec, &v, 0.01, &[1], &Vector6::zeros());
        bank.predict(0, &[[0.0; 3]]);
        let before = bank.runs[0].clone();
        bank.observe(0, &[[0.2, 0.0, 0.0, 0.0, 0.0, 0.0]], &[[0.0, 0.0]]);
        // The batch form K = P H^T (H P H^T + R)^-1 over the 6 measured components at once.
        let h = SMatrix::<f64, 6, STATES>::from_fn(|r, c| if r == c { 1.0 } else { 0.0 });
        let r = SMatrix::<f64, 6, 6>::identity() * (0.05f64 * 0.05 + MIN_VARIANCE);
        let s = h * before.p * h.transpose() + r;
        let k = before.p * h.transpose() * s.try_inverse().unwrap();
        let z = SVector::<f64, 6>::from_column_slice(&bank.runs[0].sensors.held[..6]);
        let mut innov = z - h * before.x;
        innov[2] = wrap_angle(innov[2]);
        let x = before.x + k * innov;
        let p = (Covariance::identity() - k * h) * before.p;
        assert!((bank.runs[0].x - x).norm() < 1e-12, "{} vs {}", bank.runs[0].x, x);
        assert!((bank.runs[0].p - p).norm() < 1e-12 * p.norm());
    }
}

