//! What the vehicle measures (docs/model.md §13): position, heading, body velocity, yaw rate
//! and, optionally, the current, each a channel with its rate, white noise, a bias drawn per
//! run and dropouts. Each channel of a run draws from a ChaCha8 stream of its own
//! ([`crate::seeds::sensor_generator`]), every draw made whatever the channel's settings (a
//! zero sigma scales its normal to nothing): adding sensors changes none of a run's other
//! draws, and one channel's settings never move another channel's noise.

use crate::error::{check, HauvError, Result};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal, StandardUniform};

/// The quantities a channel can measure, in the order of [`Sensors::channels`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Earth-fixed (x, y), m (USBL, or a DVL-aided position).
    Position = 0,
    /// Heading psi, rad (compass, INS).
    Heading = 1,
    /// Body velocity (u, v), m/s (DVL bottom track).
    Velocity = 2,
    /// Yaw rate r, rad/s (gyro).
    YawRate = 3,
    /// Earth-fixed current (V_x, V_y), m/s (an ADCP); handed to the law and the estimator.
    Current = 4,
}

/// Components of a measurement vector: the state `[x, y, psi, u, v, r]` then the current.
pub const MEASURED: usize = 8;

impl Quantity {
    pub const ALL: [Quantity; 5] = [Self::Position, Self::Heading, Self::Velocity, Self::YawRate, Self::Current];

    /// Where its components sit in a measurement vector.
    pub const fn components(self) -> &'static [usize] {
        match self {
            Self::Position => &[0, 1],
            Self::Heading => &[2],
            Self::Velocity => &[3, 4],
            Self::YawRate => &[5],
            Self::Current => &[6, 7],
        }
    }
}

/// One sensor: what it adds to the truth, and when it answers.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// Samples per second; `None`: every control step.
    pub rate_hz: Option<f64>,
    /// Standard deviation of each sample's white noise, per component (SI: m, rad, m/s, rad/s).
    pub sigma: f64,
    /// Standard deviation of each component's bias, drawn once per run.
    pub bias_sigma: f64,
    /// Probability that a sample is lost.
    pub dropout: f64,
    /// Intervals `[start, end)` (s) in which the sensor gives nothing.
    pub gaps: Vec<[f64; 2]>,
}

impl Channel {
    /// A channel that samples every step, exactly.
    pub fn exact() -> Self {
        Self { rate_hz: None, sigma: 0.0, bias_sigma: 0.0, dropout: 0.0, gaps: Vec::new() }
    }

    /// Whether it gives the truth at every step.
    pub fn is_exact(&self) -> bool {
        self.rate_hz.is_none() && self.sigma == 0.0 && self.bias_sigma == 0.0 && self.dropout == 0.0 && self.gaps.is_empty()
    }

    pub fn validate(&self, dt: f64) -> Result<()> {
        if let Some(rate) = self.rate_hz {
            check("rate_hz", rate, |r| r > 0.0, "must be finite and > 0 (samples per second), or None: every step")?;
            if rate * dt > 1.0 + 1e-9 {
                return Err(HauvError::Parameter {
                    name: "rate_hz",
                    value: rate.to_string(),
                    allowed: "a sensor cannot sample faster than the control rate 1/dt (give None for every step)",
                });
            }
        }
        check("sigma", self.sigma, |s| s >= 0.0, "must be finite and >= 0")?;
        check("bias_sigma", self.bias_sigma, |s| s >= 0.0, "must be finite and >= 0")?;
        check("dropout", self.dropout, |p| (0.0..=1.0).contains(&p), "must be a probability in [0, 1]")?;
        for g in &self.gaps {
            check("gaps", g[0], |_| true, "each gap is (start, end) in s, both finite")?;
            check("gaps", g[1], |e| e > g[0], "each gap is (start, end) in s with end > start")?;
        }
        Ok(())
    }

    /// Control steps between samples: `round(1 / (rate dt))`, at least 1.
    pub fn period_steps(&self, dt: f64) -> usize {
        self.rate_hz.map_or(1, |r| ((1.0 / (r * dt)).round() as usize).max(1))
    }
}

