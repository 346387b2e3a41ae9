//! Thruster failures (docs/model.md §6): from a step on, a thruster delivers only a
//! fraction of its limits (a loss), sticks at or runs away to a fixed force (stuck,
//! drive-off), or drops out and back in with a fixed period (intermittent); from a later
//! step on, the allocator knows it: after a fixed delay, or once a residual detector has seen
//! the thruster give other than it was asked (thruster_dynamics.rs).

use crate::error::{check, HauvError, Result};
use rand::Rng;
use rand_distr::{Distribution, StandardUniform};

/// The most failures one scenario may list (one more may be drawn per Monte Carlo run).
pub const MAX_FAULTS: usize = 8;

/// What a failed thruster does (docs/model.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FaultKind {
    /// It can deliver only `remaining` times its limits (0: dead). `value` is unused.
    #[default]
    Loss,
    /// It gives `value` (a signed fraction of its limit in that direction, in [-1, 1])
    /// whatever it is asked. `remaining` is unused.
    Stuck,
    /// Runaway: as `Stuck` in the plant (`value` of full thrust whatever it is asked).
    DriveOff,
    /// Dead for the first `value / 2` s from `at`, working (at its full limits) for the next
    /// `value / 2`, and so on: period `value` s, duty 50 %. `remaining` is unused.
    Intermittent,
}

impl FaultKind {
    pub const NAMES: &'static str = "\"loss\", \"stuck\", \"drive_off\", \"intermittent\"";

    pub fn name(self) -> &'static str {
        match self {
            Self::Loss => "loss",
            Self::Stuck => "stuck",
            Self::DriveOff => "drive_off",
            Self::Intermittent => "intermittent",
        }
    }
}

impl std::str::FromStr for FaultKind {
    type Err = HauvError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "loss" => Ok(Self::Loss),
            "stuck" => Ok(Self::Stuck),
            "drive_off" => Ok(Self::DriveOff),
            "intermittent" => Ok(Self::Intermittent),
            _ => Err(HauvError::Choice { name: "kind", value: s.to_string(), allowed: Self::NAMES }),
        }
    }
}

/// How a failure becomes known without a fixed delay: from each thruster's residual, the
/// force it was commanded (clamped to the limits the allocator believes, through its nominal
/// lag) less the force it delivers, as its telemetry reports it (assumed exact: ESC current
/// or RPM through the thruster's curve). Where the residual's magnitude has exceeded
/// `threshold` times the thruster's larger limit at every step for `hold` s (the steps in
/// `hold`, at least one: [`Self::hold_steps`]), the
/// allocator knows the thruster's state from the next step on (docs/model.md §6 states the
/// bound on the time this takes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualDetector {
    /// A fraction of the thruster's larger limit, in (0, 1].
    pub threshold: f64,
    /// For how long, in s, in [0, 1e6].
    pub hold: f64,
}

impl ResidualDetector {
    pub fn validate(&self) -> Result<()> {
        check("threshold", self.threshold, |v| v > 0.0 && v <= 1.0, "a residual detector's threshold is a fraction of the thruster's larger limit, in (0, 1]")?;
        check("hold", self.hold, |v| (0.0..=1e6).contains(&v), "a residual detector's hold is a time in [0, 1e6] s")?;
        Ok(())
    }

    /// The steps in a row its residual must exceed the threshold: the least k >= 1 with
    /// k dt >= hold.
    pub fn hold_steps(&self, dt: f64) -> usize {
        first_step_at(self.hold, dt).max(1)
    }
}

