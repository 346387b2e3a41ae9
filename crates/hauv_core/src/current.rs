//! Bounded first-order Gauss-Markov ocean current (paper Eqs. 21-25; docs/model.md §4).

use crate::describe::{Bounds, Described, ModelInfo, Param, Value, Values};
use crate::error::{angle, check, finite, positive, show, HauvError, Result, MAX_ANGLE};
use crate::lanes::{copy_lanes, Real};
use std::f64::consts::PI;

/// `x_dot = -mu (x - mean) + w`, w white noise of intensity sigma, clamped to [lo, hi].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussMarkov {
    pub mean: f64,
    pub mu: f64,
    pub sigma: f64,
    pub lo: f64,
    pub hi: f64,
}

/// The names a process's fields go by in errors: the mean, mu, sigma and the bounds (for
/// the current: hauv.Current's field names, so the message names what the user wrote).
pub struct ProcessNames {
    pub mean: &'static str,
    pub mu: &'static str,
    pub sigma: &'static str,
    pub bounds: &'static str,
}

impl GaussMarkov {
    pub fn validate(&self, names: &ProcessNames) -> Result<()> {
        finite(names.mean, self.mean)?;
        positive(names.mu, self.mu)?;
        check(names.sigma, self.sigma, |s| s >= 0.0, "must be finite and >= 0")?;
        finite(names.bounds, self.lo)?;
        finite(names.bounds, self.hi)?;
        if !(self.lo <= self.mean && self.mean <= self.hi) {
            return Err(HauvError::Parameter {
                name: names.bounds,
                value: format!("[{}, {}] around mean {}", self.lo, self.hi, self.mean),
                allowed: "lo <= mean <= hi",
            });
        }
        Ok(())
    }

    /// The exact discretisation over a step dt (docs/model.md):
    /// `x_{k+1} = mean + e^{-mu dt}(x_k - mean) + sigma sqrt((1 - e^{-2 mu dt}) / (2 mu)) n_k`.
    pub fn discretise(&self, dt: f64) -> DiscreteGaussMarkov {
        let decay = (-self.mu * dt).exp();
        let gain = self.sigma * ((1.0 - decay * decay) / (2.0 * self.mu)).sqrt();
        DiscreteGaussMarkov { mean: self.mean, decay, gain, lo: self.lo, hi: self.hi, draws: gain != 0.0 }
    }

    /// Stationary variance of the unclamped process, `sigma^2 / (2 mu)`.
    pub fn stationary_variance(&self) -> f64 {
        self.sigma * self.sigma / (2.0 * self.mu)
    }
}

/// A Gauss-Markov process discretised for one step length: of one run (`f64`), or of one
/// run per lane, each lane with its own numbers (a design may give each run its own mean).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteGaussMarkov<T = f64> {
    mean: T,
    decay: T,
    gain: T,
    lo: T,
    hi: T,
    /// Whether any lane's gain is not 0 (whether `next` uses its draw).
    draws: bool,
}

impl<T: Real> DiscreteGaussMarkov<T> {
    /// Lane `i` becomes lane `j` of `from`.
    fn copy_lane(&mut self, i: usize, from: &Self, j: usize) {
        let Self { mean, decay, gain, lo, hi, draws } = self;
        copy_lanes([mean, decay, gain, lo, hi], [&from.mean, &from.decay, &from.gain, &from.lo, &from.hi], i, j);
        // Whether any lane draws: the lane's own gain now counts.
        *draws |= from.draws;
    }

    /// The next value after `x` for the standard normal draw `n` (one run, or one per lane).
    #[inline(always)]
    pub fn next(&self, x: T, n: T) -> T {
        let held = self.mean + self.decay * (x - self.mean);
        if !self.draws {
            // sigma = 0 is the deterministic case: n is not used (the kernel draws none).
            return held;
        }
        // A lane of gain 0 among lanes that draw gets held + 0: held itself, which the
        // bounds (around the mean) leave as it is.
        (held + self.gain * n).simd_max(self.lo).simd_min(self.hi)
    }

    /// Whether `next` uses its draw.
    pub fn draws(&self) -> bool {
        self.draws
    }

    /// One lane per process of `lanes` (`T::LANES` of them).
    fn gather(lanes: &[DiscreteGaussMarkov]) -> Self {
        let lane = |f: fn(&DiscreteGaussMarkov) -> f64| {
            let mut v = T::splat(f(&lanes[0]));
            for (i, p) in lanes.iter().enumerate().skip(1) {
                v.replace(i, f(p));
            }
            v
        };
        Self {
            mean: lane(|p| p.mean),
            decay: lane(|p| p.decay),
            gain: lane(|p| p.gain),
            lo: lane(|p| p.lo),
            hi: lane(|p| p.hi),
            draws: lanes.iter().any(|p| p.draws),
        }
    }
}

