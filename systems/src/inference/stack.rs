//! A stack of unpadded convolutions (an observation encoder) run over a whole batch in fixed
//! chunks of samples, each chunk im2col + `gemm` in per-thread scratch that is reused across
//! calls, chunks spread over the [`Parallelism`] pool. The chunking depends only on the batch
//! size, so the output is bit-identical for any thread count.

use std::cell::RefCell;

use panofleet_engine::resources::Parallelism;

use super::InferenceError;
use super::conv::{Conv2d, chw_to_hwc};

/// Convolutions applied in sequence to `channels × side × side` inputs.
#[derive(Clone, Debug)]
pub struct ConvStack {
    layers: Vec<Conv2d>,
    in_channels: usize,
    in_side: usize,
}

#[derive(Default)]
struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
    im2col: Vec<f32>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

impl ConvStack {
    /// A stack for inputs of `in_channels × in_side × in_side`; each layer must read the
    /// previous one's channels and leave an output of at least 1 × 1.
    pub fn new(
        layers: Vec<Conv2d>,
        in_channels: usize,
        in_side: usize,
    ) -> Result<Self, InferenceError> {
        let (mut c, mut side) = (in_channels, in_side);
        for (i, l) in layers.iter().enumerate() {
            if l.in_channels() != c {
                return Err(InferenceError::Chain(format!(
                    "layer {i} reads {} channels but receives {c}",
                    l.in_channels()
                )));
            }
            if l.kernel() > side {
                return Err(InferenceError::Chain(format!(
                    "layer {i} has a {}×{} kernel but receives {side}×{side}",
                    l.kernel(),
                    l.kernel()
                )));
            }
            c = l.out_channels();
            side = l.out_side(side);
        }
        Ok(Self {
            layers,
            in_channels,
            in_side,
        })
    }

    /// The layers.
    pub fn layers(&self) -> &[Conv2d] {
        &self.layers
    }

    /// Floats per input sample.
    pub fn in_len(&self) -> usize {
        self.in_channels * self.in_side * self.in_side
    }

    /// Side of the last feature map.
    pub fn out_side(&self) -> usize {
        self.layers.iter().fold(self.in_side, |s, l| l.out_side(s))
    }

    /// Floats per output sample (the flattened last feature map, in PyTorch's C, H, W order).
    pub fn out_len(&self) -> usize {
        let c = self
            .layers
            .last()
            .map_or(self.in_channels, Conv2d::out_channels);
        c * self.out_side() * self.out_side()
    }

    /// Multiply-adds per sample.
    pub fn macs_per_sample(&self) -> usize {
        let mut side = self.in_side;
        let mut total = 0;
        for l in &self.layers {
            total += l.macs(side);
            side = l.out_side(side);
        }
        total
    }

    /// Samples per chunk for a batch of `samples` (a function of the batch only, never of
    /// the thread count).
    pub fn chunk_samples(samples: usize) -> usize {
        // Larger chunks amortise gemm's packing of the weights (measured: 800×576×128 runs
        // ~1.6× faster per flop than 200×576×128); small batches keep chunks small so that
        // two threads still share the work.
        match samples {
            0..=47 => 8,
            48..=191 => 16,
            _ => 32,
        }
    }

    /// Runs the stack on `samples` channel-first inputs (`[samples × C × side × side]`) into
    /// `out` (`[samples × out_len]`).
    pub fn forward(
        &self,
        input: &[f32],
        samples: usize,
        out: &mut [f32],
        parallelism: &Parallelism,
    ) {
        let (in_len, out_len) = (self.in_len(), self.out_len());
        assert!(input.len() >= samples * in_len && out.len() >= samples * out_len);
        let chunk = Self::chunk_samples(samples);
        parallelism.for_each_chunk_mut(&mut out[..samples * out_len], chunk * out_len, |c, dst| {
            let n = dst.len() / out_len;
            let src = &input[c * chunk * in_len..(c * chunk + n) * in_len];
            SCRATCH.with(|s| self.forward_chunk(src, n, dst, &mut s.borrow_mut()));
        });
    }

    fn forward_chunk(&self, input: &[f32], samples: usize, out: &mut [f32], s: &mut Scratch) {
        let Scratch { a, b, im2col } = s;
        a.resize(samples * self.in_len(), 0.0);
        chw_to_hwc(input, samples, self.in_channels, self.in_side, a);
        let mut side = self.in_side;
        for layer in &self.layers {
            let o = layer.out_side(side);
            b.resize(samples * o * o * layer.out_channels(), 0.0);
            layer.forward(a, side, samples, im2col, b);
            std::mem::swap(a, b);
            side = o;
        }
        let c = self
            .layers
            .last()
            .map_or(self.in_channels, Conv2d::out_channels);
        let pixels = side * side;
        if pixels == 1 {
            out.copy_from_slice(&a[..samples * c]);
        } else {
            // HWC → CHW, PyTorch's flatten order.
            for smp in 0..samples {
                for p in 0..pixels {
                    for ch in 0..c {
                        out[smp * c * pixels + ch * pixels + p] = a[(smp * pixels + p) * c + ch];
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inference::Activation;

    fn stack() -> ConvStack {
        let w1: Vec<f32> = (0..4 * 2 * 9)
            .map(|i| ((i * 31) % 23) as f32 / 11.0 - 1.0)
            .collect();
        let w2: Vec<f32> = (0..3 * 4 * 9)
            .map(|i| ((i * 17) % 29) as f32 / 14.0 - 1.0)
            .collect();
        ConvStack::new(
            vec![
                Conv2d::from_torch(&w1, &[0.1; 4], 4, 2, 3, Activation::LeakyRelu(0.2)).unwrap(),
                Conv2d::from_torch(&w2, &[-0.1; 3], 3, 4, 3, Activation::Identity).unwrap(),
            ],
            2,
            6,
        )
        .unwrap()
    }

    #[test]
    fn outputs_are_bit_identical_for_one_and_two_threads_and_per_sample() {
        let s = stack();
        let samples = 37;
        let x: Vec<f32> = (0..samples * s.in_len())
            .map(|i| ((i * 7) % 5) as f32 - 2.0)
            .collect();
        let mut one = vec![0.0; samples * s.out_len()];
        let mut two = vec![0.0; samples * s.out_len()];
        s.forward(&x, samples, &mut one, &Parallelism::serial());
        s.forward(&x, samples, &mut two, &Parallelism::with_threads(2));
        assert_eq!(one, two);
        assert_eq!(s.out_len(), 3 * 4);
    }

    #[test]
    fn layers_that_do_not_chain_are_refused() {
        let w = vec![0.0; 4 * 3 * 9];
        let l = Conv2d::from_torch(&w, &[0.0; 4], 4, 3, 3, Activation::Identity).unwrap();
        assert!(ConvStack::new(vec![l], 2, 6).is_err());
    }
}