/// Thruster `thruster` (from 0) fails as `kind` says from the first step k with
/// `k dt >= at` (a loss: it can deliver only `remaining` times its limits); from the first
/// step with `k dt >= at + known_after` the allocator allocates within the limits it
/// knows (`known_after = None`: it never learns): a loss's reduced limits, a stuck or
/// drive-off thruster's force as a constant (its box is that one force), an intermittent
/// one as dead. With a `detector`, it learns when the detector says instead, and
/// `known_after` is not used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrusterFault {
    pub thruster: usize,
    pub at: f64,
    pub remaining: f64,
    pub known_after: Option<f64>,
    pub kind: FaultKind,
    /// Stuck and drive-off: the signed fraction of full thrust; intermittent: the period, s.
    pub value: f64,
    pub detector: Option<ResidualDetector>,
}

impl ThrusterFault {
    pub fn validate(&self, thrusters: usize) -> Result<()> {
        if self.thruster >= thrusters {
            return Err(HauvError::Parameter {
                name: "thruster",
                value: self.thruster.to_string(),
                allowed: "a fault's thruster index must be in [0, number of thrusters)",
            });
        }
        check("at", self.at, |v| v >= 0.0, "a fault's time must be finite and >= 0 (s)")?;
        check("remaining", self.remaining, |v| (0.0..1.0).contains(&v), "must be in [0, 1) (0: dead)")?;
        if let Some(k) = self.known_after {
            check("known_after", k, |v| v >= 0.0, "must be finite and >= 0 (s), or None: never known")?;
        }
        if let Some(d) = self.detector {
            d.validate()?;
        }
        match self.kind {
            FaultKind::Loss => Ok(()),
            FaultKind::Stuck | FaultKind::DriveOff => check(
                "value",
                self.value,
                |v| (-1.0..=1.0).contains(&v),
                "a stuck or drive-off thruster's value is the signed fraction of full thrust it gives, in [-1, 1]",
            )
            .map(|_| ()),
            FaultKind::Intermittent => check(
                "value",
                self.value,
                |v| v >= 1e-6,
                "an intermittent thruster's value is its period, finite and >= 1e-6 (s)",
            )
            .map(|_| ()),
        }
    }

    /// A loss (today's failure): `remaining` of the limits left.
    pub const fn loss(thruster: usize, at: f64, remaining: f64, known_after: Option<f64>) -> Self {
        Self { thruster, at, remaining, known_after, kind: FaultKind::Loss, value: 0.0, detector: None }
    }

    /// The steps from which the fault acts and is known after its delay (`usize::MAX`:
    /// never, or when its detector says).
    pub fn steps(&self, dt: f64) -> (usize, usize) {
        let delay = if self.detector.is_some() { None } else { self.known_after };
        let known = delay.map_or(usize::MAX, |k| first_step_at(self.at + k, dt));
        (first_step_at(self.at, dt), known)
    }
}

/// An intermittent failure's period against the time step: at least 2 dt, so that each half
/// of it spans at least one step (shorter, it would alias).
pub fn check_period(kind: FaultKind, value: f64, dt: f64) -> Result<()> {
    if kind == FaultKind::Intermittent && !(value >= 2.0 * dt) {
        return Err(HauvError::Parameter {
            name: "value",
            value: value.to_string(),
            allowed:
                "an intermittent thruster's period must be at least 2 dt (s): each half of it at least a step",
        });
    }
    Ok(())
}

/// The first step k with `k dt >= t`, in the arithmetic the rule is stated in: `ceil(t / dt)`
/// can be off by one when `t / dt` rounds across an integer.
pub fn first_step_at(t: f64, dt: f64) -> usize {
    let mut k = (t / dt).ceil().max(0.0);
    // Beyond 2^52 steps k +- 1 is k again, and no run is that long (Scenario allows 1e9):
    // the event never comes.
    // (k is never NaN: t and dt are finite and dt > 0.)
    if k >= 4_503_599_627_370_496.0 {
        return usize::MAX;
    }
    while k > 0.0 && (k - 1.0) * dt >= t {
        k -= 1.0;
    }
    while k * dt < t {
        k += 1.0;
    }
    k as usize
}

/// The most kinds a random fault draws among (there are four).
pub const MAX_KINDS: usize = 4;

