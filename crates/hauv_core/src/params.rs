//! Vehicle parameters (paper Tables 1 and 2, SNAME names; docs/model.md §2).

use crate::describe::{Bounds, Described, ModelInfo, Param, Value, Values};
use crate::error::{show, HauvError, Result};

/// Rigid-body and hydrodynamic parameters of the 3-DOF horizontal-plane model.
///
/// Field names follow docs/model.md. Hydrodynamic derivatives keep the SNAME sign
/// convention: added mass and damping derivatives are normally negative.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleParams {
    pub m: f64,
    pub izz: f64,
    pub x_g: f64,
    pub y_g: f64,
    pub x_udot: f64,
    pub y_vdot: f64,
    pub y_rdot: f64,
    pub n_vdot: f64,
    pub n_rdot: f64,
    pub x_u: f64,
    pub y_v: f64,
    pub n_r: f64,
    pub x_uu: f64,
    pub y_vv: f64,
    pub n_rr: f64,
}

/// Number of parameters perturbed by the model uncertainty (all but x_g, y_g).
pub const N_FACTORS: usize = 13;

/// The order in which uncertainty factors are drawn and reported (docs/model.md §8).
pub const FACTOR_NAMES: [&str; N_FACTORS] = [
    "m", "izz", "x_udot", "y_vdot", "y_rdot", "n_vdot", "n_rdot", "x_u", "y_v", "n_r", "x_uu", "y_vv", "n_rr",
];

/// Every field, in declaration order (the order the bindings exchange them in).
pub const PARAM_NAMES: [&str; 15] = [
    "m", "izz", "x_g", "y_g", "x_udot", "y_vdot", "y_rdot", "n_vdot", "n_rdot", "x_u", "y_v", "n_r", "x_uu",
    "y_vv", "n_rr",
];

impl Default for VehicleParams {
    fn default() -> Self {
        Self::paper()
    }
}

const ANY: Bounds = Bounds::FINITE;
const POSITIVE: Bounds = Bounds::open_closed(0.0, f64::MAX);
const FINITE: &str = "must be finite";

impl Described for VehicleParams {
    /// The paper's vehicle (Tables 1 and 2; docs/model.md §10 readings 1 and 2) as defaults.
    const INFO: &'static ModelInfo = &ModelInfo {
        kind: "vehicle",
        name: "VehicleParams",
        short: "vehicle",
        doc: "Rigid-body and hydrodynamic parameters of the 3-DOF horizontal-plane model (SNAME names and \
              signs: added-mass and damping derivatives are <= 0 for a normal hull, only the cross terms \
              y_rdot and n_vdot may be positive); the defaults are the paper's vehicle (Tables 1 and 2). \
              Construction validates: finite values, m and izz > 0, M positive definite, the SNAME signs.",
        params: &[
            Param::real("m", Some(80.0), POSITIVE, "kg", "the mass", "must be finite and > 0"),
            Param::real("izz", Some(23.2), POSITIVE, "kg m^2", "the moment of inertia about z", "must be finite and > 0"),
            Param::real("x_g", Some(0.0), ANY, "m", "the centre of gravity along body x", FINITE),
            Param::real("y_g", Some(0.0), ANY, "m", "the centre of gravity along body y", FINITE),
            Param::real("x_udot", Some(-29.0), ANY, "kg", "added mass in surge", FINITE),
            Param::real("y_vdot", Some(-30.0), ANY, "kg", "added mass in sway", FINITE),
            Param::real("y_rdot", Some(1.93), ANY, "kg m", "added mass, sway force from yaw acceleration", FINITE),
            Param::real("n_vdot", Some(1.93), ANY, "kg m", "added mass, yaw moment from sway acceleration", FINITE),
            Param::real("n_rdot", Some(-3.3), ANY, "kg m^2", "added inertia in yaw", FINITE),
            Param::real("x_u", Some(-72.0), ANY, "kg/s", "linear damping in surge", FINITE),
            Param::real("y_v", Some(-77.0), ANY, "kg/s", "linear damping in sway", FINITE),
            Param::real("n_r", Some(-30.0), ANY, "kg m^2/s", "linear damping in yaw", FINITE),
            Param::real("x_uu", Some(-227.18), ANY, "kg/m", "quadratic damping in surge", FINITE),
            Param::real("y_vv", Some(-405.41), ANY, "kg/m", "quadratic damping in sway", FINITE),
            Param::real("n_rr", Some(-12.937), ANY, "kg m^2", "quadratic damping in yaw", FINITE),
        ],
    };

    fn from_values(v: &Values) -> Result<Self> {
        let a: Vec<f64> = PARAM_NAMES.iter().map(|n| v.real(n)).collect();
        Self::from_array(&a)
    }
}

impl VehicleParams {
    /// The paper's vehicle: the defaults `INFO` declares.
    pub fn paper() -> Self {
        // Valid by construction; covered by a test.
        Self::from_values(&Values::defaults(Self::INFO)).unwrap_or_else(|_| unreachable!())
    }

    pub fn to_array(&self) -> [f64; 15] {
        [
            self.m,
            self.izz,
            self.x_g,
            self.y_g,
            self.x_udot,
            self.y_vdot,
            self.y_rdot,
            self.n_vdot,
            self.n_rdot,
            self.x_u,
            self.y_v,
            self.n_r,
            self.x_uu,
            self.y_vv,
            self.n_rr,
        ]
    }

