//! Horizontal thrusters: any layout of 3 to 8, each with its own position, direction,
//! asymmetric limits, first-order lag and rate limit (paper Eqs. 11-20 for the paper's four;
//! docs/model.md §5 for the general form).

use crate::current::{ANGLE_DEG, ANGLE_DEG_ALLOWED};
use crate::describe::{Bounds, Described, ModelInfo, Param, Value, Values};
use crate::error::{HauvError, Result};
use nalgebra::{SMatrix, Vector3};

/// The most thrusters a layout may have: the kernel keeps per-thruster state in fixed-size
/// storage, so nothing is allocated per step.
pub const MAX_THRUSTERS: usize = 8;
/// Fewer than three thrusters cannot give surge, sway and yaw independently.
pub const MIN_THRUSTERS: usize = 3;

/// One horizontal thruster.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thruster {
    /// Position in the body frame, m (x forward, y starboard).
    pub x: f64,
    pub y: f64,
    /// Direction of positive thrust, radians from body x toward body y.
    pub angle: f64,
    /// The force lies in `[-reverse_max, forward_max]`, N (both > 0).
    pub forward_max: f64,
    pub reverse_max: f64,
    /// First-order lag of the force behind its command, s (0: instantaneous).
    pub time_constant: f64,
    /// Largest change of the command per second, N/s (`None`: unlimited).
    pub rate_limit: Option<f64>,
}

impl Thruster {
    /// An instantaneous thruster with symmetric limits +-`limit`.
    pub fn new(x: f64, y: f64, angle: f64, limit: f64) -> Self {
        Self { x, y, angle, forward_max: limit, reverse_max: limit, time_constant: 0.0, rate_limit: None }
    }

    /// Its column of T: the body force and yaw moment of one newton of thrust,
    /// `[cos a, sin a, x sin a - y cos a]` (the planar cross product r x f).
    pub fn column(&self) -> Vector3<f64> {
        let (s, c) = self.angle.sin_cos();
        Vector3::new(c, s, self.x * s - self.y * c)
    }

    /// Checks every field against its declaration in `INFO`.
    pub fn validate(&self) -> Result<()> {
        Self::from_values(&Values::new(Self::INFO, |p| Some(self.value(p.name)))?).map(|_| ())
    }

    /// A field as `INFO` declares it (the angle in degrees).
    fn value(&self, name: &str) -> Value {
        match name {
            "x" => Value::Real(self.x),
            "y" => Value::Real(self.y),
            "angle_deg" => Value::Real(self.angle.to_degrees()),
            "forward_max" => Value::Real(self.forward_max),
            "reverse_max" => Value::Real(self.reverse_max),
            "time_constant" => Value::Real(self.time_constant),
            _ => self.rate_limit.map_or(Value::None, Value::Real),
        }
    }
}

/// A thruster lies within this distance of the body origin along each axis, m: the bound
/// keeps its yaw lever, and so every moment, finite.
const POSITION: Bounds = Bounds::closed(-100.0, 100.0);
/// Thrust limits up to 1e9 N keep every force and its square finite.
const LIMIT: Bounds = Bounds::open_closed(0.0, 1e9);

impl Described for Thruster {
    const INFO: &'static ModelInfo = &ModelInfo {
        kind: "thruster",
        name: "Thruster",
        short: "thruster",
        doc: "One horizontal thruster: its position and direction in the body frame (x forward, y starboard), \
              its force limits, the first-order lag of its force behind the command and the rate limit on \
              the command (docs/model.md §5).",
        params: &[
            Param::real("x", None, POSITION, "m", "position along body x (forward)", "thruster x must be finite with |x| <= 100 m"),
            Param::real("y", None, POSITION, "m", "position along body y (starboard)", "thruster y must be finite with |y| <= 100 m"),
            Param::real("angle_deg", None, ANGLE_DEG, "deg", "direction of positive thrust, from body x toward body y", ANGLE_DEG_ALLOWED),
            Param::real("forward_max", Some(100.0), LIMIT, "N", "the largest force along angle_deg", "must be finite and > 0 (N), at most 1e9"),
            Param::real("reverse_max", Some(100.0), LIMIT, "N", "the largest force against angle_deg (the force lies in [-reverse_max, forward_max])", "must be finite and > 0 (N), at most 1e9"),
            Param::real("time_constant", Some(0.0), Bounds::closed(0.0, f64::MAX), "s", "first-order lag of the force behind its command (0: instantaneous)", "must be finite and >= 0 (s)"),
            Param::optional_real("rate_limit", Bounds::open_closed(0.0, f64::MAX), "N/s", "the largest change of the command per second (None: unlimited), enforced by the clip and exact allocators; pinv ignores every limit in what it commands", "must be finite and > 0 (N/s), or None for no limit"),
        ],
    };

    fn from_values(v: &Values) -> Result<Self> {
        Ok(Self {
            x: v.real("x"),
            y: v.real("y"),
            angle: v.real("angle_deg").to_radians(),
            forward_max: v.real("forward_max"),
            reverse_max: v.real("reverse_max"),
            time_constant: v.real("time_constant"),
            rate_limit: v.optional_real("rate_limit"),
        })
    }
}