/// A failure drawn per Monte Carlo run, from the run's own seed: which thruster (uniform
/// over the layout), when (uniform over `at`), of which kind (uniform over `kinds`) with
/// which value (uniform over that kind's range), and, with a delay, after how long it is
/// known (uniform over `known_after`). Five uniforms are drawn whatever is fixed, in that
/// order, so that the thruster and time of a run do not depend on the kinds or ranges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomFault {
    pub at: (f64, f64),
    pub remaining: f64,
    pub known_after: Option<(f64, f64)>,
    /// Each kind with its value's range (lo, hi); `kinds[..kinds_len]` are drawn among.
    pub kinds: [(FaultKind, (f64, f64)); MAX_KINDS],
    pub kinds_len: usize,
    pub detector: Option<ResidualDetector>,
}

impl RandomFault {
    /// Every run's failure of one kind with one value and one delay (only the thruster and
    /// the time are drawn).
    pub fn single(at: (f64, f64), remaining: f64, known_after: Option<f64>, kind: FaultKind, value: f64) -> Self {
        let mut kinds = [(FaultKind::Loss, (0.0, 0.0)); MAX_KINDS];
        kinds[0] = (kind, (value, value));
        Self { at, remaining, known_after: known_after.map(|k| (k, k)), kinds, kinds_len: 1, detector: None }
    }

    pub fn validate(&self, thrusters: usize, duration: f64) -> Result<()> {
        let (a, b) = self.at;
        if !(a.is_finite() && b.is_finite() && 0.0 <= a && a <= b && b <= duration) {
            return Err(HauvError::Parameter {
                name: "at",
                value: format!("({a}, {b})"),
                allowed: "a random fault's interval (lo, hi) must satisfy 0 <= lo <= hi <= duration",
            });
        }
        if !(1..=MAX_KINDS).contains(&self.kinds_len) {
            return Err(HauvError::Parameter {
                name: "kind",
                value: format!("{} kinds", self.kinds_len),
                allowed: "a random fault draws among 1 to 4 kinds",
            });
        }
        let ordered = |name: &'static str, (lo, hi): (f64, f64)| {
            if lo <= hi {
                Ok(())
            } else {
                Err(HauvError::Parameter { name, value: format!("({lo}, {hi})"), allowed: "a range (lo, hi) must have lo <= hi" })
            }
        };
        if let Some(k) = self.known_after {
            ordered("known_after", k)?;
        }
        for &(kind, range) in &self.kinds[..self.kinds_len] {
            ordered("value", range)?;
            // Both ends of each range, as a fault of its own.
            for (value, known_after) in [(range.0, self.known_after.map(|k| k.0)), (range.1, self.known_after.map(|k| k.1))] {
                let f = ThrusterFault { thruster: 0, at: a, remaining: self.remaining, known_after, kind, value, detector: self.detector };
                f.validate(thrusters)?;
            }
        }
        Ok(())
    }

    /// The kinds it may draw, with their value ranges.
    pub fn kinds(&self) -> &[(FaultKind, (f64, f64))] {
        &self.kinds[..self.kinds_len]
    }

    /// This run's failure.
    pub fn draw<R: Rng + ?Sized>(&self, thrusters: usize, rng: &mut R) -> ThrusterFault {
        let mut u = [0.0f64; 5];
        for x in u.iter_mut() {
            *x = StandardUniform.sample(rng);
        }
        let pick = |r: f64, n: usize| ((r * n as f64) as usize).min(n - 1);
        // Exactly lo when lo == hi, whatever r is.
        let within = |(lo, hi): (f64, f64), r: f64| if lo == hi { lo } else { lo + (hi - lo) * r };
        let (kind, values) = self.kinds[pick(u[2], self.kinds_len)];
        ThrusterFault {
            thruster: pick(u[0], thrusters),
            at: within(self.at, u[1]),
            remaining: self.remaining,
            known_after: self.known_after.map(|k| within(k, u[4])),
            kind,
            value: within(values, u[3]),
            detector: self.detector,
        }
    }
}