/// The ocean current: speed V and direction psi_c (radians), each Gauss-Markov.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentModel {
    pub speed: GaussMarkov,
    pub direction: GaussMarkov,
}

/// The bound on angles in degrees, as a parameter's range: 5.7e7 deg, just inside
/// `MAX_ANGLE` (1e6 rad = 5.73e7 deg), so that no angle within it leaves it in radians.
pub(crate) const ANGLE_DEG: Bounds = Bounds::closed(-5.7e7, 5.7e7);
const _: () = assert!(5.7e7 * PI / 180.0 < MAX_ANGLE);
pub(crate) const ANGLE_DEG_ALLOWED: &str =
    "angles must be finite with |angle| <= 5.7e7 deg (1e6 rad), where double-precision trigonometry still resolves 1e-10 rad";
const NONNEGATIVE: Bounds = Bounds::closed(0.0, f64::MAX);
const POSITIVE: Bounds = Bounds::open_closed(0.0, f64::MAX);

impl Described for CurrentModel {
    const INFO: &'static ModelInfo = &ModelInfo {
        kind: "gauss_markov",
        name: "Current",
        short: "gauss_markov",
        doc: "The ocean current (paper Eqs. 21-25): its speed V (m/s) and the direction psi_c it flows towards \
              (deg from north, x) each follow x_dot = -mu (x - mean) + w, w white noise of intensity sigma, \
              clamped to its bounds, and start at their means. Bounds left as None follow the mean: \
              mean +-20 % (speed) and mean +-10 deg (direction), so `dataclasses.replace(current, speed=...)` \
              moves them too. A sigma of 0 gives a constant current.",
        params: &[
            Param::real("speed", Some(0.5), NONNEGATIVE, "m/s", "the mean speed V", "current speed must be finite and >= 0"),
            Param::real("direction_deg", Some(60.0), ANGLE_DEG, "deg", "the mean direction psi_c the current flows towards", ANGLE_DEG_ALLOWED),
            Param::real("speed_mu", Some(0.05), POSITIVE, "1/s", "mu of the speed, its rate of return to the mean", "must be finite and > 0"),
            Param::real("speed_sigma", Some(0.02), NONNEGATIVE, "m/s/sqrt(s)", "sigma of the speed, the intensity of its noise", "must be finite and >= 0"),
            Param::optional_range("speed_bounds", NONNEGATIVE, "m/s", "the bounds the speed is clamped to (None: mean +-20 %)", "the speed bounds must be finite and >= 0"),
            Param::real("direction_mu", Some(0.05), POSITIVE, "1/s", "mu of the direction", "must be finite and > 0"),
            Param::real("direction_sigma_deg", Some(2.0), NONNEGATIVE, "deg/sqrt(s)", "sigma of the direction", "must be finite and >= 0"),
            Param::optional_range("direction_bounds_deg", ANGLE_DEG, "deg", "the bounds the direction is clamped to (None: mean +-10 deg)", ANGLE_DEG_ALLOWED),
        ],
    };

    /// Degrees to radians here, after the bounds that follow the mean are filled in (in
    /// degrees, as the user reads them).
    fn from_values(v: &Values) -> Result<Self> {
        let (speed, direction) = (v.real("speed"), v.real("direction_deg"));
        let ((s_lo, s_hi), (d_lo, d_hi)) = Self::ranges(v);
        if !(d_lo <= direction && direction <= d_hi) {
            return Err(HauvError::Parameter {
                name: "direction_bounds_deg",
                value: format!(
                    "({}, {}) around the mean direction_deg = {}",
                    show(d_lo),
                    show(d_hi),
                    show(direction)
                ),
                allowed: "must hold the mean (lo <= mean <= hi)",
            });
        }
        let c = Self {
            speed: GaussMarkov {
                mean: speed,
                mu: v.real("speed_mu"),
                sigma: v.real("speed_sigma"),
                lo: s_lo,
                hi: s_hi,
            },
            direction: GaussMarkov {
                mean: direction.to_radians(),
                mu: v.real("direction_mu"),
                sigma: v.real("direction_sigma_deg").to_radians(),
                lo: d_lo.to_radians(),
                hi: d_hi.to_radians(),
            },
        };
        c.validate()?;
        Ok(c)
    }
}

