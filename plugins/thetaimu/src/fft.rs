//! A small complex FFT for the phase correlation of ERP rows: iterative radix-2
//! Cooley–Tukey for powers of two, Bluestein's chirp-z transform (through a power-of-two
//! convolution) for any other length, such as ERP widths of 960 or 1920 pixels.

use std::f64::consts::PI;

/// A complex number (re, im).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Complex {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

impl Complex {
    /// re + i·im.
    pub const fn new(re: f64, im: f64) -> Self {
        Self { re, im }
    }

    /// e^{iθ}.
    pub fn cis(theta: f64) -> Self {
        let (s, c) = theta.sin_cos();
        Self { re: c, im: s }
    }

    /// The complex conjugate.
    pub fn conj(self) -> Self {
        Self {
            re: self.re,
            im: -self.im,
        }
    }

    /// |z|.
    pub fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }

    /// z·w.
    #[inline]
    pub fn times(self, w: Self) -> Self {
        Self {
            re: self.re * w.re - self.im * w.im,
            im: self.re * w.im + self.im * w.re,
        }
    }

    /// z + w.
    #[inline]
    pub fn plus(self, w: Self) -> Self {
        Self {
            re: self.re + w.re,
            im: self.im + w.im,
        }
    }

    /// z − w.
    #[inline]
    pub fn minus(self, w: Self) -> Self {
        Self {
            re: self.re - w.re,
            im: self.im - w.im,
        }
    }

    /// z·k.
    #[inline]
    pub fn scale(self, k: f64) -> Self {
        Self {
            re: self.re * k,
            im: self.im * k,
        }
    }
}

/// A precomputed transform of one length.
#[derive(Clone, Debug)]
pub struct Fft {
    n: usize,
    kind: Kind,
}

#[derive(Clone, Debug)]
enum Kind {
    Radix2(Radix2),
    Bluestein {
        inner: Radix2,
        /// e^{−iπk²/n}, k = 0..n.
        chirp: Vec<Complex>,
        /// FFT of the conjugate chirp, zero-padded and wrapped to the inner length.
        filter: Vec<Complex>,
    },
}

#[derive(Clone, Debug)]
struct Radix2 {
    n: usize,
    /// e^{−2πik/n}, k = 0..n/2.
    twiddles: Vec<Complex>,
}

impl Radix2 {
    fn new(n: usize) -> Self {
        debug_assert!(n.is_power_of_two());
        Self {
            n,
            twiddles: (0..n / 2)
                .map(|k| Complex::cis(-2.0 * PI * k as f64 / n as f64))
                .collect(),
        }
    }

    /// In-place forward transform (no scaling).
    fn forward(&self, x: &mut [Complex]) {
        let n = self.n;
        if n <= 1 {
            return;
        }
        let bits = n.trailing_zeros();
        for i in 0..n {
            let j = i.reverse_bits() >> (usize::BITS - bits);
            if j > i {
                x.swap(i, j);
            }
        }
        let mut len = 2;
        while len <= n {
            let half = len / 2;
            let stride = n / len;
            for start in (0..n).step_by(len) {
                for k in 0..half {
                    let w = self.twiddles[k * stride];
                    let a = x[start + k];
                    let b = x[start + k + half].times(w);
                    x[start + k] = a.plus(b);
                    x[start + k + half] = a.minus(b);
                }
            }
            len *= 2;
        }
    }
}

impl Fft {
    /// A transform of length `n` (≥ 1).
    pub fn new(n: usize) -> Self {
        assert!(n >= 1, "an FFT needs at least one point");
        if n.is_power_of_two() {
            return Self {
                n,
                kind: Kind::Radix2(Radix2::new(n)),
            };
        }
        let m = (2 * n - 1).next_power_of_two();
        let inner = Radix2::new(m);
        // k² mod 2n keeps the chirp's phase exact for large k.
        let chirp: Vec<Complex> = (0..n)
            .map(|k| {
                let k2 = (k as u128 * k as u128 % (2 * n as u128)) as f64;
                Complex::cis(-PI * k2 / n as f64)
            })
            .collect();
        let mut filter = vec![Complex::default(); m];
        filter[0] = chirp[0].conj();
        for k in 1..n {
            filter[k] = chirp[k].conj();
            filter[m - k] = chirp[k].conj();
        }
        inner.forward(&mut filter);
        Self {
            n,
            kind: Kind::Bluestein {
                inner,
                chirp,
                filter,
            },
        }
    }

    /// The transform length.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True for the trivial length 0 (never: lengths start at 1).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Forward transform X_k = Σ x_j e^{−2πijk/n}, in place; `scratch` is reused between
    /// calls.
    pub fn forward(&self, x: &mut [Complex], scratch: &mut Vec<Complex>) {
        assert_eq!(x.len(), self.n, "FFT length");
        match &self.kind {
            Kind::Radix2(r) => r.forward(x),
            Kind::Bluestein {
                inner,
                chirp,
                filter,
            } => {
                let m = inner.n;
                scratch.clear();
                scratch.resize(m, Complex::default());
                for k in 0..self.n {
                    scratch[k] = x[k].times(chirp[k]);
                }
                inner.forward(scratch);
                for (s, f) in scratch.iter_mut().zip(filter) {
                    *s = s.times(*f);
                }
                // Inverse through the forward transform: conj(FFT(conj(y))) / m.
                for s in scratch.iter_mut() {
                    *s = s.conj();
                }
                inner.forward(scratch);
                let inv_m = 1.0 / m as f64;
                for k in 0..self.n {
                    x[k] = scratch[k].conj().scale(inv_m).times(chirp[k]);
                }
            }
        }
    }

    /// Inverse transform x_j = (1/n) Σ X_k e^{2πijk/n}, in place.
    pub fn inverse(&self, x: &mut [Complex], scratch: &mut Vec<Complex>) {
        for v in x.iter_mut() {
            *v = v.conj();
        }
        self.forward(x, scratch);
        let inv = 1.0 / self.n as f64;
        for v in x.iter_mut() {
            *v = v.conj().scale(inv);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(x: &[Complex]) -> Vec<Complex> {
        let n = x.len();
        (0..n)
            .map(|k| {
                x.iter()
                    .enumerate()
                    .fold(Complex::default(), |acc, (j, v)| {
                        acc.plus(v.times(Complex::cis(-2.0 * PI * (j * k) as f64 / n as f64)))
                    })
            })
            .collect()
    }

    #[test]
    fn fft_matches_the_naive_dft_for_any_length() {
        for n in [1usize, 2, 3, 5, 8, 12, 15, 64, 96, 100, 240] {
            let x: Vec<Complex> = (0..n)
                .map(|i| Complex::new((i as f64 * 0.7).sin(), (i as f64 * 1.3).cos() * 0.5))
                .collect();
            let expected = naive(&x);
            let fft = Fft::new(n);
            let mut y = x.clone();
            let mut scratch = Vec::new();
            fft.forward(&mut y, &mut scratch);
            for (a, b) in y.iter().zip(&expected) {
                assert!(a.minus(*b).abs() < 1e-9 * n as f64, "n = {n}");
            }
            fft.inverse(&mut y, &mut scratch);
            for (a, b) in y.iter().zip(&x) {
                assert!(a.minus(*b).abs() < 1e-12 * n as f64, "round trip n = {n}");
            }
        }
    }
}