/// The paper's symmetric family of four thrusters (docs/model.md "Thrusters"), as a
/// scenario file's `[thrusters]` table and `hauv.ThrusterLayout(...)` give it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymmetricLayout(pub ThrusterLayout);

impl Described for SymmetricLayout {
    const INFO: &'static ModelInfo = &ModelInfo {
        kind: "symmetric",
        name: "ThrusterLayout",
        short: "symmetric",
        doc: "The paper's family of four thrusters: (d_f, -d_s, theta), (d_f, d_s, -theta), \
              (-d_f, -d_s, 180 - theta), (-d_f, d_s, 180 + theta), each within +-limit.",
        params: &[
            Param::real(
                "theta_deg",
                Some(30.0),
                Bounds::closed(-1e6, 1e6),
                "deg",
                "the inclination theta of the front thrusters",
                "must be finite with |theta_deg| <= 1e6",
            ),
            Param::real(
                "d_f",
                Some(0.2),
                Bounds::closed(0.0, 100.0),
                "m",
                "the thrusters' distance forward and aft of the origin",
                "must be finite and in [0, 100] (m)",
            ),
            Param::real(
                "d_s",
                Some(0.3),
                Bounds::closed(0.0, 100.0),
                "m",
                "their distance to either side",
                "must be finite and in [0, 100] (m)",
            ),
            Param::real(
                "limit",
                Some(100.0),
                LIMIT,
                "N",
                "each thruster's limit in either direction",
                "must be finite and > 0 (N), at most 1e9",
            ),
        ],
    };

    /// The angles in degrees first, each then in radians: what `hauv.ThrusterLayout()` has
    /// always given (180 - theta rounds differently in radians).
    fn from_values(v: &Values) -> Result<Self> {
        let (th, d_f, d_s, limit) = (v.real("theta_deg"), v.real("d_f"), v.real("d_s"), v.real("limit"));
        let t = |x: f64, y: f64, deg: f64| Thruster::new(x, y, deg.to_radians(), limit);
        ThrusterLayout::new(&[
            t(d_f, -d_s, th),
            t(d_f, d_s, -th),
            t(-d_f, -d_s, 180.0 - th),
            t(-d_f, d_s, 180.0 + th),
        ])
        .map(Self)
    }
}

/// The thrusters of one vehicle, 3 to 8 of them, in fixed-size storage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrusterLayout {
    thrusters: [Thruster; MAX_THRUSTERS],
    len: usize,
}

impl ThrusterLayout {
    /// A validated layout: 3 to 8 valid thrusters whose matrix T has rank 3.
    pub fn new(thrusters: &[Thruster]) -> Result<Self> {
        if !(MIN_THRUSTERS..=MAX_THRUSTERS).contains(&thrusters.len()) {
            return Err(HauvError::Parameter {
                name: "thrusters",
                value: format!("{} thrusters", thrusters.len()),
                allowed: "a layout has 3 to 8 thrusters",
            });
        }
        let mut all = [Thruster::new(0.0, 0.0, 0.0, 1.0); MAX_THRUSTERS];
        for (slot, t) in all.iter_mut().zip(thrusters) {
            t.validate()?;
            *slot = *t;
        }
        let lay = Self { thrusters: all, len: thrusters.len() };
        let rank = lay.rank();
        if rank < 3 {
            return Err(HauvError::Layout { rank });
        }
        Ok(lay)
    }

    /// The paper's family: four thrusters at (+-d_f, +-d_s) inclined by theta (radians;
    /// see [`SymmetricLayout`]), each limited to +-limit.
    pub fn symmetric(theta: f64, d_f: f64, d_s: f64, limit: f64) -> Result<Self> {
        let given = [
            ("theta_deg", Value::Real(theta.to_degrees())),
            ("d_f", Value::Real(d_f)),
            ("d_s", Value::Real(d_s)),
            ("limit", Value::Real(limit)),
        ];
        SymmetricLayout::from_pairs(&given).map(|s| s.0)
    }

    /// The paper's layout: 30 deg, d_f = 0.2 m, d_s = 0.3 m (docs/model.md §10 reading 4), +-100 N.
    pub fn paper() -> Self {
        // SymmetricLayout's defaults: valid by construction, covered by a test.
        SymmetricLayout::from_values(&Values::defaults(SymmetricLayout::INFO))
            .map_or_else(|_| unreachable!(), |s| s.0)
    }

    /// `n` thrusters evenly around a circle of `radius` m, the first on the bow axis, each
    /// pushing `inclination` rad from the outward radial direction, +-`limit` N: a generic
    /// over-actuated layout for benchmarks and tests.
    pub fn ring(n: usize, radius: f64, inclination: f64, limit: f64) -> Result<Self> {
        let ts: Vec<Thruster> = (0..n)
            .map(|i| {
                let phi = std::f64::consts::TAU * i as f64 / n as f64;
                Thruster::new(radius * phi.cos(), radius * phi.sin(), phi + inclination, limit)
            })
            .collect();
        Self::new(&ts)
    }