impl CurrentModel {
    /// The bounds the speed (m/s) and the direction (deg) are clamped to: those given, or
    /// mean +-20 % and mean +-10 deg.
    pub fn ranges(v: &Values) -> ((f64, f64), (f64, f64)) {
        let (speed, direction) = (v.real("speed"), v.real("direction_deg"));
        (
            v.range("speed_bounds").unwrap_or((0.8 * speed, 1.2 * speed)),
            v.range("direction_bounds_deg").unwrap_or((direction - 10.0, direction + 10.0)),
        )
    }

    /// The declared defaults around a mean speed (m/s) and direction (rad): mu 0.05 1/s,
    /// sigma 0.02 m/s/sqrt(s) and 2 deg/sqrt(s), bounds mean +-20 % and mean +-10 deg.
    pub fn gauss_markov(speed: f64, direction: f64) -> Self {
        let given = [("speed", Value::Real(speed)), ("direction_deg", Value::Real(direction.to_degrees()))];
        let mut c = Self::from_pairs(&given).unwrap_or(Self::constant_unchecked(speed, direction));
        // The mean in radians as given (degrees and back would round it).
        c.direction.mean = direction;
        c
    }

    /// A current the check refused, kept as given so that `validate` names what is wrong.
    fn constant_unchecked(speed: f64, direction: f64) -> Self {
        let mu = Self::INFO.default_real("speed_mu").unwrap_or(1.0);
        let p = |mean: f64| GaussMarkov { mean, mu, sigma: 0.0, lo: mean, hi: mean };
        Self { speed: p(speed), direction: p(direction) }
    }

    /// A constant current: the same processes with sigma 0, starting at their means.
    pub fn constant(speed: f64, direction: f64) -> Self {
        let mut c = Self::gauss_markov(speed, direction);
        c.speed.sigma = 0.0;
        c.direction.sigma = 0.0;
        c
    }

    pub fn validate(&self) -> Result<()> {
        check("speed", self.speed.mean, |v| v >= 0.0, "current speed must be finite and >= 0")?;
        self.speed.validate(&ProcessNames {
            mean: "speed",
            mu: "speed_mu",
            sigma: "speed_sigma",
            bounds: "speed_bounds",
        })?;
        check("speed_bounds", self.speed.lo, |v| v >= 0.0, "the lower speed bound must be >= 0")?;
        // In radians here (the Python side converts from degrees).
        let names = ProcessNames {
            mean: "direction_deg",
            mu: "direction_mu",
            sigma: "direction_sigma_deg",
            bounds: "direction_bounds_deg",
        };
        self.direction.validate(&names)?;
        angle(names.mean, self.direction.mean)?;
        angle(names.bounds, self.direction.lo)?;
        angle(names.bounds, self.direction.hi).map(|_| ())
    }

    /// The per-run state (one run, or one per lane), starting at the means (docs/model.md:
    /// each process starts at its mean).
    pub fn start<T: Real>(&self, dt: f64) -> CurrentState<T> {
        Self::start_lanes(&vec![*self; T::LANES], dt)
    }

    /// The state of one run per lane, lane i under `models[i]` (`T::LANES` of them).
    pub fn start_lanes<T: Real>(models: &[CurrentModel], dt: f64) -> CurrentState<T> {
        assert_eq!(models.len(), T::LANES, "one current model per lane");
        let speed: Vec<DiscreteGaussMarkov> = models.iter().map(|m| m.speed.discretise(dt)).collect();
        let direction: Vec<DiscreteGaussMarkov> = models.iter().map(|m| m.direction.discretise(dt)).collect();
        let (speed_step, direction_step) =
            (DiscreteGaussMarkov::<T>::gather(&speed), DiscreteGaussMarkov::<T>::gather(&direction));
        CurrentState { speed: speed_step.mean, direction: direction_step.mean, speed_step, direction_step }
    }
}

/// The current as a run sees it (or L runs, one per lane), advanced once per integration step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurrentState<T> {
    pub speed: T,
    pub direction: T,
    speed_step: DiscreteGaussMarkov<T>,
    direction_step: DiscreteGaussMarkov<T>,
}

impl<T: Real> CurrentState<T> {
    /// One step with this step's normal pair (speed's, direction's).
    #[inline(always)]
    pub fn advance(&mut self, (n_speed, n_direction): (T, T)) {
        self.speed = self.speed_step.next(self.speed, n_speed);
        self.direction = self.direction_step.next(self.direction, n_direction);
    }

    /// Whether the current is random at all (a constant one needs no draws).
    pub fn draws(&self) -> bool {
        self.speed_step.draws() || self.direction_step.draws()
    }