/// The failures of one scenario, in fixed-size storage (scenarios are `Copy`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Faults {
    faults: [ThrusterFault; MAX_FAULTS],
    len: usize,
}

impl Default for Faults {
    fn default() -> Self {
        Self::none()
    }
}

impl Faults {
    pub const fn none() -> Self {
        let f = ThrusterFault::loss(0, 0.0, 0.0, None);
        Self { faults: [f; MAX_FAULTS], len: 0 }
    }

    pub fn new(faults: &[ThrusterFault]) -> Result<Self> {
        if faults.len() > MAX_FAULTS {
            return Err(HauvError::Parameter {
                name: "faults",
                value: format!("{} faults", faults.len()),
                allowed: "a scenario lists at most 8 faults",
            });
        }
        let mut out = Self::none();
        out.faults[..faults.len()].copy_from_slice(faults);
        out.len = faults.len();
        Ok(out)
    }

    pub fn as_slice(&self) -> &[ThrusterFault] {
        &self.faults[..self.len]
    }

    pub fn validate(&self, thrusters: usize) -> Result<()> {
        self.as_slice().iter().try_for_each(|f| f.validate(thrusters))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn first_step_is_the_least_k_with_k_dt_at_least_t() {
        for (t, dt) in [(10.0, 0.01), (0.3, 0.1), (0.0, 0.01), (1e-12, 0.01), (7.77, 0.03), (0.7, 0.1)] {
            let k = first_step_at(t, dt);
            assert!(k as f64 * dt >= t, "{t} {dt}: {k}");
            assert!(k == 0 || (k as f64 - 1.0) * dt < t, "{t} {dt}: {k}");
        }
        // 0.7 / 0.1 = 6.999999999999999 in f64, and 7 * 0.1 = 0.7000000000000001 >= 0.7.
        assert_eq!(first_step_at(0.7, 0.1), 7);
        assert_eq!(first_step_at(0.3, 0.1), 3);
        // Far beyond any run: never (and no endless loop where k + 1 == k).
        assert_eq!(first_step_at(3e15, 0.01), usize::MAX);
        assert_eq!(first_step_at(f64::MAX, 1e-300), usize::MAX);
    }

    #[test]
    fn random_faults_cover_every_thruster_and_the_interval() {
        let rf = RandomFault::single((5.0, 30.0), 0.0, Some(0.5), FaultKind::Loss, 0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut seen = [0usize; 6];
        for _ in 0..6000 {
            let f = rf.draw(6, &mut rng);
            seen[f.thruster] += 1;
            assert!((5.0..=30.0).contains(&f.at));
        }
        assert!(seen.iter().all(|&c| (850..1150).contains(&c)), "{seen:?}");
    }

    #[test]
    fn bad_faults_name_the_field() {
        let ok = ThrusterFault::loss(2, 10.0, 0.0, Some(0.5));
        let err = |f: ThrusterFault| f.validate(4).unwrap_err().to_string();
        assert!(err(ThrusterFault { thruster: 4, ..ok }).starts_with("thruster"));
        assert!(err(ThrusterFault { at: -1.0, ..ok }).starts_with("at"));
        assert!(err(ThrusterFault { remaining: 1.0, ..ok }).starts_with("remaining"));
        assert!(err(ThrusterFault { known_after: Some(-0.1), ..ok }).starts_with("known_after"));
        let stuck = ThrusterFault { kind: FaultKind::Stuck, value: 0.5, ..ok };
        assert!(stuck.validate(4).is_ok());
        assert!(err(ThrusterFault { value: 1.5, ..stuck }).starts_with("value"));
        assert!(
            err(ThrusterFault { value: f64::NAN, kind: FaultKind::DriveOff, ..stuck }).starts_with("value")
        );
        assert!(
            err(ThrusterFault { value: 0.0, kind: FaultKind::Intermittent, ..stuck }).starts_with("value")
        );
        assert!("jammed".parse::<FaultKind>().unwrap_err().to_string().starts_with("unknown kind"));
        let rf = RandomFault::single((5.0, 30.0), 0.0, None, FaultKind::Loss, 0.0);
        assert!(rf.validate(4, 20.0).unwrap_err().to_string().starts_with("at"));
        assert!(rf.validate(4, 60.0).is_ok());
        assert!(RandomFault::single((5.0, 30.0), 0.0, None, FaultKind::Stuck, -2.0)
            .validate(4, 60.0)
            .unwrap_err()
            .to_string()
            .starts_with("value"));
        // Either end of a drawn range, and a range's order.
        let mut mixed = rf;
        mixed.kinds[1] = (FaultKind::Intermittent, (0.5, 0.0));
        mixed.kinds_len = 2;
        assert!(mixed.validate(4, 60.0).unwrap_err().to_string().starts_with("value"));
        mixed.kinds[1] = (FaultKind::Stuck, (0.5, 1.5));
        assert!(mixed.validate(4, 60.0).unwrap_err().to_string().starts_with("value"));
        mixed.kinds[1] = (FaultKind::Stuck, (-0.5, 0.5));
        assert!(mixed.validate(4, 60.0).is_ok());
        assert!(RandomFault { known_after: Some((0.5, 0.1)), ..mixed }.validate(4, 60.0).unwrap_err().to_string().starts_with("known_after"));
        assert!(RandomFault { kinds_len: 0, ..mixed }.validate(4, 60.0).unwrap_err().to_string().starts_with("kind"));
        let bad = ResidualDetector { threshold: 0.0, hold: 0.1 };
        assert!(err(ThrusterFault { detector: Some(bad), ..ok }).starts_with("threshold"));
        let bad = ResidualDetector { threshold: 0.1, hold: -1.0 };
        assert!(err(ThrusterFault { detector: Some(bad), ..ok }).starts_with("hold"));
        assert_eq!(ResidualDetector { threshold: 0.1, hold: 0.1 }.hold_steps(0.01), 10);
        assert_eq!(ResidualDetector { threshold: 0.1, hold: 0.0 }.hold_steps(0.01), 1);
    }

    #[test]
    fn a_mixture_draws_every_kind_value_and_delay_and_the_same_thruster_and_time() {
        let one = RandomFault::single((5.0, 30.0), 0.0, Some(0.5), FaultKind::Loss, 0.0);
        let mut mix = one;
        mix.kinds = [
            (FaultKind::Loss, (0.0, 0.0)),
            (FaultKind::Stuck, (-1.0, 1.0)),
            (FaultKind::DriveOff, (1.0, 1.0)),
            (FaultKind::Intermittent, (0.2, 2.0)),
        ];
        mix.kinds_len = 4;
        mix.known_after = Some((0.1, 1.0));
        let (mut a, mut b) = (rand_chacha::ChaCha8Rng::seed_from_u64(9), rand_chacha::ChaCha8Rng::seed_from_u64(9));
        let mut count = [0usize; 4];
        for _ in 0..4000 {
            let (f, g) = (one.draw(6, &mut a), mix.draw(6, &mut b));
            assert_eq!((f.thruster, f.at.to_bits()), (g.thruster, g.at.to_bits()));
            assert_eq!(f.known_after, Some(0.5));
            assert!((0.1..=1.0).contains(&g.known_after.unwrap()));
            let slot = mix.kinds().iter().position(|k| k.0 == g.kind).unwrap();
            count[slot] += 1;
            let (lo, hi) = mix.kinds[slot].1;
            assert!((lo..=hi).contains(&g.value), "{g:?}");
        }
        assert!(count.iter().all(|&c| (850..1150).contains(&c)), "{count:?}");
    }
}
