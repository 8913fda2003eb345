//! A branch-free polynomial exp for one value, and its constants: the scalar reference of the
//! 8-lane exp of the `simd` module, which performs the same IEEE operations in the same order on
//! every instruction set (Rust never contracts `a * b + c` into an FMA), so results are
//! bit-identical on a baseline x86-64, an AVX2 and an AVX-512 machine.

pub(crate) const LOG2E: f64 = std::f64::consts::LOG2_E;
/// ln 2 split so that `k * LN2_HI` is exact for |k| < 2^11.
pub(crate) const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
pub(crate) const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// exp's arguments are clamped to this range (see [`exp`]).
pub(crate) const EXP_CLAMP: (f64, f64) = (-709.0, 710.0);
/// 1.5 * 2^52: adding it rounds to the nearest integer, kept in the low mantissa bits.
pub(crate) const MAGIC: f64 = 6_755_399_441_055_744.0;

/// exp(x) for one value: Cody-Waite reduction to |r| <= ln(2)/2 and a degree-13 Taylor
/// polynomial in Estrin's form (truncation error below 5e-18 relative), then scaling by 2^k.
/// Arguments are clamped to [-709, 710], so that k lies in [-1023, 1024] and one multiplication
/// by 2^k, built in the exponent field, applies it: the relative error is about 2 ulp wherever
/// the result is a normal number, k = -1023 gives exactly 0 (so exp flushes to 0 below
/// x ≈ -708.74, where libm's result would be subnormal), and k = 1024 gives +inf (from
/// x ≈ 709.44, where libm's overflows from 709.78). NaN stays NaN.
#[inline(always)]
pub(crate) fn exp(x: f64) -> f64 {
    let x = x.clamp(EXP_CLAMP.0, EXP_CLAMP.1);
    let t = x * LOG2E + MAGIC;
    let k = t - MAGIC;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // Estrin's scheme: a shallow dependency chain, so several vectors overlap in flight.
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let q0 = 1.0 + r;
    let q1 = 0.5 + r * (1.0 / 6.0);
    let q2 = 1.0 / 24.0 + r * (1.0 / 120.0);
    let q3 = 1.0 / 720.0 + r * (1.0 / 5_040.0);
    let q4 = 1.0 / 40_320.0 + r * (1.0 / 362_880.0);
    let q5 = 1.0 / 3_628_800.0 + r * (1.0 / 39_916_800.0);
    let q6 = 1.0 / 479_001_600.0 + r * (1.0 / 6_227_020_800.0);
    let s0 = q0 + r2 * q1;
    let s1 = q2 + r2 * q3;
    let s2 = q4 + r2 * q5;
    let t0 = s0 + r4 * s1;
    let t1 = s2 + r4 * q6;
    let p = t0 + r8 * t1;
    p * f64::from_bits(scale_bits(t.to_bits()))
}

/// The bits of 2^k from those of `t = x * LOG2E + MAGIC`, where k = bits(t) - bits(MAGIC) lies
/// in [-1023, 1024] for the clamped x: k + 1023 in the exponent field (0 for k = -1023, the
/// bits of +inf for k = 1024).
#[inline(always)]
pub(crate) const fn scale_bits(t: u64) -> u64 {
    t.wrapping_sub(SCALE_OFFSET) << 52
}

/// bits(MAGIC) - 1023, so that bits(t) minus it is k + 1023.
pub(crate) const SCALE_OFFSET: u64 = MAGIC.to_bits() - 1023;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_within_a_few_ulp_of_libm() {
        let mut worst: f64 = 0.0;
        for k in 0..200_000 {
            let x = -40.0 + 80.0 * (k as f64) / 200_000.0;
            let (a, b) = (exp(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 1e-15, "worst relative error {worst:e}");
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-1000.0), 0.0);
        assert_eq!(exp(-708.8), 0.0);
        let tiny = exp(-708.3);
        assert!(tiny.is_normal() && ((tiny - (-708.3f64).exp()) / tiny).abs() < 1e-15);
        assert_eq!(exp(709.5), f64::INFINITY);
        assert!(((exp(709.4) - 709.4f64.exp()) / exp(709.4)).abs() < 1e-15);
        assert!(exp(f64::NAN).is_nan());
    }
}