    /// Builds from the 15 values in `PARAM_NAMES` order and validates them.
    pub fn from_array(a: &[f64]) -> Result<Self> {
        let a: [f64; 15] = a.try_into().map_err(|_| HauvError::Shape {
            name: "params",
            expected: "(15,)",
            got: format!("({},)", a.len()),
        })?;
        let p = Self {
            m: a[0],
            izz: a[1],
            x_g: a[2],
            y_g: a[3],
            x_udot: a[4],
            y_vdot: a[5],
            y_rdot: a[6],
            n_vdot: a[7],
            n_rdot: a[8],
            x_u: a[9],
            y_v: a[10],
            n_r: a[11],
            x_uu: a[12],
            y_vv: a[13],
            n_rr: a[14],
        };
        p.validate()?;
        Ok(p)
    }

    /// Finite values and positive mass and inertia. Positive definiteness of M is
    /// checked by `Vehicle::new`, which builds M.
    pub fn validate(&self) -> Result<()> {
        let a = self.to_array();
        Values::new(Self::INFO, |p| PARAM_NAMES.iter().position(|n| *n == p.name).map(|i| Value::Real(a[i]))).map(|_| ())
    }

    /// The SNAME sign convention of the diagonal added-mass and damping derivatives: each is
    /// <= 0 (the vehicle gains mass and loses speed to the water). A positive one is a
    /// magnitude typed without its sign (`x_u = 13.7` for a linear surge damping of 13.7
    /// kg/s): it would add energy, and the run diverge, so it is refused here with the fix.
    /// Checked after M's positive definiteness (`Vehicle::new`), whose message names M. The
    /// cross terms y_rdot and n_vdot may have either sign.
    pub fn check_signs(&self) -> Result<()> {
        let diagonal = [
            ("x_udot", self.x_udot),
            ("y_vdot", self.y_vdot),
            ("n_rdot", self.n_rdot),
            ("x_u", self.x_u),
            ("y_v", self.y_v),
            ("n_r", self.n_r),
            ("x_uu", self.x_uu),
            ("y_vv", self.y_vv),
            ("n_rr", self.n_rr),
        ];
        match diagonal.iter().find(|(_, v)| *v > 0.0) {
            None => Ok(()),
            Some(&(name, v)) => Err(HauvError::Parameter {
                name,
                value: show(v),
                allowed: "diagonal added-mass and damping derivatives follow the SNAME sign convention and are \
                          <= 0 (a positive value is a magnitude: enter it with a minus sign); only the cross \
                          terms y_rdot and n_vdot may be positive",
            }),
        }
    }

    /// The perturbed "true" plant: each of the 13 uncertain parameters scaled by its
    /// factor, in `FACTOR_NAMES` order (paper Sec. IV-A).
    pub fn scaled(&self, f: &[f64; N_FACTORS]) -> Self {
        Self {
            m: self.m * f[0],
            izz: self.izz * f[1],
            x_g: self.x_g,
            y_g: self.y_g,
            x_udot: self.x_udot * f[2],
            y_vdot: self.y_vdot * f[3],
            y_rdot: self.y_rdot * f[4],
            n_vdot: self.n_vdot * f[5],
            n_rdot: self.n_rdot * f[6],
            x_u: self.x_u * f[7],
            y_v: self.y_v * f[8],
            n_r: self.n_r * f[9],
            x_uu: self.x_uu * f[10],
            y_vv: self.y_vv * f[11],
            n_rr: self.n_rr * f[12],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_round_trip_and_names_agree() {
        let p = VehicleParams::paper();
        let declared: Vec<_> = VehicleParams::INFO.params.iter().map(|q| q.name).collect();
        assert_eq!(declared, PARAM_NAMES);
        assert_eq!(VehicleParams::from_array(&p.to_array()), Ok(p));
        assert_eq!(PARAM_NAMES.len(), p.to_array().len());
        // Every factor name is a parameter name, and x_g, y_g are the only ones left out.
        let left: Vec<_> = PARAM_NAMES.iter().filter(|n| !FACTOR_NAMES.contains(n)).collect();
        assert_eq!(left, [&"x_g", &"y_g"]);
    }

    #[test]
    fn scaled_multiplies_each_named_field() {
        let p = VehicleParams::paper();
        for (i, name) in FACTOR_NAMES.iter().enumerate() {
            let mut f = [1.0; N_FACTORS];
            f[i] = 2.0;
            let q = p.scaled(&f).to_array();
            for (j, pname) in PARAM_NAMES.iter().enumerate() {
                let expect = if pname == name { 2.0 } else { 1.0 } * p.to_array()[j];
                assert_eq!(q[j], expect, "factor {name} on {pname}");
            }
        }
    }

    #[test]
    fn a_positive_diagonal_derivative_is_refused_naming_the_convention() {
        for name in ["x_udot", "y_vdot", "n_rdot", "x_u", "y_v", "n_r", "x_uu", "y_vv", "n_rr"] {
            let mut a = VehicleParams::paper().to_array();
            let i = PARAM_NAMES.iter().position(|n| *n == name).unwrap();
            a[i] = -a[i];
            let err = VehicleParams::from_array(&a).unwrap().check_signs().unwrap_err().to_string();
            assert!(err.starts_with(name) && err.contains("SNAME"), "{err}");
        }
        let mut p = VehicleParams::paper();
        (p.y_rdot, p.n_vdot) = (-1.0, 2.0); // cross terms are free
        assert!(p.check_signs().is_ok());
        assert!(crate::Vehicle::new(p).is_ok());
    }

    #[test]
    fn invalid_values_name_the_parameter() {
        let mut p = VehicleParams::paper();
        p.m = -1.0;
        assert!(p.validate().unwrap_err().to_string().starts_with("m = -1"));
        let mut p = VehicleParams::paper();
        p.n_rr = f64::NAN;
        assert!(p.validate().unwrap_err().to_string().starts_with("n_rr"));
    }
}