/// The vehicle's sensors. A channel that is `None` is not measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensors {
    pub channels: [Option<Channel>; 5],
    /// Where the current is not measured: whether the law is told the true current (the
    /// paper's feed-forward) rather than zeros.
    pub current_known: bool,
}

impl Sensors {
    /// The truth at every step, and the true current: today's loop, bit for bit.
    pub fn perfect() -> Self {
        let exact = Some(Channel::exact());
        Self { channels: [exact.clone(), exact.clone(), exact.clone(), exact, None], current_known: true }
    }

    pub fn is_perfect(&self) -> bool {
        self.channels[..4].iter().all(|c| c.as_ref().is_some_and(Channel::is_exact))
            && self.channels[4].is_none()
            && self.current_known
    }

    pub fn channel(&self, q: Quantity) -> Option<&Channel> {
        self.channels[q as usize].as_ref()
    }

    /// Each channel's own checks; a rate beyond the control rate is named with its channel
    /// (`sensors.position.rate_hz`), as a scenario gives it.
    pub fn validate(&self, dt: f64) -> Result<()> {
        const RATES: [&str; 5] = [
            "sensors.position.rate_hz",
            "sensors.heading.rate_hz",
            "sensors.velocity.rate_hz",
            "sensors.yaw_rate.rate_hz",
            "sensors.current.rate_hz",
        ];
        for (c, name) in self.channels.iter().zip(RATES) {
            let Some(c) = c else { continue };
            c.validate(dt).map_err(|e| match e {
                HauvError::Parameter { name: "rate_hz", value, .. } if c.rate_hz.is_some_and(|r| r * dt > 1.0 + 1e-9) => {
                    HauvError::Parameter {
                        name,
                        value: format!("{value} (the control rate 1/dt is {} Hz)", 1.0 / dt),
                        allowed: "a sensor cannot sample faster than the control rate (give None for every step)",
                    }
                }
                other => other,
            })?;
        }
        Ok(())
    }

    /// Whether the state channels are all there (a law without an estimator reads them).
    pub fn measures_the_state(&self) -> bool {
        self.channels[..4].iter().all(Option::is_some)
    }
}

/// One run's sensors while it goes: its biases, its generator and the latest samples.
#[derive(Debug, Clone)]
pub(crate) struct RunSensors {
    /// One generator per channel (`Quantity` order).
    rngs: [ChaCha8Rng; 5],
    bias: [f64; MEASURED],
    /// The latest sample of each component (the start's truth until one comes).
    pub(crate) held: [f64; MEASURED],
    /// Per channel, the step up to which its latest sample is fresh (it came within one of
    /// its periods); 0 before any.
    fresh_until: [usize; 5],
    /// Per channel, whether it gave a sample this step.
    pub(crate) sampled: [bool; 5],
}

impl RunSensors {
    /// Each channel's generator (`rngs`, `Quantity` order) draws its biases first, one per
    /// component, then per sample.
    pub(crate) fn new(sensors: &Sensors, mut rngs: [ChaCha8Rng; 5], start: &[f64; MEASURED]) -> Self {
        let mut bias = [0.0; MEASURED];
        for q in Quantity::ALL {
            if let Some(c) = sensors.channel(q) {
                for &i in q.components() {
                    bias[i] = c.bias_sigma * normal(&mut rngs[q as usize]);
                }
            }
        }
        Self { rngs, bias, held: *start, fresh_until: [0; 5], sampled: [false; 5] }
    }

    /// Step k (time `t`): each channel due now samples `truth` (state then current), unless
    /// it drops out or is in a gap.
    pub(crate) fn sample(&mut self, sensors: &Sensors, periods: &[usize; 5], k: usize, t: f64, truth: &[f64; MEASURED]) {
        for q in Quantity::ALL {
            let ch = q as usize;
            self.sampled[ch] = false;
            let Some(c) = sensors.channel(q) else { continue };
            if k % periods[ch] != 0 {
                continue;
            }
            // The dropout's uniform and the noise are drawn whether or not the sample is lost
            // or falls in a gap, so that neither shifts the noise of the samples after it.
            let rng = &mut self.rngs[ch];
            let lost = uniform(rng) < c.dropout;
            let in_gap = c.gaps.iter().any(|g| g[0] <= t && t < g[1]);
            let mut value = [0.0; 2];
            for (j, &i) in q.components().iter().enumerate() {
                value[j] = truth[i] + self.bias[i] + c.sigma * normal(rng);
            }
            if lost || in_gap {
                continue;
            }
            for (j, &i) in q.components().iter().enumerate() {
                self.held[i] = value[j];
            }
            self.sampled[ch] = true;
            self.fresh_until[ch] = k + periods[ch];
        }
    }

