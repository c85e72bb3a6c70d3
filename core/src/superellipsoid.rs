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

    /// Whether all parameters are finite, the semi-axes positive and the exponents in (0, 2].
    pub fn is_valid(&self) -> bool {
        let axis = |v: f64| v.is_finite() && v > 0.0;
        let exponent = |e: f64| e.is_finite() && e > 0.0 && e <= 2.0;
        axis(self.a) && axis(self.b) && axis(self.c) && exponent(self.e1) && exponent(self.e2)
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
    fn normals_follow_the_gradient_of_the_implicit_form() {
        let s = Superellipsoid {
            a: 0.04,
            b: 0.03,
            c: 0.05,
            e1: 0.7,
            e2: 1.3,
        };
        let h = 1e-7;
        for (eta, omega) in [(0.3, 0.4), (-0.9, 2.0), (1.2, -2.5), (0.0, 0.1)] {
            let p = s.surface_point(eta, omega);
            let gradient = Vector3::from_fn(|i, _| {
                let mut q = p;
                q[i] += h;
                (s.inside_outside(&q) - s.inside_outside(&p)) / h
            });
            let n = s.surface_normal(eta, omega);
            assert!(
                (n - gradient.normalize()).norm() < 1e-4,
                "at ({eta}, {omega}): {n:?} vs {gradient:?}"
            );
        }
    }
}