    /// Lane `i` becomes lane `j` of `from`: its current's value and model (a vehicle
    /// started again in place).
    pub fn copy_lane(&mut self, i: usize, from: &Self, j: usize) {
        let Self { speed, direction, speed_step, direction_step } = self;
        copy_lanes([speed, direction], [&from.speed, &from.direction], i, j);
        speed_step.copy_lane(i, &from.speed_step, j);
        direction_step.copy_lane(i, &from.direction_step, j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::normals::Normals;

    #[test]
    fn stays_in_bounds() {
        let mut c = CurrentModel::gauss_markov(0.5, 1.0);
        c.speed.sigma = 0.5; // loud enough to hit the bounds often
        c.direction.sigma = 0.5;
        let mut st = c.start::<f64>(0.01);
        let mut normals = Normals::new(7);
        let (mut hit_lo, mut hit_hi) = (false, false);
        for _ in 0..200_000 {
            st.advance(normals.next_pair());
            assert!(st.speed >= 0.4 && st.speed <= 0.6);
            assert!((st.direction - 1.0).abs() <= 10f64.to_radians() + 1e-15);
            hit_lo |= st.speed == 0.4;
            hit_hi |= st.speed == 0.6;
        }
        assert!(hit_lo && hit_hi, "the test must exercise the clamp");
    }

    #[test]
    fn stationary_variance_matches_closed_form() {
        // Bounds far away so that clamping does not matter: sample variance over a long
        // run (many correlation times 1/mu) against sigma^2 / (2 mu).
        let gm = GaussMarkov { mean: 1.0, mu: 0.5, sigma: 0.2, lo: -1e9, hi: 1e9 };
        let step = gm.discretise(0.1);
        let mut normals = Normals::new(11);
        let mut x = gm.mean;
        let n = 2_000_000;
        let (mut sum, mut sum2) = (0.0, 0.0);
        for _ in 0..n {
            x = step.next(x, normals.next_pair().0);
            sum += x;
            sum2 += x * x;
        }
        let mean = sum / n as f64;
        let var = sum2 / n as f64 - mean * mean;
        let expect = gm.stationary_variance(); // 0.04
                                               // 200 s / 2 s correlation time ~ 100 000 independent samples: ~0.5 % standard error.
        assert!((var / expect - 1.0).abs() < 0.03, "var {var} vs {expect}");
        assert!((mean - 1.0).abs() < 0.01);
    }

    #[test]
    fn lag_one_autocorrelation_is_the_decay() {
        // The discretisation's defining property: corr(x_k, x_{k+1}) = exp(-mu dt). Any other
        // decay (a wrong sign or a dt-free formula) gives the same variance but fails here.
        let gm = GaussMarkov { mean: 0.0, mu: 0.8, sigma: 0.3, lo: -1e9, hi: 1e9 };
        let dt = 0.25;
        let step = gm.discretise(dt);
        let mut normals = Normals::new(5);
        let mut x = 0.0;
        let (mut sxx, mut sxy, n) = (0.0, 0.0, 1_000_000);
        for _ in 0..n {
            // The direction's draw (the second of each pair) this time.
            let y = step.next(x, normals.next_pair().1);
            sxx += x * x;
            sxy += x * y;
            x = y;
        }
        let rho = sxy / sxx;
        let expect = (-gm.mu * dt).exp(); // 0.8187
                                          // ~1e6 samples, correlation time 1.25 s = 5 steps: standard error ~ 1e-3.
        assert!((rho - expect).abs() < 5e-3, "lag-1 correlation {rho} vs exp(-mu dt) = {expect}");
    }

    #[test]
    fn constant_current_is_constant_and_draws_nothing() {
        let c = CurrentModel::constant(0.5, 0.3);
        let mut st = c.start::<f64>(0.01);
        assert!(!st.draws());
        assert!(CurrentModel::gauss_markov(0.5, 0.3).start::<f64>(0.01).draws());
        for k in 0..100 {
            st.advance((k as f64 - 50.0, 3.0));
        }
        assert_eq!(st.speed, 0.5);
        assert_eq!(st.direction, 0.3);
    }

    #[test]
    fn rejects_negative_speed() {
        let c = CurrentModel::constant(-0.1, 0.0);
        assert!(c.validate().unwrap_err().to_string().contains("speed"));
    }

    #[test]
    fn rejects_absurd_direction() {
        let far = CurrentModel::constant(0.5, 1e20);
        assert!(far.validate().unwrap_err().to_string().starts_with("direction_deg = 1e20"));
        assert!(CurrentModel::gauss_markov(0.5, -1e6 + 1.0).validate().is_ok());
    }
}
