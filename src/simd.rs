//! Eight f64 lanes on three instruction sets: one AVX-512 register, two AVX2 registers, or a
//! plain array (baseline x86-64 and every other target). Every operation is a single IEEE
//! operation per lane (no FMA, no reassociation), so a kernel written once over [`F64x8`] gives
//! the same bits on all three; [`exp`] is the learner's exponential in that form.
//!
//! Everything here is crate-private. The vector types' safe methods run AVX-512 or AVX2
//! instructions, so the crate keeps one rule: an [`Avx512`] or [`Avx2`] value is only made and
//! used inside a function compiled with that instruction set (`#[target_feature]`), and such a
//! function is only called with the matching token of an [`Arch`] in hand, which only a run-time
//! check makes (pulp's `Arch` / `V3::try_new`). A safe caller outside the crate reaches none of it.

#![warn(clippy::undocumented_unsafe_blocks, clippy::missing_safety_doc)]

/// Eight f64 lanes. Loads and stores are unaligned and touch exactly 8 values.
pub(crate) trait F64x8: Copy {
    /// One bit (or lane) per lane.
    type Mask: Copy;
    /// # Safety
    /// `p` must be valid for reading 8 values.
    unsafe fn load(p: *const f64) -> Self;
    /// # Safety
    /// `p` must be valid for writing 8 values.
    unsafe fn store(self, p: *mut f64);
    fn splat(x: f64) -> Self;
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    /// `if self < o { self } else { o }` per lane (x86's MINPD: `o` when either is NaN).
    fn min(self, o: Self) -> Self;
    /// `if self > o { self } else { o }` per lane (x86's MAXPD: `o` when either is NaN).
    fn max(self, o: Self) -> Self;
    fn abs(self) -> Self;
    /// `self <= o` per lane, false for NaN.
    fn le(self, o: Self) -> Self::Mask;
    /// The lanes below `n`.
    fn first(n: usize) -> Self::Mask;
    /// `m & !not`.
    fn and_not(m: Self::Mask, not: Self::Mask) -> Self::Mask;
    /// `a | b`.
    fn or(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn count(m: Self::Mask) -> u32;
    /// Whether any lane is set.
    fn any(m: Self::Mask) -> bool;
    /// `a & b`.
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// The lanes whose bit is set in `bits` (bit k: lane k).
    fn from_bits(bits: u8) -> Self::Mask;
    /// `if m { a } else { b }` per lane.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// exp's scaling 2^k from `t = x * log2(e) + MAGIC`: k + 1023 in the exponent field, where
    /// k = bits(t) - bits(MAGIC) lies in [-1023, 1024] for the clamped x.
    fn exp_scale(t: Self) -> Self;
    fn to_array(self) -> [f64; 8];
    /// Lane `k` (< 8).
    fn lane(self, k: usize) -> f64;
    /// The lanes moved up by `r` (< 8), round: lane `(k + r) % 8` of the result is lane `k`.
    fn rotate(self, r: usize) -> Self;
    /// The lanes' sum in a fixed order: ((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7)).
    fn tree(self) -> f64;
}

use crate::fastexp::{EXP_CLAMP, Isa, LN2_HI, LN2_LO, LOG2E, MAGIC};

/// The Taylor coefficients of exp from 1/2! on, in pairs (1/k!, 1/(k+1)!): Estrin's scheme's
/// first level is c_k + r c_(k+1).
const EXP_PAIRS: [(f64, f64); 6] = [
    (0.5, 1.0 / 6.0),
    (1.0 / 24.0, 1.0 / 120.0),
    (1.0 / 720.0, 1.0 / 5_040.0),
    (1.0 / 40_320.0, 1.0 / 362_880.0),
    (1.0 / 3_628_800.0, 1.0 / 39_916_800.0),
    (1.0 / 479_001_600.0, 1.0 / 6_227_020_800.0),
];

/// exp per lane, the same operations in the same order as [`crate::fastexp::exp`] (and so the
/// same bits): clamp, Cody-Waite reduction, the degree-13 polynomial in Estrin's form, scaling.
/// It is the first half of [`exp2`] (the compiler drops the second, the same computation).
#[inline(always)]
pub(crate) fn exp<V: F64x8>(x: V) -> V {
    exp2(x, x).0
}

/// [`exp`] of two vectors, statement by statement in lockstep, so that the two chains of
/// dependent operations are interleaved in the instruction stream and overlap in the processor
/// (one exp's chain is about 60 cycles; the processor can run two at once). The same bits as
/// two calls of [`exp`].
#[inline(always)]
pub(crate) fn exp2<V: F64x8>(x: V, y: V) -> (V, V) {
    let s = V::splat;
    // f64::clamp, NaN kept: min(hi, x) is x for NaN, and so is max(lo, .).
    let (lo, hi) = (s(EXP_CLAMP.0), s(EXP_CLAMP.1));
    let (x, y) = (lo.max(hi.min(x)), lo.max(hi.min(y)));
    let (tx, ty) = (x.mul(s(LOG2E)).add(s(MAGIC)), y.mul(s(LOG2E)).add(s(MAGIC)));
    let (kx, ky) = (tx.sub(s(MAGIC)), ty.sub(s(MAGIC)));
    let rx = x.sub(kx.mul(s(LN2_HI))).sub(kx.mul(s(LN2_LO)));
    let ry = y.sub(ky.mul(s(LN2_HI))).sub(ky.mul(s(LN2_LO)));
    let (rx2, ry2) = (rx.mul(rx), ry.mul(ry));
    let (rx4, ry4) = (rx2.mul(rx2), ry2.mul(ry2));
    let (rx8, ry8) = (rx4.mul(rx4), ry4.mul(ry4));
    let q0 = (s(1.0).add(rx), s(1.0).add(ry));
    let (q1, q2, q3) = (pair(EXP_PAIRS[0], rx, ry), pair(EXP_PAIRS[1], rx, ry), pair(EXP_PAIRS[2], rx, ry));
    let (q4, q5, q6) = (pair(EXP_PAIRS[3], rx, ry), pair(EXP_PAIRS[4], rx, ry), pair(EXP_PAIRS[5], rx, ry));
    let s0 = (q0.0.add(rx2.mul(q1.0)), q0.1.add(ry2.mul(q1.1)));
    let s1 = (q2.0.add(rx2.mul(q3.0)), q2.1.add(ry2.mul(q3.1)));
    let s2 = (q4.0.add(rx2.mul(q5.0)), q4.1.add(ry2.mul(q5.1)));
    let t0 = (s0.0.add(rx4.mul(s1.0)), s0.1.add(ry4.mul(s1.1)));
    let t1 = (s2.0.add(rx4.mul(q6.0)), s2.1.add(ry4.mul(q6.1)));
    let p = (t0.0.add(rx8.mul(t1.0)), t0.1.add(ry8.mul(t1.1)));
    (p.0.mul(V::exp_scale(tx)), p.1.mul(V::exp_scale(ty)))
}

/// Estrin's first level c_k + r c_(k+1) for two vectors. A function, not a closure inside
/// [`exp2`]: a closure is not always inlined, and out of line it lacks the caller's target
/// features, so every intrinsic in it becomes a call (the AVX2 step took 10x as long; the same
/// holds for `array::map`).
#[inline(always)]
fn pair<V: F64x8>((a, b): (f64, f64), x: V, y: V) -> (V, V) {
    let s = V::splat;
    (s(a).add(x.mul(s(b))), s(a).add(y.mul(s(b))))
}

/// The mask operations of the implementations whose mask is a byte, one bit a lane (the plain
/// array and AVX-512's `__mmask8`).
macro_rules! u8_mask_ops {
    () => {
        #[inline(always)]
        fn first(n: usize) -> u8 {
            if n >= 8 { 0xff } else { (1u8 << n) - 1 }
        }
        #[inline(always)]
        fn and_not(m: u8, not: u8) -> u8 {
            m & !not
        }
        #[inline(always)]
        fn or(a: u8, b: u8) -> u8 {
            a | b
        }
        #[inline(always)]
        fn count(m: u8) -> u32 {
            m.count_ones()
        }
        #[inline(always)]
        fn any(m: u8) -> bool {
            m != 0
        }
        #[inline(always)]
        fn and(a: u8, b: u8) -> u8 {
            a & b
        }
        #[inline(always)]
        fn from_bits(bits: u8) -> u8 {
            bits
        }
    };
}

/// The plain-array lanes: baseline code, and the reference for the others.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Scalar(pub(crate) [f64; 8]);

impl Scalar {
    #[inline(always)]
    fn map(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        Scalar(std::array::from_fn(|k| f(self.0[k], o.0[k])))
    }
}

impl F64x8 for Scalar {
    type Mask = u8;
    #[inline(always)]
    unsafe fn load(p: *const f64) -> Self {
        // SAFETY: the caller guarantees 8 readable values.
        Scalar(unsafe { std::ptr::read_unaligned(p as *const [f64; 8]) })
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f64) {
        // SAFETY: the caller guarantees 8 writable values.
        unsafe { std::ptr::write_unaligned(p as *mut [f64; 8], self.0) }
    }
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Scalar([x; 8])
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self.map(o, |a, b| a + b)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self.map(o, |a, b| a - b)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self.map(o, |a, b| a * b)
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        self.map(o, |a, b| if a < b { a } else { b })
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        self.map(o, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Scalar(self.0.map(f64::abs))
    }
    #[inline(always)]
    fn le(self, o: Self) -> u8 {
        (0..8).fold(0, |m, k| m | (((self.0[k] <= o.0[k]) as u8) << k))
    }
    u8_mask_ops!();
    #[inline(always)]
    fn select(m: u8, a: Self, b: Self) -> Self {
        Scalar(std::array::from_fn(|k| if m >> k & 1 == 1 { a.0[k] } else { b.0[k] }))
    }
    #[inline(always)]
    fn exp_scale(t: Self) -> Self {
        Scalar(t.0.map(|x| f64::from_bits(crate::fastexp::scale_bits(x.to_bits()))))
    }
    #[inline(always)]
    fn to_array(self) -> [f64; 8] {
        self.0
    }
    #[inline(always)]
    fn lane(self, k: usize) -> f64 {
        self.0[k]
    }
    #[inline(always)]
    fn rotate(self, r: usize) -> Self {
        Scalar(std::array::from_fn(|k| self.0[(k + 8 - r) % 8]))
    }
    #[inline(always)]
    fn tree(self) -> f64 {
        let a = self.0;
        ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{Avx2, Avx2Token, Avx512, Avx512Token};

/// The kernels' instruction set with its proof: a token of [`Avx512Token`] or [`Avx2Token`] exists
/// only where the processor has been checked to run it, so a kernel compiled for it may be called
/// with the token in hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Arch {
    Scalar,
    #[cfg(target_arch = "x86_64")]
    Avx2(Avx2Token),
    #[cfg(target_arch = "x86_64")]
    Avx512(Avx512Token),
}

impl Arch {
    /// The kernels of `isa`, if this processor runs them.
    pub(crate) fn new(isa: Isa) -> Option<Arch> {
        match isa {
            Isa::Baseline => Some(Arch::Scalar),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => Avx2Token::try_new().map(Arch::Avx2),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => Avx512Token::try_new().map(Arch::Avx512),
            #[cfg(not(target_arch = "x86_64"))]
            _ => None,
        }
    }

