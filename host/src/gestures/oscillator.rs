//! Cohen's planar oscillators fitted by least squares.
//!
//! Cohen et al. model each gesture of their lexicon as a linear-in-parameters
//! oscillator per axis, `x'' = theta_1 x + theta_2`: a harmonic oscillator
//! about a centre. Its solution on the gesture plane is
//! `p(t) = c + A cos(w t) + B sin(w t)` with `w^2 = -theta_1`, the same `w`
//! for both axes (one hand, one rhythm). For a fixed `w` that is linear in
//! `(c, A, B)`, so it is fitted by ordinary least squares on the positions
//! themselves (no second differences of noisy tracks), and `w` is the one
//! of a grid that explains the most variance. The fitted ellipse `[A B]`
//! carries the geometry that names the gesture: its semi-axes (a circle's
//! radius, a line's half stroke), the major axis' slope, and the sign of
//! `det [A B]` (the turning sense).

use glam::{DMat3, DVec2, DVec3};

/// A hand on the gesture plane: `u` to the image's right (the person's left,
/// +y in {W}) from the head's centre line, `v` up (+z), metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanePoint {
    pub t: f64,
    pub u: f64,
    pub v: f64,
}

impl PlanePoint {
    pub fn pos(&self) -> DVec2 {
        DVec2::new(self.u, self.v)
    }
}

/// `p(t) = centre + a cos(w (t - t0)) + b sin(w (t - t0))`, fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Oscillation {
    pub period: f64,
    pub t0: f64,
    pub centre: DVec2,
    pub a: DVec2,
    pub b: DVec2,
    /// Share of the positions' variance the model explains.
    pub r2: f64,
    /// Samples fitted.
    pub n: usize,
}

/// The fitted ellipse's geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    /// Semi-major and semi-minor axes, metres.
    pub major: f64,
    pub minor: f64,
    /// The major axis' slope, radians in (-pi/2, pi/2]: 0 horizontal, positive rising to the image's right.
    pub angle: f64,
    /// Positive when the hand turns counter-clockwise as the camera sees it.
    pub turning: f64,
}

impl Oscillation {
    /// The model's position at `t`.
    pub fn at(&self, t: f64) -> DVec2 {
        let ph = std::f64::consts::TAU / self.period * (t - self.t0);
        self.centre + self.a * ph.cos() + self.b * ph.sin()
    }

    /// The semi-axes are the singular values of `[a b]`.
    pub fn ellipse(&self) -> Ellipse {
        let (a, b) = (self.a, self.b);
        // M = a a^T + b b^T; its eigenvalues are the squared semi-axes.
        let (m11, m12, m22) = (a.x * a.x + b.x * b.x, a.x * a.y + b.x * b.y, a.y * a.y + b.y * b.y);
        let mean = 0.5 * (m11 + m22);
        let diff = (0.25 * (m11 - m22).powi(2) + m12 * m12).sqrt();
        let major = (mean + diff).max(0.0).sqrt();
        let minor = (mean - diff).max(0.0).sqrt();
        let mut angle = 0.5 * (2.0 * m12).atan2(m11 - m22);
        if angle <= -std::f64::consts::FRAC_PI_2 {
            angle += std::f64::consts::PI;
        }
        Ellipse { major, minor, angle, turning: a.x * b.y - a.y * b.x }
    }
}

/// Least squares of `points` at one period; `None` when fewer than 8
/// points or the system is degenerate.
pub fn fit_at(points: &[PlanePoint], period: f64) -> Option<Oscillation> {
    if points.len() < 8 || !(period.is_finite() && period > 0.0) {
        return None;
    }
    let t0 = points[0].t;
    let w = std::f64::consts::TAU / period;
    // Normal equations over the columns (1, cos, sin), two right-hand sides.
    let mut m = [[0.0f64; 3]; 3];
    let (mut ru, mut rv) = (DVec3::ZERO, DVec3::ZERO);
    let (mut su, mut sv, mut suu, mut svv) = (0.0, 0.0, 0.0, 0.0);
    for p in points {
        let (s, c) = (w * (p.t - t0)).sin_cos();
        let x = [1.0, c, s];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += x[i] * x[j];
            }
        }
        let xv = DVec3::from_array(x);
        ru += xv * p.u;
        rv += xv * p.v;
        su += p.u;
        sv += p.v;
        suu += p.u * p.u;
        svv += p.v * p.v;
    }
    let mat = DMat3::from_cols_array_2d(&m);
    if mat.determinant().abs() < 1e-9 * (points.len() as f64).powi(3) {
        return None;
    }
    let inv = mat.inverse();
    let (bu, bv) = (inv * ru, inv * rv);
    let n = points.len() as f64;
    let total = (suu - su * su / n) + (svv - sv * sv / n);
    let residual = (suu - bu.dot(ru)) + (svv - bv.dot(rv));
    let r2 = if total > 0.0 { (1.0 - residual / total).clamp(0.0, 1.0) } else { 0.0 };
    Some(Oscillation {
        period,
        t0,
        centre: DVec2::new(bu.x, bv.x),
        a: DVec2::new(bu.y, bv.y),
        b: DVec2::new(bu.z, bv.z),
        r2,
        n: points.len(),
    })
}