    /// Whether channel `q`'s latest sample is fresh at step k.
    pub(crate) fn fresh(&self, q: Quantity, k: usize) -> bool {
        k < self.fresh_until[q as usize]
    }
}

/// A standard normal from the run's stream (rand_distr's ziggurat: integer tables and plain
/// IEEE arithmetic, the same bits on every CPU).
pub(crate) fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    StandardUniform.sample(rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(c: Channel, steps: usize, dt: f64) -> Vec<Option<f64>> {
        let mut s = Sensors::perfect();
        s.channels[0] = Some(c);
        let periods = std::array::from_fn(|i| s.channels[i].as_ref().map_or(1, |c| c.period_steps(dt)));
        let rngs = std::array::from_fn(|i| crate::seeds::sensor_generator(3, i as u64));
        let mut r = RunSensors::new(&s, rngs, &[0.0; MEASURED]);
        (0..steps)
            .map(|k| {
                r.sample(&s, &periods, k, k as f64 * dt, &[1.0; MEASURED]);
                r.sampled[0].then_some(r.held[0])
            })
            .collect()
    }

    #[test]
    fn a_channel_samples_at_its_rate_with_its_noise_and_loses_what_it_should() {
        let dt = 0.01;
        let c = Channel { rate_hz: Some(4.0), sigma: 0.5, bias_sigma: 0.0, dropout: 0.0, gaps: vec![] };
        let got = run(c.clone(), 100_000, dt);
        // Every 25th step, and only then.
        assert!(got.iter().enumerate().all(|(k, v)| v.is_some() == (k % 25 == 0)));
        let v: Vec<f64> = got.iter().flatten().copied().collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
        assert!((mean - 1.0).abs() < 4.0 * 0.5 / (v.len() as f64).sqrt(), "{mean}");
        assert!((sd - 0.5).abs() < 0.02, "{sd}");
        let lossy = run(Channel { dropout: 0.3, ..c.clone() }, 100_000, dt);
        let kept = lossy.iter().flatten().count() as f64 / 4000.0;
        assert!((kept - 0.7).abs() < 0.03, "{kept}");
        let gapped = run(Channel { gaps: vec![[1.0, 2.0]], ..c }, 400, dt);
        assert!(gapped[100..200].iter().all(Option::is_none) && gapped[200].is_some() && gapped[75].is_some());
    }

    #[test]
    fn a_bias_is_drawn_once_per_run() {
        let c = Channel { rate_hz: None, sigma: 0.0, bias_sigma: 2.0, dropout: 0.0, gaps: vec![] };
        let got: Vec<f64> = run(c, 50, 0.01).into_iter().flatten().collect();
        assert!(got.iter().all(|&v| v == got[0]) && got[0] != 1.0);
    }

    #[test]
    fn bad_channels_are_refused_by_name() {
        let ok = Channel { rate_hz: Some(10.0), sigma: 0.1, bias_sigma: 0.0, dropout: 0.1, gaps: vec![[1.0, 2.0]] };
        assert!(ok.validate(0.01).is_ok());
        let name = |c: Channel| match c.validate(0.01) {
            Err(HauvError::Parameter { name, .. }) => name,
            other => panic!("{other:?}"),
        };
        assert_eq!(name(Channel { rate_hz: Some(200.0), ..ok.clone() }), "rate_hz");
        assert_eq!(name(Channel { rate_hz: Some(0.0), ..ok.clone() }), "rate_hz");
        assert_eq!(name(Channel { sigma: f64::NAN, ..ok.clone() }), "sigma");
        assert_eq!(name(Channel { dropout: 1.5, ..ok.clone() }), "dropout");
        assert_eq!(name(Channel { gaps: vec![[2.0, 1.0]], ..ok }), "gaps");
        assert!(Sensors::perfect().is_perfect());
    }
}
