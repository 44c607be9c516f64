//! The measured roofline: this core's fused multiply-add throughput in
//! `f64`, for each vector width the CPU has (AVX2: 4 lanes, AVX-512: 8
//! lanes). Independent accumulator chains `a <- a b + c` (12 for AVX2, which
//! has 16 registers; 16 for AVX-512), enough to cover the FMA latency (4
//! cycles) on two ports; each FMA is 2 flops per lane. Criterion's throughput line (`Gelem/s`) is
//! GFLOP/s. The CPU model is printed first.
//!
//! Run: `cargo bench --bench roofline`. Every GFLOP/s figure in
//! docs/performance.md is quoted as a fraction of the peak this measures on
//! the same machine.
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

/// Iterations per measured call.
const ITERS: usize = 1 << 12;

/// The CPU model from `/proc/cpuinfo` (Linux), else "unknown".
fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

#[cfg(target_arch = "x86_64")]
mod kernels {
    #![allow(unsafe_code)]
    use core::arch::x86_64::*;

    /// 12 chains of 4-lane FMAs (with the two constants, 14 of the 16 ymm
    /// registers; 8 chains cover 4 cycles of latency on two ports),
    /// `ITERS` times; returns a sum so that nothing is optimised away.
    #[target_feature(enable = "avx2,fma")]
    pub fn fma256(iters: usize, b: f64, c: f64) -> f64 {
        let (vb, vc) = (_mm256_set1_pd(b), _mm256_set1_pd(c));
        let mut a = [_mm256_set1_pd(1.0); 12];
        for (k, x) in a.iter_mut().enumerate() {
            *x = _mm256_set1_pd(1.0 + k as f64 * 1e-3);
        }
        for _ in 0..iters {
            for x in a.iter_mut() {
                *x = _mm256_fmadd_pd(*x, vb, vc);
            }
        }
        let mut s = _mm256_setzero_pd();
        for x in a {
            s = _mm256_add_pd(s, x);
        }
        let mut out = [0.0; 4];
        // SAFETY: `out` holds four f64.
        unsafe { _mm256_storeu_pd(out.as_mut_ptr(), s) };
        out.iter().sum()
    }

    /// 16 chains of 8-lane FMAs (of the 32 zmm registers).
    #[target_feature(enable = "avx512f,fma")]
    pub fn fma512(iters: usize, b: f64, c: f64) -> f64 {
        let (vb, vc) = (_mm512_set1_pd(b), _mm512_set1_pd(c));
        let mut a = [_mm512_set1_pd(1.0); 16];
        for (k, x) in a.iter_mut().enumerate() {
            *x = _mm512_set1_pd(1.0 + k as f64 * 1e-3);
        }
        for _ in 0..iters {
            for x in a.iter_mut() {
                *x = _mm512_fmadd_pd(*x, vb, vc);
            }
        }
        let mut s = _mm512_setzero_pd();
        for x in a {
            s = _mm512_add_pd(s, x);
        }
        _mm512_reduce_add_pd(s)
    }
}

fn roofline(c: &mut Criterion) {
    eprintln!("CPU: {}", cpu_model());
    let mut g = c.benchmark_group("roofline");
    #[cfg(target_arch = "x86_64")]
    {
        // b < 1 and c > 0 keep the chains finite: a -> c / (1 - b).
        let (b, cc) = (0.999_999, 1e-6);
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            g.throughput(Throughput::Elements((ITERS * 12 * 4 * 2) as u64));
            g.bench_function("fma_f64/avx2_4_lanes", |bn| {
                // SAFETY: the CPU has AVX2 and FMA (checked above).
                #[allow(unsafe_code)]
                bn.iter(|| unsafe {
                    kernels::fma256(black_box(ITERS), black_box(b), black_box(cc))
                })
            });
        }
        if std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("fma") {
            g.throughput(Throughput::Elements((ITERS * 16 * 8 * 2) as u64));
            g.bench_function("fma_f64/avx512_8_lanes", |bn| {
                // SAFETY: the CPU has AVX-512F and FMA (checked above).
                #[allow(unsafe_code)]
                bn.iter(|| unsafe {
                    kernels::fma512(black_box(ITERS), black_box(b), black_box(cc))
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, roofline);
criterion_main!(benches);