    pub fn thrusters(&self) -> &[Thruster] {
        &self.thrusters[..self.len]
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The columns of T with `tau = T U`.
    pub fn columns(&self) -> impl Iterator<Item = Vector3<f64>> + '_ {
        self.thrusters().iter().map(Thruster::column)
    }

    /// T as a fixed-size matrix of N >= `len()` columns, zero beyond the layout's (its
    /// thruster slots).
    ///
    /// # Panics
    /// If N < `len()` or N > `MAX_THRUSTERS`.
    pub fn matrix<const N: usize>(&self) -> SMatrix<f64, 3, N> {
        assert!(self.len <= N && N <= MAX_THRUSTERS, "{} thrusters in {N} columns", self.len);
        SMatrix::from_fn(|r, c| if c < self.len { self.thrusters[c].column()[r] } else { 0.0 })
    }

    /// Whether any thruster lags its command.
    pub fn has_lag(&self) -> bool {
        self.thrusters().iter().any(|t| t.time_constant > 0.0)
    }

    /// Whether any thruster has a rate limit.
    pub fn has_rate_limit(&self) -> bool {
        self.thrusters().iter().any(|t| t.rate_limit.is_some())
    }

    fn rank(&self) -> usize {
        let t = nalgebra::DMatrix::from_fn(3, self.len, |r, c| self.thrusters[c].column()[r]);
        // Relative tolerance: a column set whose third singular value is below 1e-9 of the
        // first cannot give some force direction without enormous thrust.
        let sv = t.singular_values();
        let top = sv.max();
        sv.iter().filter(|&&s| s > 1e-9 * top).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Matrix3x4, Vector4};

    #[test]
    fn paper_layout_is_the_papers_matrix() {
        // Eqs. 11-16 with docs/model.md §10 reading 3: T = [[c, c, -c, -c], [s, -s, s, -s], [a, -a, -a, a]].
        let (s, c) = 30f64.to_radians().sin_cos();
        let a = 0.3 * c + 0.2 * s;
        let expect = Matrix3x4::new(c, c, -c, -c, s, -s, s, -s, a, -a, -a, a);
        let t = ThrusterLayout::paper().matrix::<4>();
        assert_relative_eq!(t, expect, epsilon = 1e-15);
        assert_relative_eq!(t * Vector4::repeat(1.0), Vector3::zeros(), epsilon = 1e-15);
    }

    #[test]
    fn a_column_is_force_and_moment_of_unit_thrust() {
        // A thruster 1 m ahead pushing to starboard (+y) turns the bow to starboard (+N);
        // one 1 m to starboard pushing forward turns it to port (-N).
        let bow = Thruster::new(1.0, 0.0, std::f64::consts::FRAC_PI_2, 1.0).column();
        assert_relative_eq!(bow, Vector3::new(0.0, 1.0, 1.0), epsilon = 1e-15);
        let side = Thruster::new(0.0, 1.0, 0.0, 1.0).column();
        assert_relative_eq!(side, Vector3::new(1.0, 0.0, -1.0), epsilon = 1e-15);
    }

    #[test]
    fn bad_layouts_are_rejected_naming_the_field() {
        let t = Thruster::new(0.2, 0.3, 0.5, 100.0);
        let err = |ts: &[Thruster]| ThrusterLayout::new(ts).unwrap_err().to_string();
        assert!(err(&[t, t]).contains("3 to 8"));
        assert!(err(&[t; 9]).contains("3 to 8"));
        // Three identical thrusters: rank 1.
        assert!(matches!(ThrusterLayout::new(&[t; 3]), Err(HauvError::Layout { rank: 1 })));
        let bad = |f: fn(&mut Thruster)| {
            let mut b = t;
            f(&mut b);
            err(&[b, Thruster::new(0.0, 0.3, 0.0, 1.0), Thruster::new(0.3, 0.0, 1.5, 1.0)])
        };
        assert!(bad(|b| b.forward_max = 0.0).starts_with("forward_max"));
        assert!(bad(|b| b.reverse_max = -1.0).starts_with("reverse_max"));
        assert!(bad(|b| b.time_constant = -0.1).starts_with("time_constant"));
        assert!(bad(|b| b.rate_limit = Some(0.0)).starts_with("rate_limit"));
        assert!(bad(|b| b.x = f64::NAN).contains("thruster x"));
        assert!(bad(|b| b.y = 1e300).contains("thruster y"));
        assert!(bad(|b| b.angle = f64::INFINITY).starts_with("angle_deg"));
        assert!(matches!(
            ThrusterLayout::symmetric(0.0, 0.2, 0.3, 100.0),
            Err(HauvError::Layout { rank: 2 })
        ));
        assert!(matches!(ThrusterLayout::symmetric(0.5, 0.0, 0.0, 100.0), Err(HauvError::Layout { .. })));
        assert!(ThrusterLayout::symmetric(0.5, 0.2, 0.3, 0.0).unwrap_err().to_string().starts_with("limit"));
    }
}