    /// The kernels of [`crate::fastexp::isa`] (the plain lanes should it name one this processor
    /// lacks, which it never does).
    pub(crate) fn detect() -> Arch {
        Arch::new(crate::fastexp::isa()).unwrap_or(Arch::Scalar)
    }

    pub(crate) fn isa(self) -> Isa {
        match self {
            Arch::Scalar => Isa::Baseline,
            #[cfg(target_arch = "x86_64")]
            Arch::Avx2(_) => Isa::Avx2,
            #[cfg(target_arch = "x86_64")]
            Arch::Avx512(_) => Isa::Avx512,
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    //! The AVX-512 and AVX2 lanes, and their tokens. The vector types' methods are safe to call
    //! only where their instruction set is enabled (see the module docs of [`super`]): every
    //! `unsafe` block below relies on that and on nothing else, unless its comment says more.
    use super::F64x8;
    use crate::fastexp::SCALE_OFFSET;
    use std::arch::x86_64::*;

    /// Proof that this processor runs AVX-512F and POPCNT: made only by [`Avx512Token::try_new`].
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub(crate) struct Avx512Token {
        _checked: (),
    }

    impl Avx512Token {
        /// The token, if the processor has AVX-512F and POPCNT.
        pub(crate) fn try_new() -> Option<Self> {
            (is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("popcnt")).then_some(Self { _checked: () })
        }
    }

    /// Proof that this processor runs AVX2 and POPCNT: made only by [`Avx2Token::try_new`].
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub(crate) struct Avx2Token {
        _checked: (),
    }

    impl Avx2Token {
        /// The token, if the processor has AVX2 and POPCNT.
        pub(crate) fn try_new() -> Option<Self> {
            (is_x86_feature_detected!("avx2") && is_x86_feature_detected!("popcnt")).then_some(Self { _checked: () })
        }
    }

    /// One AVX-512 register. Only made and used in code compiled with AVX-512F, which is only
    /// called with an [`Avx512Token`].
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx512(__m512d);

    /// Methods that apply one AVX-512 intrinsic to the lanes of `self` and `o`.
    macro_rules! avx512_lanewise {
        ($($name:ident => $f:ident),+) => {$(
            #[inline(always)]
            fn $name(self, o: Self) -> Self {
                // SAFETY: AVX-512F is enabled wherever an Avx512 is used (see `Avx512`).
                Avx512(unsafe { $f(self.0, o.0) })
            }
        )+};
    }

    impl F64x8 for Avx512 {
        type Mask = __mmask8;
        #[inline(always)]
        unsafe fn load(p: *const f64) -> Self {
            // SAFETY: the caller guarantees 8 readable values; AVX-512F is enabled (see `Avx512`).
            Avx512(unsafe { _mm512_loadu_pd(p) })
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64) {
            // SAFETY: the caller guarantees 8 writable values; AVX-512F is enabled (see `Avx512`).
            unsafe { _mm512_storeu_pd(p, self.0) }
        }
        #[inline(always)]
        fn splat(x: f64) -> Self {
            // SAFETY: AVX-512F is enabled wherever an Avx512 is made (see `Avx512`).
            Avx512(unsafe { _mm512_set1_pd(x) })
        }
        avx512_lanewise!(add => _mm512_add_pd, sub => _mm512_sub_pd, mul => _mm512_mul_pd,
            min => _mm512_min_pd, max => _mm512_max_pd);
        #[inline(always)]
        fn abs(self) -> Self {
            // SAFETY: AVX-512F is enabled wherever an Avx512 is used (see `Avx512`).
            Avx512(unsafe { _mm512_abs_pd(self.0) })
        }
        #[inline(always)]
        fn le(self, o: Self) -> __mmask8 {
            // SAFETY: AVX-512F is enabled wherever an Avx512 is used (see `Avx512`).
            unsafe { _mm512_cmp_pd_mask::<_CMP_LE_OQ>(self.0, o.0) }
        }
        u8_mask_ops!();
        #[inline(always)]
        fn select(m: __mmask8, a: Self, b: Self) -> Self {
            // SAFETY: AVX-512F is enabled wherever an Avx512 is used (see `Avx512`).
            Avx512(unsafe { _mm512_mask_blend_pd(m, b.0, a.0) })
        }
        #[inline(always)]
        fn exp_scale(t: Self) -> Self {
            // SAFETY: AVX-512F is enabled wherever an Avx512 is used (see `Avx512`).
            unsafe {
                let k = _mm512_sub_epi64(_mm512_castpd_si512(t.0), _mm512_set1_epi64(SCALE_OFFSET as i64));
                Avx512(_mm512_castsi512_pd(_mm512_slli_epi64::<52>(k)))
            }
        }
        #[inline(always)]
        fn to_array(self) -> [f64; 8] {
            let mut a = [0.0; 8];
            // SAFETY: `a` holds 8 writable values; AVX-512F is enabled (see `Avx512`).
            unsafe { _mm512_storeu_pd(a.as_mut_ptr(), self.0) };
            a
        }
        #[inline(always)]
        fn lane(self, k: usize) -> f64 {
            // SAFETY: AVX-512F is enabled wherever an Avx512 is used (see `Avx512`).
            unsafe { _mm512_cvtsd_f64(_mm512_permutexvar_pd(_mm512_set1_epi64(k as i64), self.0)) }
        }
        #[inline(always)]
        fn rotate(self, r: usize) -> Self {
            // vpermpd reads the low 3 bits of each index: lane k takes lane (k + 8 - r) % 8.
            // SAFETY: AVX-512F is enabled wherever an Avx512 is used (see `Avx512`).
            unsafe {
                let i = _mm512_add_epi64(_mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0), _mm512_set1_epi64((8 - r) as i64));
                Avx512(_mm512_permutexvar_pd(i, self.0))
            }
        }
        #[inline(always)]
        fn tree(self) -> f64 {
            // SAFETY: AVX-512F is enabled wherever an Avx512 is used (see `Avx512`).
            unsafe {
                // Lanes 0, 2, 4, 6: a0 + a1, ...; then lanes 0 and 4: (a0 + a1) + (a2 + a3), ...
                let s1 = _mm512_add_pd(self.0, _mm512_permute_pd::<0x55>(self.0));
                let s2 = _mm512_add_pd(s1, _mm512_permutex_pd::<0b10>(s1));
                _mm512_cvtsd_f64(s2) + _mm256_cvtsd_f64(_mm512_extractf64x4_pd::<1>(s2))
            }
        }
    }

    /// Two AVX2 registers: lanes 0-3 and 4-7. Only made and used in code compiled with AVX2,
    /// which is only called with an [`Avx2Token`].
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx2(__m256d, __m256d);

    /// Methods that apply one AVX2 intrinsic to both halves of two values (of `Self`, or of
    /// masks with `mask`). A macro, not a closure: a closure would not inherit the caller's
    /// target features, and its intrinsic would not be inlined.
    macro_rules! avx2_halves {
        ($($name:ident => $f:ident),+) => {$(
            #[inline(always)]
            fn $name(self, o: Self) -> Self {
                // SAFETY: AVX2 is enabled wherever an Avx2 is used (see `Avx2`).
                unsafe { Avx2($f(self.0, o.0), $f(self.1, o.1)) }
            }
        )+};
        (mask $($name:ident($a:ident, $b:ident) => $f:ident($x:ident, $y:ident)),+) => {$(
            #[inline(always)]
            fn $name($a: Self::Mask, $b: Self::Mask) -> Self::Mask {
                // SAFETY: AVX2 is enabled wherever an Avx2 mask is used (see `Avx2`).
                unsafe { ($f($x.0, $y.0), $f($x.1, $y.1)) }
            }
        )+};
    }

    impl F64x8 for Avx2 {
        /// All-ones lanes where set.
        type Mask = (__m256d, __m256d);
        #[inline(always)]
        unsafe fn load(p: *const f64) -> Self {
            // SAFETY: the caller guarantees 8 readable values; AVX2 is enabled (see `Avx2`).
            unsafe { Avx2(_mm256_loadu_pd(p), _mm256_loadu_pd(p.add(4))) }
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64) {
            // SAFETY: the caller guarantees 8 writable values; AVX2 is enabled (see `Avx2`).
            unsafe {
                _mm256_storeu_pd(p, self.0);
                _mm256_storeu_pd(p.add(4), self.1);
            }
        }
        #[inline(always)]
        fn splat(x: f64) -> Self {
            // SAFETY: AVX2 is enabled wherever an Avx2 is made (see `Avx2`).
            let v = unsafe { _mm256_set1_pd(x) };
            Avx2(v, v)
        }
        avx2_halves!(add => _mm256_add_pd, sub => _mm256_sub_pd, mul => _mm256_mul_pd,
            min => _mm256_min_pd, max => _mm256_max_pd);
        #[inline(always)]
        fn abs(self) -> Self {
            // SAFETY: AVX2 is enabled wherever an Avx2 is used (see `Avx2`).
            let m = unsafe { _mm256_castsi256_pd(_mm256_set1_epi64x(i64::MAX)) };
            Avx2::and_bits(self, Avx2(m, m))
        }
        #[inline(always)]
        fn le(self, o: Self) -> Self::Mask {
            // SAFETY: AVX2 is enabled wherever an Avx2 is used (see `Avx2`).
            unsafe { (_mm256_cmp_pd::<_CMP_LE_OQ>(self.0, o.0), _mm256_cmp_pd::<_CMP_LE_OQ>(self.1, o.1)) }
        }
        #[inline(always)]
        fn first(n: usize) -> Self::Mask {
            // SAFETY: AVX2 is enabled wherever an Avx2 mask is made (see `Avx2`).
            unsafe {
                let n = _mm256_set1_pd(n as f64);
                let lo = _mm256_set_pd(3.0, 2.0, 1.0, 0.0);
                let hi = _mm256_set_pd(7.0, 6.0, 5.0, 4.0);
                (_mm256_cmp_pd::<_CMP_LT_OQ>(lo, n), _mm256_cmp_pd::<_CMP_LT_OQ>(hi, n))
            }
        }
        // `m & !not` is ANDNPD(not, m).
        avx2_halves!(mask and_not(m, not) => _mm256_andnot_pd(not, m), or(a, b) => _mm256_or_pd(a, b),
            and(a, b) => _mm256_and_pd(a, b));
        #[inline(always)]
        fn count(m: Self::Mask) -> u32 {
            // SAFETY: AVX2 is enabled wherever an Avx2 mask is used (see `Avx2`).
            unsafe { (_mm256_movemask_pd(m.0) as u32).count_ones() + (_mm256_movemask_pd(m.1) as u32).count_ones() }
        }
        #[inline(always)]
        fn any(m: Self::Mask) -> bool {
            // SAFETY: AVX2 is enabled wherever an Avx2 mask is used (see `Avx2`).
            unsafe { _mm256_movemask_pd(_mm256_or_pd(m.0, m.1)) != 0 }
        }
        #[inline(always)]
        fn from_bits(bits: u8) -> Self::Mask {
            // SAFETY: AVX2 is enabled wherever an Avx2 mask is made (see `Avx2`).
            unsafe {
                let b = _mm256_set1_epi64x(bits as i64);
                let lo = _mm256_set_epi64x(8, 4, 2, 1);
                let hi = _mm256_set_epi64x(128, 64, 32, 16);
                macro_rules! m {
                    ($sel:expr) => {
                        _mm256_castsi256_pd(_mm256_cmpeq_epi64(_mm256_and_si256(b, $sel), $sel))
                    };
                }
                (m!(lo), m!(hi))
            }
        }
        #[inline(always)]
        fn select(m: Self::Mask, a: Self, b: Self) -> Self {
            // SAFETY: AVX2 is enabled wherever an Avx2 is used (see `Avx2`).
            unsafe { Avx2(_mm256_blendv_pd(b.0, a.0, m.0), _mm256_blendv_pd(b.1, a.1, m.1)) }
        }
        #[inline(always)]
        fn exp_scale(t: Self) -> Self {
            macro_rules! half {
                ($t:expr) => {
                    // SAFETY: AVX2 is enabled wherever an Avx2 is used (see `Avx2`).
                    unsafe {
                        let k = _mm256_sub_epi64(_mm256_castpd_si256($t), _mm256_set1_epi64x(SCALE_OFFSET as i64));
                        _mm256_castsi256_pd(_mm256_slli_epi64::<52>(k))
                    }
                };
            }
            Avx2(half!(t.0), half!(t.1))
        }
        #[inline(always)]
        fn to_array(self) -> [f64; 8] {
            let mut a = [0.0; 8];
            // SAFETY: `a` holds 8 writable values.
            unsafe { self.store(a.as_mut_ptr()) };
            a
        }
        #[inline(always)]
        fn lane(self, k: usize) -> f64 {
            self.to_array()[k]
        }
        #[inline(always)]
        fn rotate(self, r: usize) -> Self {
            let a = self.to_array();
            let v: [f64; 8] = std::array::from_fn(|k| a[(k + 8 - r) % 8]);
            // SAFETY: `v` holds 8 readable values.
            unsafe { Avx2::load(v.as_ptr()) }
        }
        #[inline(always)]
        fn tree(self) -> f64 {
            // Per half, lanes 0 and 2: a0 + a1 and a2 + a3 (a macro: see `avx2_halves`).
            macro_rules! half {
                ($h:expr) => {{
                    let s = _mm256_add_pd($h, _mm256_permute_pd::<0b0101>($h));
                    _mm256_cvtsd_f64(s) + _mm_cvtsd_f64(_mm256_extractf128_pd::<1>(s))
                }};
            }
            // SAFETY: AVX2 is enabled wherever an Avx2 is used (see `Avx2`).
            unsafe { half!(self.0) + half!(self.1) }
        }
    }

    impl Avx2 {
        avx2_halves!(and_bits => _mm256_and_pd);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs() -> Vec<f64> {
        let mut v: Vec<f64> = (0..4000).map(|k| -760.0 + 0.37 * k as f64).collect();
        v.extend([0.0, -0.0, 1e-300, -1e-300, 709.9, 710.0, -745.2, -746.0, f64::INFINITY, f64::NEG_INFINITY]);
        v.extend((0..800).map(|k| -3.0 + 0.0071 * k as f64));
        while !v.len().is_multiple_of(8) {
            v.push(0.5);
        }
        v
    }

    #[test]
    fn scalar_lanes_exp_equals_the_scalar_exp() {
        for c in inputs().chunks_exact(8) {
            // SAFETY: a chunk of 8.
            let got = exp(unsafe { Scalar::load(c.as_ptr()) }).to_array();
            for (x, y) in c.iter().zip(got) {
                assert_eq!(crate::fastexp::exp(*x).to_bits(), y.to_bits(), "exp({x})");
            }
        }
        let nan = exp(Scalar::splat(f64::NAN)).to_array();
        assert!(nan.iter().all(|x| x.is_nan()));
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn vector_lanes_equal_scalar_lanes_bit_for_bit() {
        fn check(f: impl Fn(&[f64]) -> [f64; 8]) {
            for c in inputs().chunks_exact(8) {
                // SAFETY: a chunk of 8.
                let want = exp(unsafe { Scalar::load(c.as_ptr()) }).to_array();
                assert_eq!(want.map(f64::to_bits), f(c).map(f64::to_bits), "exp of {c:?}");
            }
        }
        if Avx2Token::try_new().is_some() {
            #[target_feature(enable = "avx2")]
            fn e(c: &[f64]) -> [f64; 8] {
                // SAFETY: a chunk of 8.
                exp(unsafe { Avx2::load(c.as_ptr()) }).to_array()
            }
            // SAFETY: the token says this processor runs AVX2.
            check(|c| unsafe { e(c) });
        }
        if Avx512Token::try_new().is_some() {
            #[target_feature(enable = "avx512f")]
            fn e(c: &[f64]) -> [f64; 8] {
                // SAFETY: a chunk of 8.
                exp(unsafe { Avx512::load(c.as_ptr()) }).to_array()
            }
            // SAFETY: the token says this processor runs AVX-512F.
            check(|c| unsafe { e(c) });
        }
    }

    /// The learner's default kernels are the process's choice of instruction set, and every
    /// instruction set's token exists exactly where its kernels may run.
    #[test]
    fn arch_tokens_follow_the_run_time_check() {
        assert_eq!(Arch::detect().isa(), crate::fastexp::isa());
        assert_eq!(Arch::new(Isa::Baseline), Some(Arch::Scalar));
        #[cfg(target_arch = "x86_64")]
        {
            let has = |f: &[bool]| f.iter().all(|&x| x);
            use std::arch::is_x86_feature_detected as d;
            assert_eq!(Arch::new(Isa::Avx2).is_some(), has(&[d!("avx2"), d!("popcnt")]));
            assert_eq!(Arch::new(Isa::Avx512).is_some(), has(&[d!("avx512f"), d!("popcnt")]));
        }
    }

    /// exp2 is two exps, bit for bit.
    #[test]
    fn exp2_is_two_exps() {
        let v = inputs();
        for (c, d) in v.chunks_exact(8).zip(v.chunks_exact(8).rev()) {
            // SAFETY: chunks of 8.
            let (x, y) = unsafe { (Scalar::load(c.as_ptr()), Scalar::load(d.as_ptr())) };
            let (a, b) = exp2(x, y);
            assert_eq!(a.to_array().map(f64::to_bits), exp(x).to_array().map(f64::to_bits));
            assert_eq!(b.to_array().map(f64::to_bits), exp(y).to_array().map(f64::to_bits));
        }
    }

    /// The lane moves and the fixed sum tree give the plain lanes' values on every instruction set.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn lane_rotate_and_tree_equal_the_plain_lanes() {
        fn lanes<V: F64x8>(c: &[f64]) -> Vec<u64> {
            // SAFETY: a chunk of 8.
            let v = unsafe { V::load(c.as_ptr()) };
            let mut out: Vec<f64> = (0..8).map(|k| v.lane(k)).collect();
            for r in 0..8 {
                out.extend(v.rotate(r).to_array());
            }
            out.push(v.tree());
            out.into_iter().map(f64::to_bits).collect()
        }
        // Values whose sums round differently in other orders.
        let c: Vec<f64> =
            (0..8).map(|k| (1.0 + k as f64 * 0.37).powi(7 * k - 20) * if k % 3 == 0 { -1.0 } else { 1.0 }).collect();
        let want = lanes::<Scalar>(&c);
        let a = c.clone();
        assert_eq!(f64::from_bits(want[8 + 8 * 3 + 3]), a[0], "rotate(3) puts lane 0 at lane 3");
        assert_eq!(want[72], (((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))).to_bits());
        if Avx2Token::try_new().is_some() {
            #[target_feature(enable = "avx2")]
            fn f(c: &[f64]) -> Vec<u64> {
                lanes::<Avx2>(c)
            }
            // SAFETY: the token says this processor runs AVX2.
            assert_eq!(want, unsafe { f(&c) }, "AVX2");
        }
        if Avx512Token::try_new().is_some() {
            #[target_feature(enable = "avx512f")]
            fn f(c: &[f64]) -> Vec<u64> {
                lanes::<Avx512>(c)
            }
            // SAFETY: the token says this processor runs AVX-512F.
            assert_eq!(want, unsafe { f(&c) }, "AVX-512");
        }
    }
}
