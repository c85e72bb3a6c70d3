//! Superellipsoids: the shape model of a bell pepper, shared by the simulator (which draws and
//! judges them) and perception (which fits them).
//!
//! Local frame: the shape's centre at the origin, semi-axes `a`, `b`, `c` on x, y, z; for a pepper,
//! z runs along the fruit axis towards the peduncle. `e1` shapes the z profile and `e2` the x-y
//! cross-section (1 is an ellipsoid, towards 0 a box, 2 a diamond).

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Size and squareness of a superellipsoid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Superellipsoid {
    /// Semi-axis on x, m.
    pub a: f64,
    /// Semi-axis on y, m.
    pub b: f64,
    /// Semi-axis on z, m.
    pub c: f64,
    /// Squareness along z (latitude exponent).
    pub e1: f64,
    /// Squareness in the x-y plane (longitude exponent).
    pub e2: f64,
}

/// `sign(x) * |x|^e`, the signed power the parametric form uses.
fn signed_pow(x: f64, e: f64) -> f64 {
    x.signum() * x.abs().powf(e)
}

impl Superellipsoid {
    /// The inside-outside function: below 1 inside, 1 on the surface, above 1 outside.
    pub fn inside_outside(&self, p: &Point3<f64>) -> f64 {
        let xy =
            (p.x / self.a).abs().powf(2.0 / self.e2) + (p.y / self.b).abs().powf(2.0 / self.e2);
        xy.powf(self.e2 / self.e1) + (p.z / self.c).abs().powf(2.0 / self.e1)
    }

    /// Surface point at latitude `eta` in [-pi/2, pi/2] and longitude `omega` in [-pi, pi].
    pub fn surface_point(&self, eta: f64, omega: f64) -> Point3<f64> {
        let ce = signed_pow(eta.cos(), self.e1);
        Point3::new(
            self.a * ce * signed_pow(omega.cos(), self.e2),
            self.b * ce * signed_pow(omega.sin(), self.e2),
            self.c * signed_pow(eta.sin(), self.e1),
        )
    }

    /// Outward unit normal at latitude `eta` and longitude `omega` (the gradient of the implicit
    /// form, written parametrically so it stays finite at the poles).
    pub fn surface_normal(&self, eta: f64, omega: f64) -> Vector3<f64> {
        let ce = signed_pow(eta.cos(), 2.0 - self.e1);
        let n = Vector3::new(
            ce * signed_pow(omega.cos(), 2.0 - self.e2) / self.a,
            ce * signed_pow(omega.sin(), 2.0 - self.e2) / self.b,
            signed_pow(eta.sin(), 2.0 - self.e1) / self.c,
        );
        let norm = n.norm();
        if norm > 0.0 { n / norm } else { Vector3::z() }
    }

    /// Distance along the ray from the centre through `direction` to the surface (the radial
    /// distance in that direction).
    pub fn radial_extent(&self, direction: &Vector3<f64>) -> f64 {
        let d = direction.normalize();
        // F scales as r^(-2/e1) along a ray: F(r d) = r^(2/e1) F(d).
        self.inside_outside(&Point3::from(d)).powf(-self.e1 / 2.0)
    }

    /// Whether all parameters are finite, the semi-axes positive and the exponents in (0, 2].
    pub fn is_valid(&self) -> bool {
        let axis = |v: f64| v.is_finite() && v > 0.0;
        let exponent = |e: f64| e.is_finite() && e > 0.0 && e <= 2.0;
        axis(self.a) && axis(self.b) && axis(self.c) && exponent(self.e1) && exponent(self.e2)
    }

    /// Volume, m³ (closed form with the beta function, evaluated through the gamma function).
    pub fn volume(&self) -> f64 {
        let beta = |x: f64, y: f64| (ln_gamma(x) + ln_gamma(y) - ln_gamma(x + y)).exp();
        2.0 * self.a
            * self.b
            * self.c
            * self.e1
            * self.e2
            * beta(self.e1 / 2.0 + 1.0, self.e1)
            * beta(self.e2 / 2.0, self.e2 / 2.0)
    }
}

/// Natural log of the gamma function for positive arguments (Lanczos, g = 7, 9 terms; accurate to
/// ~1e-13, plenty for a volume).
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const COEFFICIENTS: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection keeps the series in its accurate range.
        (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x)
    } else {
        let x = x - 1.0;
        let mut sum = COEFFICIENTS[0];
        for (i, c) in COEFFICIENTS.iter().enumerate().skip(1) {
            sum += c / (x + i as f64);
        }
        let t = x + G + 0.5;
        0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + sum.ln()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn surface_points_satisfy_the_implicit_form() {
        let s = Superellipsoid {
            a: 0.04,
            b: 0.035,
            c: 0.05,
            e1: 0.6,
            e2: 0.8,
        };
        for i in 0..20 {
            for j in 0..20 {
                let eta = -1.5 + 3.0 * i as f64 / 19.0;
                let omega = -3.1 + 6.2 * j as f64 / 19.0;
                let f = s.inside_outside(&s.surface_point(eta, omega));
                assert!((f - 1.0).abs() < 1e-9, "F = {f} at ({eta}, {omega})");
            }
        }
    }

    #[test]
    fn ellipsoid_volume_matches_the_closed_form() {
        let s = Superellipsoid {
            a: 0.04,
            b: 0.03,
            c: 0.05,
            e1: 1.0,
            e2: 1.0,
        };
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.04 * 0.03 * 0.05;
        assert!((s.volume() - exact).abs() < 1e-12 * exact.max(1.0));
        let cube = Superellipsoid {
            e1: 0.01,
            e2: 0.01,
            ..s
        };
        assert!((cube.volume() - 8.0 * 0.04 * 0.03 * 0.05).abs() < 0.02 * 8.0 * 0.04 * 0.03 * 0.05);
    }

    #[test]
    fn radial_extent_reaches_the_surface() {
        let s = Superellipsoid {
            a: 0.04,
            b: 0.035,
            c: 0.05,
            e1: 0.5,
            e2: 1.2,
        };
        let d = Vector3::new(0.3, -0.5, 0.8);
        let r = s.radial_extent(&d);
        let f = s.inside_outside(&Point3::from(d.normalize() * r));
        assert!((f - 1.0).abs() < 1e-9);
    }
}
