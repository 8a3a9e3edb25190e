//! Test problems with known solutions or spectra, dense linear algebra for `W`, reference
//! integrators (RK4 fixed step, Bogacki–Shampine 3(2) adaptive) and a common stepping loop.

use foam::dynamics::integrate::rkc::Rkc;
use foam::dynamics::integrate::rosw::Rosw;
use foam::dynamics::integrate::{Counters, LinearlyImplicit, StepError, System, Tolerance, V2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Test systems fail with a static message, so that failing does not allocate either.
pub type Fail = &'static str;

pub fn max_diff(a: &[V2], b: &[V2]) -> f64 {
    a.as_flattened()
        .iter()
        .zip(b.as_flattened())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

pub fn to_v2(x: &[f64]) -> Vec<V2> {
    x.chunks(2).map(|c| [c[0], c[1]]).collect()
}

pub fn log_spaced(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| lo * (hi / lo).powf(k as f64 / (n - 1) as f64))
        .collect()
}

/// Dense LU with partial pivoting, storage sized once.
#[derive(Clone, Debug)]
pub struct Lu {
    pub n: usize,
    pub a: Vec<f64>,
    piv: Vec<usize>,
}

impl Lu {
    pub fn new(n: usize) -> Lu {
        Lu {
            n,
            a: vec![0.0; n * n],
            piv: vec![0; n],
        }
    }

    /// Factorises the matrix left in `a` (row-major).
    pub fn factor(&mut self) -> Result<(), Fail> {
        let n = self.n;
        let a = &mut self.a;
        for k in 0..n {
            let mut p = k;
            for i in k + 1..n {
                if a[i * n + k].abs() > a[p * n + k].abs() {
                    p = i;
                }
            }
            if a[p * n + k] == 0.0 {
                return Err("singular W");
            }
            self.piv[k] = p;
            if p != k {
                for j in 0..n {
                    a.swap(k * n + j, p * n + j);
                }
            }
            let d = a[k * n + k];
            for i in k + 1..n {
                let l = a[i * n + k] / d;
                a[i * n + k] = l;
                for j in k + 1..n {
                    a[i * n + j] -= l * a[k * n + j];
                }
            }
        }
        Ok(())
    }

    pub fn solve(&self, b: &mut [f64]) {
        let (n, a) = (self.n, &self.a);
        for k in 0..n {
            b.swap(k, self.piv[k]);
        }
        for i in 0..n {
            for j in 0..i {
                b[i] -= a[i * n + j] * b[j];
            }
        }
        for i in (0..n).rev() {
            for j in i + 1..n {
                b[i] -= a[i * n + j] * b[j];
            }
            b[i] /= a[i * n + i];
        }
    }
}

/// `A = M^{-1} H` with `M` diagonal (random in [0.5, 2]) and `H = M^{1/2} Q Λ Q^T M^{1/2}`
/// SPD (random orthogonal `Q`), so that the spectrum of `A` is exactly `Λ` while `A` is not
/// symmetric.
#[derive(Clone, Debug)]
pub struct Modal {
    pub dim: usize,
    pub m: Vec<f64>,
    /// Column `k` (entries `q[i * dim + k]`) is the `k`-th eigenvector of `M^{-1/2} H M^{-1/2}`.
    pub q: Vec<f64>,
    pub lambda: Vec<f64>,
}

impl Modal {
    pub fn new(lambda: Vec<f64>, seed: u64) -> Modal {
        let dim = lambda.len();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m = (0..dim).map(|_| rng.gen_range(0.5..2.0)).collect();
        let mut q = vec![0.0; dim * dim];
        for k in 0..dim {
            let mut v: Vec<f64> = (0..dim).map(|_| rng.gen_range(-1.0..1.0)).collect();
            for _ in 0..2 {
                for p in 0..k {
                    let d: f64 = (0..dim).map(|i| v[i] * q[i * dim + p]).sum();
                    for i in 0..dim {
                        v[i] -= d * q[i * dim + p];
                    }
                }
            }
            let nrm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            for i in 0..dim {
                q[i * dim + k] = v[i] / nrm;
            }
        }
        Modal { dim, m, q, lambda }
    }

    pub fn a(&self) -> Vec<f64> {
        let d = self.dim;
        let mut a = vec![0.0; d * d];
        for i in 0..d {
            for j in 0..d {
                let s: f64 = (0..d)
                    .map(|k| self.q[i * d + k] * self.lambda[k] * self.q[j * d + k])
                    .sum();
                a[i * d + j] = s * (self.m[j] / self.m[i]).sqrt();
            }
        }
        a
    }

    /// `exp(-t A) y0 = M^{-1/2} Q exp(-t Λ) Q^T M^{1/2} y0`.
    pub fn exact(&self, y0: &[f64], t: f64) -> Vec<f64> {
        let d = self.dim;
        let w: Vec<f64> = (0..d).map(|i| self.m[i].sqrt() * y0[i]).collect();
        let z: Vec<f64> = (0..d)
            .map(|k| {
                (0..d).map(|i| self.q[i * d + k] * w[i]).sum::<f64>() * (-self.lambda[k] * t).exp()
            })
            .collect();
        (0..d)
            .map(|i| (0..d).map(|k| self.q[i * d + k] * z[k]).sum::<f64>() / self.m[i].sqrt())
            .collect()
    }
}

/// `y' = -scale A (y - g(τ))` on `dim/2` bubbles, with optionally a last "clock" bubble
/// `[τ, 0]`, `τ' = 1`, driving `g_i(τ) = (a_i sin ωτ, b_i cos 0.7ωτ)`. `W = I + c scale_j A`
/// (the clock's column of the Jacobian is left out: any `W` will do for ROS2).
#[derive(Clone, Debug)]
pub struct Linear {
    pub dim: usize,
    pub a: Vec<f64>,
    pub clock: bool,
    pub forcing: Vec<V2>,
    pub omega: f64,
    /// Multiplies `A` in `f` (and in `W`).
    pub scale: f64,
    /// Multiplies `A` in `W` only: a deliberately wrong Jacobian.
    pub jac_scale: f64,
    pub version: u64,
    pub bound: Option<f64>,
    /// Whether `W` includes the clock's column `∂f/∂τ` (the time derivative of a
    /// non-autonomous problem).
    pub clock_column: bool,
    lu: Lu,
    g: Vec<f64>,
}

impl Linear {
    pub fn new(a: Vec<f64>, dim: usize) -> Linear {
        assert_eq!(a.len(), dim * dim);
        Linear {
            dim,
            a,
            clock: false,
            forcing: vec![[0.0; 2]; dim / 2],
            omega: 1.0,
            scale: 1.0,
            jac_scale: 1.0,
            version: 0,
            bound: None,
            clock_column: false,
            lu: Lu::new(dim),
            g: vec![0.0; dim],
        }
    }

    pub fn diagonal(lambda: &[f64]) -> Linear {
        let d = lambda.len();
        let mut a = vec![0.0; d * d];
        for (i, &l) in lambda.iter().enumerate() {
            a[i * d + i] = l;
        }
        Linear::new(a, d)
    }

    /// Adds the clock bubble and forcing amplitudes.
    pub fn forced(mut self, forcing: Vec<V2>) -> Linear {
        assert_eq!(forcing.len(), self.dim / 2);
        self.clock = true;
        self.forcing = forcing;
        self.lu = Lu::new(self.dim + 2);
        self
    }
}

impl System for Linear {
    type Error = Fail;

    fn eval(&mut self, _t: f64, y: &[V2], dydt: &mut [V2]) -> Result<(), Fail> {
        let d = self.dim;
        let yf = y.as_flattened();
        let out = dydt.as_flattened_mut();
        if self.clock {
            let wt = self.omega * yf[d];
            for (i, amp) in self.forcing.iter().enumerate() {
                self.g[2 * i] = amp[0] * wt.sin();
                self.g[2 * i + 1] = amp[1] * (0.7 * wt).cos();
            }
            out[d] = 1.0;
            out[d + 1] = 0.0;
        }
        for r in 0..d {
            let row = &self.a[r * d..(r + 1) * d];
            let s: f64 = row
                .iter()
                .zip(&yf[..d])
                .zip(&self.g)
                .map(|((a, y), g)| a * (y - g))
                .sum();
            out[r] = -self.scale * s;
        }
        Ok(())
    }

    fn structure_version(&self) -> u64 {
        self.version
    }

    fn spectral_bound(&mut self, _t: f64, _y: &[V2], _evaluated: bool) -> Option<f64> {
        self.bound
    }
}

impl LinearlyImplicit for Linear {
    fn prepare(&mut self, _t: f64, y: &[V2], _ahead: &[V2], c: f64) -> Result<(), Fail> {
        let (d, n) = (self.dim, self.lu.n);
        let k = c * self.scale * self.jac_scale;
        self.lu.a.fill(0.0);
        for i in 0..n {
            self.lu.a[i * n + i] = 1.0;
        }
        for i in 0..d {
            for j in 0..d {
                self.lu.a[i * n + j] += k * self.a[i * d + j];
            }
        }
        if self.clock && self.clock_column {
            // ∂f/∂τ = scale A g'(τ), so W gets -c scale A g'(τ) in the clock's column.
            let (w, wt) = (self.omega, self.omega * y.as_flattened()[d]);
            for (i, amp) in self.forcing.iter().enumerate() {
                self.g[2 * i] = w * amp[0] * wt.cos();
                self.g[2 * i + 1] = -0.7 * w * amp[1] * (0.7 * wt).sin();
            }
            for i in 0..d {
                let s: f64 = (0..d).map(|j| self.a[i * d + j] * self.g[j]).sum();
                self.lu.a[i * n + d] = -k * s;
            }
        }
        self.lu.factor()
    }

    fn solve(&mut self, b: &mut [V2]) -> Result<(), Fail> {
        self.lu.solve(b.as_flattened_mut());
        Ok(())
    }
}

/// Bubbles on a ring, coupled by springs (`κ`), pulled onto the unit circle (`α`) and
/// dragged around it by a travelling drive of strength `a` with phase `τ + i`, where the last
/// bubble is the clock `[τ, 0]`, `τ' = 1`. `f = -∇E + drive(τ)`: smooth, nonlinear, with a
/// real spectrum (that of the Hessian, up to about `4κ + 2α`, and 0 for the clock), and a
/// solution that keeps moving, so errors keep accumulating.
#[derive(Clone, Debug)]
pub struct Ring {
    pub kappa: f64,
    pub alpha: f64,
    pub drive: f64,
}

impl Ring {
    /// `n` bubbles plus the clock.
    pub fn initial(n: usize) -> Vec<V2> {
        let mut y: Vec<V2> = (0..n)
            .map(|i| {
                let th = std::f64::consts::TAU * i as f64 / n as f64 + 0.4 * (3.0 * i as f64).sin();
                let r = 1.0 + 0.3 * (i as f64).sin();
                [r * th.cos(), r * th.sin()]
            })
            .collect();
        y.push([0.0, 0.0]);
        y
    }
}

impl System for Ring {
    type Error = Fail;

    fn eval(&mut self, _t: f64, y: &[V2], dydt: &mut [V2]) -> Result<(), Fail> {
        let n = y.len() - 1;
        let tau = y[n][0];
        for i in 0..n {
            let p = y[i];
            let (l, r) = (y[(i + n - 1) % n], y[(i + 1) % n]);
            let g = self.alpha * (p[0] * p[0] + p[1] * p[1] - 1.0);
            let phase = tau + i as f64;
            dydt[i] = [
                self.kappa * (l[0] + r[0] - 2.0 * p[0]) - g * p[0] + self.drive * phase.cos(),
                self.kappa * (l[1] + r[1] - 2.0 * p[1]) - g * p[1] + self.drive * phase.sin(),
            ];
        }
        dydt[n] = [1.0, 0.0];
        Ok(())
    }
}

/// `W = I - c scale J` with `J` the central-difference Jacobian of `inner` at the point given
/// to `prepare`. With `fresh` every evaluation bumps the structure version, so ROS2 takes a
/// new Jacobian every step.
#[derive(Clone, Debug)]
pub struct FdW<S> {
    pub inner: S,
    pub scale: f64,
    pub fresh: bool,
    bumps: u64,
    lu: Lu,
    yp: Vec<V2>,
    f1: Vec<V2>,
    f2: Vec<V2>,
}

impl<S: System<Error = Fail>> FdW<S> {
    pub fn new(inner: S, n: usize, scale: f64, fresh: bool) -> FdW<S> {
        FdW {
            inner,
            scale,
            fresh,
            bumps: 0,
            lu: Lu::new(2 * n),
            yp: vec![[0.0; 2]; n],
            f1: vec![[0.0; 2]; n],
            f2: vec![[0.0; 2]; n],
        }
    }
}

impl<S: Clone> FdW<S> {
    /// The system as reloaded from a checkpoint: everything but the factorisation.
    pub fn reloaded(&self) -> FdW<S> {
        let mut s = self.clone();
        s.lu = Lu::new(self.lu.n);
        s
    }
}

impl<S: System<Error = Fail>> System for FdW<S> {
    type Error = Fail;

    fn eval(&mut self, t: f64, y: &[V2], dydt: &mut [V2]) -> Result<(), Fail> {
        if self.fresh {
            self.bumps += 1;
        }
        self.inner.eval(t, y, dydt)
    }

    fn structure_version(&self) -> u64 {
        self.inner.structure_version().wrapping_add(self.bumps)
    }
}

impl<S: System<Error = Fail>> LinearlyImplicit for FdW<S> {
    fn prepare(&mut self, _t: f64, y: &[V2], _ahead: &[V2], c: f64) -> Result<(), Fail> {
        let d = self.lu.n;
        self.yp.copy_from_slice(y);
        for k in 0..d {
            let x = y.as_flattened()[k];
            let dx = 1e-6 * x.abs().max(1.0);
            self.yp.as_flattened_mut()[k] = x + dx;
            self.inner.eval(0.0, &self.yp, &mut self.f1)?;
            self.yp.as_flattened_mut()[k] = x - dx;
            self.inner.eval(0.0, &self.yp, &mut self.f2)?;
            self.yp.as_flattened_mut()[k] = x;
            for r in 0..d {
                let j = (self.f1.as_flattened()[r] - self.f2.as_flattened()[r]) / (2.0 * dx);
                self.lu.a[r * d + k] = f64::from(r == k) - c * self.scale * j;
            }
        }
        self.lu.factor()
    }

    fn solve(&mut self, b: &mut [V2]) -> Result<(), Fail> {
        self.lu.solve(b.as_flattened_mut());
        Ok(())
    }
}

/// Diagonal relaxation towards `sin(τ + k)` with a clock bubble, whose rates jump by
/// `factor` once `τ > at`: a discontinuity (rejections) that the system reports through
/// `structure_version`, as contact changes would be.
#[derive(Clone, Debug)]
pub struct Switching {
    pub lambda: Vec<f64>,
    pub factor: f64,
    pub at: f64,
    regime: bool,
    version: u64,
    w: Vec<f64>,
}

impl Switching {
    pub fn new(lambda: Vec<f64>, factor: f64, at: f64) -> Switching {
        let w = vec![1.0; lambda.len() + 2];
        Switching {
            lambda,
            factor,
            at,
            regime: false,
            version: 0,
            w,
        }
    }

    /// The system as reloaded from a checkpoint: everything but the factorisation.
    pub fn reloaded(&self) -> Switching {
        let mut s = self.clone();
        s.w.fill(f64::NAN);
        s
    }

    fn rate(&self, regime: bool, k: usize) -> f64 {
        self.lambda[k] * if regime { self.factor } else { 1.0 }
    }
}

impl System for Switching {
    type Error = Fail;

    fn eval(&mut self, _t: f64, y: &[V2], dydt: &mut [V2]) -> Result<(), Fail> {
        let d = self.lambda.len();
        let yf = y.as_flattened();
        let tau = yf[d];
        let regime = tau > self.at;
        if regime != self.regime {
            self.regime = regime;
            self.version += 1;
        }
        let out = dydt.as_flattened_mut();
        for k in 0..d {
            out[k] = -self.rate(regime, k) * (yf[k] - (tau + k as f64).sin());
        }
        out[d] = 1.0;
        out[d + 1] = 0.0;
        Ok(())
    }

    fn structure_version(&self) -> u64 {
        self.version
    }
}

impl LinearlyImplicit for Switching {
    fn prepare(&mut self, _t: f64, y: &[V2], _ahead: &[V2], c: f64) -> Result<(), Fail> {
        let d = self.lambda.len();
        let regime = y.as_flattened()[d] > self.at;
        for k in 0..d {
            self.w[k] = 1.0 + c * self.rate(regime, k);
        }
        self.w[d] = 1.0;
        self.w[d + 1] = 1.0;
        Ok(())
    }

    fn solve(&mut self, b: &mut [V2]) -> Result<(), Fail> {
        for (x, w) in b.as_flattened_mut().iter_mut().zip(&self.w) {
            *x /= w;
        }
        Ok(())
    }
}

/// Classical RK4 with `steps` equal steps: the reference solution.
pub fn rk4<S: System<Error = Fail>>(sys: &mut S, y0: &[V2], t_end: f64, steps: usize) -> Vec<V2> {
    let n = y0.len();
    let h = t_end / steps as f64;
    let mut y = y0.to_vec();
    let (mut k1, mut k2, mut k3, mut k4) = (
        vec![[0.0; 2]; n],
        vec![[0.0; 2]; n],
        vec![[0.0; 2]; n],
        vec![[0.0; 2]; n],
    );
    let mut tmp = vec![[0.0; 2]; n];
    let stage = |tmp: &mut Vec<V2>, y: &[V2], k: &[V2], c: f64| {
        for ((t, a), b) in tmp.iter_mut().zip(y).zip(k) {
            *t = [a[0] + c * b[0], a[1] + c * b[1]];
        }
    };
    for _ in 0..steps {
        sys.eval(0.0, &y, &mut k1).unwrap();
        stage(&mut tmp, &y, &k1, h / 2.0);
        sys.eval(0.0, &tmp, &mut k2).unwrap();
        stage(&mut tmp, &y, &k2, h / 2.0);
        sys.eval(0.0, &tmp, &mut k3).unwrap();
        stage(&mut tmp, &y, &k3, h);
        sys.eval(0.0, &tmp, &mut k4).unwrap();
        for i in 0..n {
            for c in 0..2 {
                y[i][c] += h / 6.0 * (k1[i][c] + 2.0 * k2[i][c] + 2.0 * k3[i][c] + k4[i][c]);
            }
        }
    }
    y
}

pub struct Bs3Run {
    pub y: Vec<V2>,
    pub evaluations: u64,
    pub accepted: u64,
    pub rejected: u64,
}

/// Bogacki–Shampine 3(2), FSAL, local extrapolation, max-norm absolute error control: the
/// explicit method RKC is compared with.
pub fn bs3<S: System<Error = Fail>>(
    sys: &mut S,
    y0: &[V2],
    t_end: f64,
    tol: f64,
    h0: f64,
) -> Bs3Run {
    let n = y0.len();
    let mut y = y0.to_vec();
    let z = || vec![[0.0f64; 2]; n];
    let (mut k1, mut k2, mut k3, mut k4, mut tmp, mut y1) = (z(), z(), z(), z(), z(), z());
    let mut run = Bs3Run {
        y: Vec::new(),
        evaluations: 1,
        accepted: 0,
        rejected: 0,
    };
    sys.eval(0.0, &y, &mut k1).unwrap();
    let (mut t, mut h) = (0.0, h0);
    while t < t_end {
        let last = h >= t_end - t;
        let hs = if last { t_end - t } else { h };
        for i in 0..n {
            for c in 0..2 {
                tmp[i][c] = y[i][c] + 0.5 * hs * k1[i][c];
            }
        }
        sys.eval(0.0, &tmp, &mut k2).unwrap();
        for i in 0..n {
            for c in 0..2 {
                tmp[i][c] = y[i][c] + 0.75 * hs * k2[i][c];
            }
        }
        sys.eval(0.0, &tmp, &mut k3).unwrap();
        for i in 0..n {
            for c in 0..2 {
                y1[i][c] = y[i][c]
                    + hs * (2.0 / 9.0 * k1[i][c] + 1.0 / 3.0 * k2[i][c] + 4.0 / 9.0 * k3[i][c]);
            }
        }
        sys.eval(0.0, &y1, &mut k4).unwrap();
        run.evaluations += 3;
        let mut err = 0.0f64;
        for i in 0..n {
            for c in 0..2 {
                let e = hs
                    * (-5.0 / 72.0 * k1[i][c] + 1.0 / 12.0 * k2[i][c] + 1.0 / 9.0 * k3[i][c]
                        - 1.0 / 8.0 * k4[i][c]);
                err = err.max(e.abs());
            }
        }
        let err = err / tol;
        let fac = (0.9 * err.max(1e-10).powf(-1.0 / 3.0)).clamp(0.2, 5.0);
        if err <= 1.0 {
            run.accepted += 1;
            t = if last { t_end } else { t + hs };
            std::mem::swap(&mut y, &mut y1);
            std::mem::swap(&mut k1, &mut k4);
            if !last {
                h = hs * fac;
            }
        } else {
            run.rejected += 1;
            h = hs * fac;
        }
    }
    run.y = y;
    run
}

/// Both integrators behind one face, for the shared loops below.
pub trait Stepper<S> {
    fn step_(
        &mut self,
        sys: &mut S,
        t: &mut f64,
        y: &mut Vec<V2>,
        h_cap: f64,
        tol: Tolerance,
    ) -> Result<f64, StepError<Fail>>;
    fn counters_(&self) -> Counters;
    fn set_h(&mut self, h: f64);
    fn proposal(&self) -> f64;
}

impl<S: System<Error = Fail>> Stepper<S> for Rkc {
    fn step_(
        &mut self,
        sys: &mut S,
        t: &mut f64,
        y: &mut Vec<V2>,
        h_cap: f64,
        tol: Tolerance,
    ) -> Result<f64, StepError<Fail>> {
        self.step(sys, t, y, h_cap, tol)
    }
    fn counters_(&self) -> Counters {
        self.counters()
    }
    fn set_h(&mut self, h: f64) {
        self.set_proposed_step(h)
    }
    fn proposal(&self) -> f64 {
        self.proposed_step()
    }
}

impl<S: LinearlyImplicit<Error = Fail>> Stepper<S> for Rosw {
    fn step_(
        &mut self,
        sys: &mut S,
        t: &mut f64,
        y: &mut Vec<V2>,
        h_cap: f64,
        tol: Tolerance,
    ) -> Result<f64, StepError<Fail>> {
        self.step(sys, t, y, h_cap, tol)
    }
    fn counters_(&self) -> Counters {
        self.counters()
    }
    fn set_h(&mut self, h: f64) {
        self.set_proposed_step(h)
    }
    fn proposal(&self) -> f64 {
        self.proposed_step()
    }
}

/// Steps until `t_end`, landing on it exactly.
pub fn integrate_to<S, I: Stepper<S>>(
    it: &mut I,
    sys: &mut S,
    t: &mut f64,
    y: &mut Vec<V2>,
    t_end: f64,
    tol: Tolerance,
) {
    while *t < t_end {
        let cap = t_end - *t;
        let h = it.step_(sys, t, y, cap, tol).expect("step failed");
        if h >= cap {
            *t = t_end;
        }
    }
}

/// `steps` fixed steps of `h` from `y` (Tolerance::FIXED with `h_cap = h`).
pub fn fixed_steps<S, I: Stepper<S>>(
    it: &mut I,
    sys: &mut S,
    y: &mut Vec<V2>,
    h: f64,
    steps: usize,
) {
    it.set_h(h);
    let mut t = 0.0;
    for _ in 0..steps {
        let taken = it
            .step_(sys, &mut t, y, h, Tolerance::FIXED)
            .expect("step failed");
        assert_eq!(taken, h);
    }
}

/// Least-squares slope of log(error) against log(h).
pub fn slope(hs: &[f64], errs: &[f64]) -> f64 {
    let xs: Vec<f64> = hs.iter().map(|h| h.ln()).collect();
    let ys: Vec<f64> = errs.iter().map(|e| e.ln()).collect();
    let n = xs.len() as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    sxy / sxx
}

/// Numbers in short scientific notation, for the printed measurements.
pub fn sci(xs: &[f64]) -> String {
    let v: Vec<String> = xs.iter().map(|x| format!("{x:.2e}")).collect();
    format!("[{}]", v.join(", "))
}