/// `count` periods from `lo` to `hi` seconds, evenly spaced in log.
pub fn period_grid(lo: f64, hi: f64, count: usize) -> Vec<f64> {
    let k = (hi / lo).ln() / (count.max(2) - 1) as f64;
    (0..count.max(2)).map(|i| lo * (k * i as f64).exp()).collect()
}

/// The best fit of `points` over `periods`, refined between the best grid
/// period's neighbours by golden-section search.
pub fn fit_best(points: &[PlanePoint], periods: &[f64]) -> Option<Oscillation> {
    let fits: Vec<Option<Oscillation>> = periods.iter().map(|&p| fit_at(points, p)).collect();
    let (i, best) = fits.iter().enumerate().filter_map(|(i, f)| f.map(|f| (i, f))).max_by(|a, b| a.1.r2.total_cmp(&b.1.r2))?;
    let lo = periods[i.saturating_sub(1)];
    let hi = periods[(i + 1).min(periods.len() - 1)];
    Some(refine(points, lo, hi).filter(|f| f.r2 >= best.r2).unwrap_or(best))
}

/// Golden-section search of the period in `[lo, hi]` for the largest r2.
fn refine(points: &[PlanePoint], mut lo: f64, mut hi: f64) -> Option<Oscillation> {
    const G: f64 = 0.618_033_988_749_894_8;
    let score = |p: f64| fit_at(points, p).map_or(-1.0, |f| f.r2);
    let (mut x1, mut x2) = (hi - G * (hi - lo), lo + G * (hi - lo));
    let (mut f1, mut f2) = (score(x1), score(x2));
    for _ in 0..12 {
        if f1 > f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - G * (hi - lo);
            f1 = score(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + G * (hi - lo);
            f2 = score(x2);
        }
    }
    fit_at(points, 0.5 * (lo + hi))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    fn circle(r: f64, period: f64, ccw: bool, secs: f64) -> Vec<PlanePoint> {
        let s = if ccw { 1.0 } else { -1.0 };
        (0..(secs * 30.0) as usize)
            .map(|i| {
                let t = i as f64 / 30.0;
                let a = s * TAU * t / period + 0.3;
                PlanePoint { t, u: -0.25 + r * a.cos(), v: 1.2 + r * a.sin() }
            })
            .collect()
    }

    #[test]
    fn a_circle_fits_with_its_radius_period_and_sense() {
        for (r, period, ccw) in [(0.17, 2.4, true), (0.06, 0.9, false)] {
            let pts = circle(r, period, ccw, 2.0 * period + 0.1);
            let f = fit_best(&pts, &period_grid(0.3, 4.0, 40)).unwrap();
            assert!((f.period - period).abs() < 0.01 * period, "{f:?}");
            assert!(f.r2 > 0.999);
            let e = f.ellipse();
            assert!((e.major - r).abs() < 1e-3 && (e.minor - r).abs() < 1e-3, "{e:?}");
            assert_eq!(e.turning > 0.0, ccw);
            assert!((f.centre - DVec2::new(-0.25, 1.2)).length() < 1e-3);
        }
    }

    #[test]
    fn a_line_has_no_minor_axis_and_its_slope() {
        let dir = DVec2::new(1.0, 1.0).normalize();
        let pts: Vec<PlanePoint> = (0..150)
            .map(|i| {
                let t = i as f64 / 30.0;
                let p = DVec2::new(-0.2, 1.2) + dir * 0.12 * (TAU * t / 1.9).cos();
                PlanePoint { t, u: p.x, v: p.y }
            })
            .collect();
        let f = fit_best(&pts, &period_grid(0.3, 4.0, 40)).unwrap();
        let e = f.ellipse();
        assert!((e.major - 0.12).abs() < 1e-3 && e.minor < 1e-3, "{e:?}");
        assert!((e.angle - std::f64::consts::FRAC_PI_4).abs() < 1e-3, "{e:?}");
        assert!((f.period - 1.9).abs() < 0.02);
    }

    #[test]
    fn noise_explains_little() {
        // A deterministic jumble: no single rhythm.
        let pts: Vec<PlanePoint> = (0..90)
            .map(|i| {
                let t = i as f64 / 30.0;
                let x = ((i * 7919) % 101) as f64 / 101.0 - 0.5;
                let y = ((i * 104_729) % 89) as f64 / 89.0 - 0.5;
                PlanePoint { t, u: 0.03 * x, v: 0.03 * y }
            })
            .collect();
        let f = fit_best(&pts, &period_grid(0.3, 4.0, 40)).unwrap();
        assert!(f.r2 < 0.3, "{f:?}");
        assert!(fit_at(&pts[..5], 1.0).is_none());
    }
}
