//! Eight f64 lanes on three instruction sets, and the choice among them at run time: one
//! AVX-512 register, two AVX2 registers, or a plain array (baseline x86-64 and every other
//! target). Every operation is a single IEEE operation per lane (no FMA, no reassociation), so a
//! kernel written once over [`Simd`] gives the same bits on all three; [`Simd::exp`] is the
//! learner's exponential in that form.
//!
//! An instruction set is a token ([`Scalar`], [`Avx2`], [`Avx512`]): a zero-sized value that
//! only a run-time check of the processor makes, so holding one proves that its instructions
//! run. The vector operations are the token's methods on plain-data vectors, and
//! [`Simd::vectorize`] runs code generic over [`Simd`] in one function compiled with the token's
//! target features, where those methods inline (pulp's `Simd::vectorize` and `WithSimd`).
//! Everything here but [`Isa`] and [`isa`] is crate-private.

#![warn(clippy::undocumented_unsafe_blocks, clippy::missing_safety_doc)]

use crate::fastexp::{EXP_CLAMP, LN2_HI, LN2_LO, LOG2E, MAGIC};
use std::sync::OnceLock;

/// The instruction set the learner's kernels use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    Baseline,
    Avx2,
    Avx512,
}

impl Isa {
    /// Every instruction set, the narrowest first.
    pub const ALL: [Isa; 3] = [Isa::Baseline, Isa::Avx2, Isa::Avx512];

    pub fn name(self) -> &'static str {
        match self {
            Isa::Baseline => "baseline",
            Isa::Avx2 => "AVX2",
            Isa::Avx512 => "AVX-512",
        }
    }

    /// Whether this processor can run the kernels of this instruction set (whether its token
    /// can be made).
    pub fn available(self) -> bool {
        Arch::new(self).is_some()
    }
}

/// The instruction set chosen for this process (once): the widest the processor has, or a
/// narrower one named by `CROSSANCHOR_SIMD` (`baseline` or `avx2`), for testing that every
/// instruction set gives the same bits.
pub(crate) fn isa() -> Isa {
    static ISA: OnceLock<Isa> = OnceLock::new();
    *ISA.get_or_init(|| {
        let cap = std::env::var("CROSSANCHOR_SIMD").unwrap_or_default();
        if cap == "baseline" {
            return Isa::Baseline;
        }
        if cap != "avx2" && Isa::Avx512.available() {
            return Isa::Avx512;
        }
        if Isa::Avx2.available() {
            return Isa::Avx2;
        }
        Isa::Baseline
    })
}

/// An instruction set's token: proof that this processor runs it, and its eight-lane vector
/// operations. The vectors ([`Simd::V`]) and masks ([`Simd::M`]) are plain data; every
/// operation on them is a method of the token, so none runs without the proof in hand. Loads
/// and stores are unaligned and touch exactly 8 values.
pub(crate) trait Simd: Copy + PartialEq + std::fmt::Debug + Send + Sync + 'static {
    /// Eight f64 lanes.
    type V: Copy;
    /// One bit (or lane) per lane.
    type M: Copy;
    /// The token, if this processor runs its instruction set.
    fn try_new() -> Option<Self>;
    /// `op.with_simd(self)`, in a function of its own (one for each `Op`, never inlined)
    /// compiled with the token's target features.
    fn vectorize<Op: WithSimd>(self, op: Op) -> Op::Output;
    /// # Safety
    /// `p` must be valid for reading 8 values.
    unsafe fn load(self, p: *const f64) -> Self::V;
    /// # Safety
    /// `p` must be valid for writing 8 values.
    unsafe fn store(self, p: *mut f64, v: Self::V);
    fn splat(self, x: f64) -> Self::V;
    fn add(self, a: Self::V, b: Self::V) -> Self::V;
    fn sub(self, a: Self::V, b: Self::V) -> Self::V;
    fn mul(self, a: Self::V, b: Self::V) -> Self::V;
    /// `if a < b { a } else { b }` per lane (x86's MINPD: `b` when either is NaN).
    fn min(self, a: Self::V, b: Self::V) -> Self::V;
    /// `if a > b { a } else { b }` per lane (x86's MAXPD: `b` when either is NaN).
    fn max(self, a: Self::V, b: Self::V) -> Self::V;
    fn abs(self, a: Self::V) -> Self::V;
    /// `a <= b` per lane, false for NaN.
    fn le(self, a: Self::V, b: Self::V) -> Self::M;
    /// The lanes below `n`.
    fn first(self, n: usize) -> Self::M;
    /// `m & !not`.
    fn and_not(self, m: Self::M, not: Self::M) -> Self::M;
    /// `a | b`.
    fn or(self, a: Self::M, b: Self::M) -> Self::M;
    /// `a & b`.
    fn and(self, a: Self::M, b: Self::M) -> Self::M;
    fn count(self, m: Self::M) -> u32;
    /// Whether any lane is set.
    fn any(self, m: Self::M) -> bool;
    /// The lanes whose bit is set in `bits` (bit k: lane k).
    fn mask(self, bits: u8) -> Self::M;
    /// `if m { a } else { b }` per lane.
    fn select(self, m: Self::M, a: Self::V, b: Self::V) -> Self::V;
    /// exp's scaling 2^k from `t = x * log2(e) + MAGIC`: k + 1023 in the exponent field, where
    /// k = bits(t) - bits(MAGIC) lies in [-1023, 1024] for the clamped x.
    fn exp_scale(self, t: Self::V) -> Self::V;
    fn to_array(self, v: Self::V) -> [f64; 8];
    /// Lane `k` (< 8).
    fn lane(self, v: Self::V, k: usize) -> f64;
    /// The lanes moved up by `r` (< 8), round: lane `(k + r) % 8` of the result is lane `k`.
    fn rotate(self, v: Self::V, r: usize) -> Self::V;
    /// The lanes' sum in a fixed order: ((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7)).
    fn tree(self, v: Self::V) -> f64;

    /// exp per lane, the same operations in the same order as [`crate::fastexp::exp`] (and so
    /// the same bits): clamp, Cody-Waite reduction, the degree-13 polynomial in Estrin's form,
    /// scaling. It is the first half of [`Simd::exp2`] (the compiler drops the second, the same
    /// computation).
    #[inline(always)]
    fn exp(self, x: Self::V) -> Self::V {
        self.exp2(x, x).0
    }

    /// [`Simd::exp`] of two vectors, statement by statement in lockstep, so that the two chains
    /// of dependent operations are interleaved in the instruction stream and overlap in the
    /// processor (one exp's chain is about 60 cycles; the processor can run two at once). The
    /// same bits as two calls of [`Simd::exp`].
    #[inline(always)]
    fn exp2(self, x: Self::V, y: Self::V) -> (Self::V, Self::V) {
        let s = self;
        // f64::clamp, NaN kept: min(hi, x) is x for NaN, and so is max(lo, .).
        let (lo, hi) = (s.splat(EXP_CLAMP.0), s.splat(EXP_CLAMP.1));
        let (x, y) = (s.max(lo, s.min(hi, x)), s.max(lo, s.min(hi, y)));
        let (log2e, magic) = (s.splat(LOG2E), s.splat(MAGIC));
        let (tx, ty) = (s.add(s.mul(x, log2e), magic), s.add(s.mul(y, log2e), magic));
        let (kx, ky) = (s.sub(tx, magic), s.sub(ty, magic));
        let (ln2_hi, ln2_lo) = (s.splat(LN2_HI), s.splat(LN2_LO));
        let rx = s.sub(s.sub(x, s.mul(kx, ln2_hi)), s.mul(kx, ln2_lo));
        let ry = s.sub(s.sub(y, s.mul(ky, ln2_hi)), s.mul(ky, ln2_lo));
        let (rx2, ry2) = (s.mul(rx, rx), s.mul(ry, ry));
        let (rx4, ry4) = (s.mul(rx2, rx2), s.mul(ry2, ry2));
        let (rx8, ry8) = (s.mul(rx4, rx4), s.mul(ry4, ry4));
        let one = s.splat(1.0);
        let q0 = (s.add(one, rx), s.add(one, ry));
        let (q1, q2, q3) =
            (pair(s, EXP_PAIRS[0], rx, ry), pair(s, EXP_PAIRS[1], rx, ry), pair(s, EXP_PAIRS[2], rx, ry));
        let (q4, q5, q6) =
            (pair(s, EXP_PAIRS[3], rx, ry), pair(s, EXP_PAIRS[4], rx, ry), pair(s, EXP_PAIRS[5], rx, ry));
        let s0 = (s.add(q0.0, s.mul(rx2, q1.0)), s.add(q0.1, s.mul(ry2, q1.1)));
        let s1 = (s.add(q2.0, s.mul(rx2, q3.0)), s.add(q2.1, s.mul(ry2, q3.1)));
        let s2 = (s.add(q4.0, s.mul(rx2, q5.0)), s.add(q4.1, s.mul(ry2, q5.1)));
        let t0 = (s.add(s0.0, s.mul(rx4, s1.0)), s.add(s0.1, s.mul(ry4, s1.1)));
        let t1 = (s.add(s2.0, s.mul(rx4, q6.0)), s.add(s2.1, s.mul(ry4, q6.1)));
        let p = (s.add(t0.0, s.mul(rx8, t1.0)), s.add(t0.1, s.mul(ry8, t1.1)));
        (s.mul(p.0, s.exp_scale(tx)), s.mul(p.1, s.exp_scale(ty)))
    }
}

/// Code generic over the instruction set, for [`Simd::vectorize`] (pulp's `WithSimd`). Its
/// `with_simd` should be `#[inline(always)]`: then it is compiled inside the entry point, with
/// the token's target features, and so are the token's operations it calls.
pub(crate) trait WithSimd {
    type Output;
    fn with_simd<S: Simd>(self, simd: S) -> Self::Output;
}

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

/// Estrin's first level c_k + r c_(k+1) for two vectors. A function, not a closure inside
/// [`Simd::exp2`]: a closure is not always inlined, and out of line it lacks the caller's target
/// features, so every intrinsic in it becomes a call (the AVX2 step took 10x as long; the same
/// holds for `array::map`).
#[inline(always)]
fn pair<S: Simd>(s: S, (a, b): (f64, f64), x: S::V, y: S::V) -> (S::V, S::V) {
    (s.add(s.splat(a), s.mul(x, s.splat(b))), s.add(s.splat(a), s.mul(y, s.splat(b))))
}

/// The token of the plain-array lanes: baseline code, and the reference for the others. Every
/// processor runs it, so [`Scalar::new`] needs no check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Scalar {
    _any: (),
}

impl Scalar {
    pub(crate) const fn new() -> Self {
        Scalar { _any: () }
    }
}

/// `[f(a[k], b[k]) for k]`.
#[inline(always)]
fn lanewise(a: [f64; 8], b: [f64; 8], f: impl Fn(f64, f64) -> f64) -> [f64; 8] {
    std::array::from_fn(|k| f(a[k], b[k]))
}

/// The mask operations of the tokens whose mask is a byte, one bit a lane (the plain array and
/// AVX-512's `__mmask8`).
macro_rules! u8_mask_ops {
    () => {
        #[inline(always)]
        fn first(self, n: usize) -> u8 {
            if n >= 8 { 0xff } else { (1u8 << n) - 1 }
        }
        #[inline(always)]
        fn and_not(self, m: u8, not: u8) -> u8 {
            m & !not
        }
        #[inline(always)]
        fn or(self, a: u8, b: u8) -> u8 {
            a | b
        }
        #[inline(always)]
        fn and(self, a: u8, b: u8) -> u8 {
            a & b
        }
        #[inline(always)]
        fn count(self, m: u8) -> u32 {
            m.count_ones()
        }
        #[inline(always)]
        fn any(self, m: u8) -> bool {
            m != 0
        }
        #[inline(always)]
        fn mask(self, bits: u8) -> u8 {
            bits
        }
    };
}

impl Simd for Scalar {
    type V = [f64; 8];
    type M = u8;
    fn try_new() -> Option<Self> {
        Some(Scalar::new())
    }
    #[inline(always)]
    fn vectorize<Op: WithSimd>(self, op: Op) -> Op::Output {
        #[inline(never)]
        fn entry<Op: WithSimd>(s: Scalar, op: Op) -> Op::Output {
            op.with_simd(s)
        }
        entry(self, op)
    }
    #[inline(always)]
    unsafe fn load(self, p: *const f64) -> [f64; 8] {
        // SAFETY: the caller guarantees 8 readable values.
        unsafe { std::ptr::read_unaligned(p as *const [f64; 8]) }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f64, v: [f64; 8]) {
        // SAFETY: the caller guarantees 8 writable values.
        unsafe { std::ptr::write_unaligned(p as *mut [f64; 8], v) }
    }
    #[inline(always)]
    fn splat(self, x: f64) -> [f64; 8] {
        [x; 8]
    }
    #[inline(always)]
    fn add(self, a: [f64; 8], b: [f64; 8]) -> [f64; 8] {
        lanewise(a, b, |x, y| x + y)
    }
    #[inline(always)]
    fn sub(self, a: [f64; 8], b: [f64; 8]) -> [f64; 8] {
        lanewise(a, b, |x, y| x - y)
    }
    #[inline(always)]
    fn mul(self, a: [f64; 8], b: [f64; 8]) -> [f64; 8] {
        lanewise(a, b, |x, y| x * y)
    }
    #[inline(always)]
    fn min(self, a: [f64; 8], b: [f64; 8]) -> [f64; 8] {
        lanewise(a, b, |x, y| if x < y { x } else { y })
    }
    #[inline(always)]
    fn max(self, a: [f64; 8], b: [f64; 8]) -> [f64; 8] {
        lanewise(a, b, |x, y| if x > y { x } else { y })
    }
    #[inline(always)]
    fn abs(self, a: [f64; 8]) -> [f64; 8] {
        a.map(f64::abs)
    }
    #[inline(always)]
    fn le(self, a: [f64; 8], b: [f64; 8]) -> u8 {
        (0..8).fold(0, |m, k| m | (((a[k] <= b[k]) as u8) << k))
    }
    u8_mask_ops!();
    #[inline(always)]
    fn select(self, m: u8, a: [f64; 8], b: [f64; 8]) -> [f64; 8] {
        std::array::from_fn(|k| if m >> k & 1 == 1 { a[k] } else { b[k] })
    }
    #[inline(always)]
    fn exp_scale(self, t: [f64; 8]) -> [f64; 8] {
        t.map(|x| f64::from_bits(crate::fastexp::scale_bits(x.to_bits())))
    }
    #[inline(always)]
    fn to_array(self, v: [f64; 8]) -> [f64; 8] {
        v
    }
    #[inline(always)]
    fn lane(self, v: [f64; 8], k: usize) -> f64 {
        v[k]
    }
    #[inline(always)]
    fn rotate(self, v: [f64; 8], r: usize) -> [f64; 8] {
        std::array::from_fn(|k| v[(k + 8 - r) % 8])
    }
    #[inline(always)]
    fn tree(self, a: [f64; 8]) -> f64 {
        ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{Avx2, Avx512};

/// The token of an instruction set chosen at run time (the learner keeps one): the kernels of
/// [`Arch::vectorize`] run on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Arch {
    Scalar(Scalar),
    #[cfg(target_arch = "x86_64")]
    Avx2(Avx2),
    #[cfg(target_arch = "x86_64")]
    Avx512(Avx512),
}

impl Arch {
    /// The token of `isa`, if this processor runs it.
    pub(crate) fn new(isa: Isa) -> Option<Arch> {
        match isa {
            Isa::Baseline => Some(Arch::Scalar(Scalar::new())),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => Avx2::try_new().map(Arch::Avx2),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => Avx512::try_new().map(Arch::Avx512),
            #[cfg(not(target_arch = "x86_64"))]
            _ => None,
        }
    }

    /// The token of [`isa`] (the plain lanes should it name one this processor lacks, which it
    /// never does).
    pub(crate) fn detect() -> Arch {
        Arch::new(isa()).unwrap_or(Arch::Scalar(Scalar::new()))
    }

    pub(crate) fn isa(self) -> Isa {
        match self {
            Arch::Scalar(_) => Isa::Baseline,
            #[cfg(target_arch = "x86_64")]
            Arch::Avx2(_) => Isa::Avx2,
            #[cfg(target_arch = "x86_64")]
            Arch::Avx512(_) => Isa::Avx512,
        }
    }

    /// [`Simd::vectorize`] on this token.
    #[inline(always)]
    pub(crate) fn vectorize<Op: WithSimd>(self, op: Op) -> Op::Output {
        match self {
            Arch::Scalar(s) => s.vectorize(op),
            #[cfg(target_arch = "x86_64")]
            Arch::Avx2(s) => s.vectorize(op),
            #[cfg(target_arch = "x86_64")]
            Arch::Avx512(s) => s.vectorize(op),
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    //! The AVX-512 and AVX2 tokens. Each `unsafe` block below runs intrinsics of the token's
    //! instruction set, and holding the token (`self`, or the `s` of an entry point) proves the
    //! processor runs them; a block that needs more says so.
    use super::{Simd, WithSimd};
    use crate::fastexp::SCALE_OFFSET;
    use std::arch::x86_64::*;

    /// Proof that this processor runs AVX-512F and POPCNT: made only by [`Avx512::try_new`].
    /// Its vector is one AVX-512 register, its mask a `__mmask8`.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub(crate) struct Avx512 {
        _checked: (),
    }

    /// Methods that apply one AVX-512 intrinsic to the lanes of `a` and `b`.
    macro_rules! avx512_lanewise {
        ($($name:ident => $f:ident),+) => {$(
            #[inline(always)]
            fn $name(self, a: __m512d, b: __m512d) -> __m512d {
                // SAFETY: `self`, an Avx512 token, proves AVX-512F.
                unsafe { $f(a, b) }
            }
        )+};
    }

    impl Simd for Avx512 {
        type V = __m512d;
        type M = __mmask8;
        fn try_new() -> Option<Self> {
            (is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("popcnt"))
                .then_some(Avx512 { _checked: () })
        }
        #[inline(always)]
        fn vectorize<Op: WithSimd>(self, op: Op) -> Op::Output {
            #[target_feature(enable = "avx512f,popcnt")]
            #[inline(never)]
            fn entry<Op: WithSimd>(s: Avx512, op: Op) -> Op::Output {
                op.with_simd(s)
            }
            // SAFETY: `self`, an Avx512 token, proves AVX-512F and POPCNT, the features `entry`
            // is compiled with.
            unsafe { entry(self, op) }
        }
        #[inline(always)]
        unsafe fn load(self, p: *const f64) -> __m512d {
            // SAFETY: the caller guarantees 8 readable values; `self`, an Avx512 token, proves
            // AVX-512F.
            unsafe { _mm512_loadu_pd(p) }
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64, v: __m512d) {
            // SAFETY: the caller guarantees 8 writable values; `self`, an Avx512 token, proves
            // AVX-512F.
            unsafe { _mm512_storeu_pd(p, v) }
        }
        #[inline(always)]
        fn splat(self, x: f64) -> __m512d {
            // SAFETY: `self`, an Avx512 token, proves AVX-512F.
            unsafe { _mm512_set1_pd(x) }
        }
        avx512_lanewise!(add => _mm512_add_pd, sub => _mm512_sub_pd, mul => _mm512_mul_pd,
            min => _mm512_min_pd, max => _mm512_max_pd);
        #[inline(always)]
        fn abs(self, a: __m512d) -> __m512d {
            // SAFETY: `self`, an Avx512 token, proves AVX-512F.
            unsafe { _mm512_abs_pd(a) }
        }
        #[inline(always)]
        fn le(self, a: __m512d, b: __m512d) -> __mmask8 {
            // SAFETY: `self`, an Avx512 token, proves AVX-512F.
            unsafe { _mm512_cmp_pd_mask::<_CMP_LE_OQ>(a, b) }
        }
        u8_mask_ops!();
        #[inline(always)]
        fn select(self, m: __mmask8, a: __m512d, b: __m512d) -> __m512d {
            // SAFETY: `self`, an Avx512 token, proves AVX-512F.
            unsafe { _mm512_mask_blend_pd(m, b, a) }
        }
        #[inline(always)]
        fn exp_scale(self, t: __m512d) -> __m512d {
            // SAFETY: `self`, an Avx512 token, proves AVX-512F.
            unsafe {
                let k = _mm512_sub_epi64(_mm512_castpd_si512(t), _mm512_set1_epi64(SCALE_OFFSET as i64));
                _mm512_castsi512_pd(_mm512_slli_epi64::<52>(k))
            }
        }
        #[inline(always)]
        fn to_array(self, v: __m512d) -> [f64; 8] {
            let mut a = [0.0; 8];
            // SAFETY: `a` holds 8 writable values.
            unsafe { self.store(a.as_mut_ptr(), v) };
            a
        }
        #[inline(always)]
        fn lane(self, v: __m512d, k: usize) -> f64 {
            // SAFETY: `self`, an Avx512 token, proves AVX-512F.
            unsafe { _mm512_cvtsd_f64(_mm512_permutexvar_pd(_mm512_set1_epi64(k as i64), v)) }
        }
        #[inline(always)]
        fn rotate(self, v: __m512d, r: usize) -> __m512d {
            // vpermpd reads the low 3 bits of each index: lane k takes lane (k + 8 - r) % 8.
            // SAFETY: `self`, an Avx512 token, proves AVX-512F.
            unsafe {
                let i = _mm512_add_epi64(_mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0), _mm512_set1_epi64((8 - r) as i64));
                _mm512_permutexvar_pd(i, v)
            }
        }
        #[inline(always)]
        fn tree(self, v: __m512d) -> f64 {
            // SAFETY: `self`, an Avx512 token, proves AVX-512F, and so AVX (every AVX-512F
            // processor runs AVX, and Rust's `avx512f` enables it) for `_mm256_cvtsd_f64`.
            unsafe {
                // Lanes 0, 2, 4, 6: a0 + a1, ...; then lanes 0 and 4: (a0 + a1) + (a2 + a3), ...
                let s1 = _mm512_add_pd(v, _mm512_permute_pd::<0x55>(v));
                let s2 = _mm512_add_pd(s1, _mm512_permutex_pd::<0b10>(s1));
                _mm512_cvtsd_f64(s2) + _mm256_cvtsd_f64(_mm512_extractf64x4_pd::<1>(s2))
            }
        }
    }

    /// Proof that this processor runs AVX2 and POPCNT: made only by [`Avx2::try_new`]. Its vector
    /// is two AVX2 registers, lanes 0-3 and 4-7; its mask the same, all-ones lanes where set.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub(crate) struct Avx2 {
        _checked: (),
    }

    /// Two AVX2 registers: lanes 0-3 and 4-7.
    type Halves = (__m256d, __m256d);

    /// Methods that apply one AVX2 intrinsic to both halves of two vectors or masks. A macro, not
    /// a closure: a closure would not inherit the caller's target features, and its intrinsic
    /// would not be inlined.
    macro_rules! avx2_halves {
        ($($name:ident($a:ident, $b:ident) => $f:ident($x:ident, $y:ident)),+) => {$(
            #[inline(always)]
            fn $name(self, $a: Halves, $b: Halves) -> Halves {
                // SAFETY: `self`, an Avx2 token, proves AVX2.
                unsafe { ($f($x.0, $y.0), $f($x.1, $y.1)) }
            }
        )+};
    }

    impl Simd for Avx2 {
        type V = Halves;
        type M = Halves;
        fn try_new() -> Option<Self> {
            (is_x86_feature_detected!("avx2") && is_x86_feature_detected!("popcnt")).then_some(Avx2 { _checked: () })
        }
        #[inline(always)]
        fn vectorize<Op: WithSimd>(self, op: Op) -> Op::Output {
            #[target_feature(enable = "avx2,popcnt")]
            #[inline(never)]
            fn entry<Op: WithSimd>(s: Avx2, op: Op) -> Op::Output {
                op.with_simd(s)
            }
            // SAFETY: `self`, an Avx2 token, proves AVX2 and POPCNT, the features `entry` is
            // compiled with.
            unsafe { entry(self, op) }
        }
        #[inline(always)]
        unsafe fn load(self, p: *const f64) -> Halves {
            // SAFETY: the caller guarantees 8 readable values; `self`, an Avx2 token, proves AVX2.
            unsafe { (_mm256_loadu_pd(p), _mm256_loadu_pd(p.add(4))) }
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64, v: Halves) {
            // SAFETY: the caller guarantees 8 writable values; `self`, an Avx2 token, proves AVX2.
            unsafe {
                _mm256_storeu_pd(p, v.0);
                _mm256_storeu_pd(p.add(4), v.1);
            }
        }
        #[inline(always)]
        fn splat(self, x: f64) -> Halves {
            // SAFETY: `self`, an Avx2 token, proves AVX2.
            let v = unsafe { _mm256_set1_pd(x) };
            (v, v)
        }
        avx2_halves!(add(a, b) => _mm256_add_pd(a, b), sub(a, b) => _mm256_sub_pd(a, b),
            mul(a, b) => _mm256_mul_pd(a, b), min(a, b) => _mm256_min_pd(a, b),
            max(a, b) => _mm256_max_pd(a, b));
        #[inline(always)]
        fn abs(self, a: Halves) -> Halves {
            // SAFETY: `self`, an Avx2 token, proves AVX2.
            let m = unsafe { _mm256_castsi256_pd(_mm256_set1_epi64x(i64::MAX)) };
            // SAFETY: as above.
            unsafe { (_mm256_and_pd(a.0, m), _mm256_and_pd(a.1, m)) }
        }
        #[inline(always)]
        fn le(self, a: Halves, b: Halves) -> Halves {
            // SAFETY: `self`, an Avx2 token, proves AVX2.
            unsafe { (_mm256_cmp_pd::<_CMP_LE_OQ>(a.0, b.0), _mm256_cmp_pd::<_CMP_LE_OQ>(a.1, b.1)) }
        }
        #[inline(always)]
        fn first(self, n: usize) -> Halves {
            // SAFETY: `self`, an Avx2 token, proves AVX2.
            unsafe {
                let n = _mm256_set1_pd(n as f64);
                let lo = _mm256_set_pd(3.0, 2.0, 1.0, 0.0);
                let hi = _mm256_set_pd(7.0, 6.0, 5.0, 4.0);
                (_mm256_cmp_pd::<_CMP_LT_OQ>(lo, n), _mm256_cmp_pd::<_CMP_LT_OQ>(hi, n))
            }
        }
        // `m & !not` is ANDNPD(not, m).
        avx2_halves!(and_not(m, not) => _mm256_andnot_pd(not, m), or(a, b) => _mm256_or_pd(a, b),
            and(a, b) => _mm256_and_pd(a, b));
        #[inline(always)]
        fn count(self, m: Halves) -> u32 {
            // SAFETY: `self`, an Avx2 token, proves AVX2.
            unsafe { (_mm256_movemask_pd(m.0) as u32).count_ones() + (_mm256_movemask_pd(m.1) as u32).count_ones() }
        }
        #[inline(always)]
        fn any(self, m: Halves) -> bool {
            // SAFETY: `self`, an Avx2 token, proves AVX2.
            unsafe { _mm256_movemask_pd(_mm256_or_pd(m.0, m.1)) != 0 }
        }
        #[inline(always)]
        fn mask(self, bits: u8) -> Halves {
            // SAFETY: `self`, an Avx2 token, proves AVX2.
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
        fn select(self, m: Halves, a: Halves, b: Halves) -> Halves {
            // SAFETY: `self`, an Avx2 token, proves AVX2.
            unsafe { (_mm256_blendv_pd(b.0, a.0, m.0), _mm256_blendv_pd(b.1, a.1, m.1)) }
        }
        #[inline(always)]
        fn exp_scale(self, t: Halves) -> Halves {
            macro_rules! half {
                ($t:expr) => {
                    // SAFETY: `self`, an Avx2 token, proves AVX2.
                    unsafe {
                        let k = _mm256_sub_epi64(_mm256_castpd_si256($t), _mm256_set1_epi64x(SCALE_OFFSET as i64));
                        _mm256_castsi256_pd(_mm256_slli_epi64::<52>(k))
                    }
                };
            }
            (half!(t.0), half!(t.1))
        }
        #[inline(always)]
        fn to_array(self, v: Halves) -> [f64; 8] {
            let mut a = [0.0; 8];
            // SAFETY: `a` holds 8 writable values.
            unsafe { self.store(a.as_mut_ptr(), v) };
            a
        }
        #[inline(always)]
        fn lane(self, v: Halves, k: usize) -> f64 {
            self.to_array(v)[k]
        }
        #[inline(always)]
        fn rotate(self, v: Halves, r: usize) -> Halves {
            let a = self.to_array(v);
            let v: [f64; 8] = std::array::from_fn(|k| a[(k + 8 - r) % 8]);
            // SAFETY: `v` holds 8 readable values.
            unsafe { self.load(v.as_ptr()) }
        }
        #[inline(always)]
        fn tree(self, v: Halves) -> f64 {
            // Per half, lanes 0 and 2: a0 + a1 and a2 + a3 (a macro: see `avx2_halves`).
            macro_rules! half {
                ($h:expr) => {{
                    let s = _mm256_add_pd($h, _mm256_permute_pd::<0b0101>($h));
                    _mm256_cvtsd_f64(s) + _mm_cvtsd_f64(_mm256_extractf128_pd::<1>(s))
                }};
            }
            // SAFETY: `self`, an Avx2 token, proves AVX2.
            unsafe { half!(v.0) + half!(v.1) }
        }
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

    /// The tokens of every instruction set this processor runs.
    fn archs() -> Vec<Arch> {
        Isa::ALL.into_iter().filter_map(Arch::new).collect()
    }

    /// exp and exp2 of each block of 8 of the values (the second of exp2's inputs the blocks
    /// in reverse order), as bits.
    struct Exps<'a>(&'a [f64]);

    impl WithSimd for Exps<'_> {
        type Output = (Vec<u64>, Vec<u64>);
        #[inline(always)]
        fn with_simd<S: Simd>(self, s: S) -> (Vec<u64>, Vec<u64>) {
            let (mut one, mut two) = (Vec::new(), Vec::new());
            for (c, d) in self.0.chunks_exact(8).zip(self.0.chunks_exact(8).rev()) {
                // SAFETY: chunks of 8.
                let (x, y) = unsafe { (s.load(c.as_ptr()), s.load(d.as_ptr())) };
                one.extend(s.to_array(s.exp(x)).map(f64::to_bits));
                let (a, b) = s.exp2(x, y);
                two.extend(s.to_array(a).into_iter().chain(s.to_array(b)).map(f64::to_bits));
            }
            (one, two)
        }
    }

    /// On every instruction set, exp per lane is the scalar exp bit for bit, and exp2 is two
    /// exps.
    #[test]
    fn every_instruction_set_computes_the_scalar_exp() {
        let v = inputs();
        let want: Vec<u64> = v.iter().map(|&x| crate::fastexp::exp(x).to_bits()).collect();
        let rev: Vec<u64> = v.chunks_exact(8).rev().flatten().map(|&x| crate::fastexp::exp(x).to_bits()).collect();
        let pairs: Vec<u64> = want.chunks(8).zip(rev.chunks(8)).flat_map(|(a, b)| a.iter().chain(b)).copied().collect();
        for arch in archs() {
            let (one, two) = arch.vectorize(Exps(&v));
            assert!(one == want, "{}: exp differs from the scalar exp", arch.isa().name());
            assert!(two == pairs, "{}: exp2 differs from two exps", arch.isa().name());
        }
        let nan = [f64::NAN; 8];
        assert!(archs().into_iter().all(|a| a.vectorize(Exps(&nan)).0.iter().all(|&b| f64::from_bits(b).is_nan())));
    }

    /// Each lane, each rotation and the fixed sum tree of a block, as bits.
    struct Lanes<'a>(&'a [f64]);

    impl WithSimd for Lanes<'_> {
        type Output = Vec<u64>;
        #[inline(always)]
        fn with_simd<S: Simd>(self, s: S) -> Vec<u64> {
            // SAFETY: a block of 8.
            let v = unsafe { s.load(self.0.as_ptr()) };
            let mut out: Vec<f64> = (0..8).map(|k| s.lane(v, k)).collect();
            for r in 0..8 {
                out.extend(s.to_array(s.rotate(v, r)));
            }
            out.push(s.tree(v));
            out.into_iter().map(f64::to_bits).collect()
        }
    }

    /// The lane moves and the fixed sum tree give the plain lanes' values on every instruction set.
    #[test]
    fn lane_rotate_and_tree_equal_the_plain_lanes() {
        // Values whose sums round differently in other orders.
        let a: Vec<f64> =
            (0..8).map(|k| (1.0 + k as f64 * 0.37).powi(7 * k - 20) * if k % 3 == 0 { -1.0 } else { 1.0 }).collect();
        let want = Scalar::new().vectorize(Lanes(&a));
        assert_eq!(f64::from_bits(want[8 + 8 * 3 + 3]), a[0], "rotate(3) puts lane 0 at lane 3");
        assert_eq!(want[72], (((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))).to_bits());
        for arch in archs() {
            assert_eq!(want, arch.vectorize(Lanes(&a)), "{}", arch.isa().name());
        }
    }

    /// The masks' operations agree with the plain lanes' bytes on every instruction set.
    struct Masks;

    impl WithSimd for Masks {
        type Output = Vec<u32>;
        #[inline(always)]
        fn with_simd<S: Simd>(self, s: S) -> Vec<u32> {
            let mut out = Vec::new();
            for bits in 0..=255u8 {
                let m = s.mask(bits);
                let n = s.mask(bits.rotate_left(3) ^ 0x5a);
                for k in 0..=8 {
                    let f = s.first(k);
                    out.extend([s.count(f), s.count(s.and_not(m, f)), s.count(s.or(m, f)), s.count(s.and(m, n))]);
                }
                out.push(s.any(m) as u32);
                // SAFETY: 8 values.
                let (x, y) =
                    unsafe { (s.load([1.0, -2.0, 3.0, f64::NAN, 0.0, -0.0, 7.0, -8.0].as_ptr()), s.splat(0.5)) };
                out.push(s.count(s.le(s.select(m, x, y), s.abs(y))));
            }
            out
        }
    }

    #[test]
    fn masks_equal_the_plain_lanes() {
        let want = Scalar::new().vectorize(Masks);
        assert_eq!(want[0..4], [0, 0, 0, 0], "no lanes");
        for arch in archs() {
            assert_eq!(want, arch.vectorize(Masks), "{}", arch.isa().name());
        }
    }

    /// The learner's default kernels are the process's choice of instruction set, and every
    /// instruction set's token exists exactly where its kernels may run.
    #[test]
    fn tokens_follow_the_run_time_check() {
        assert_eq!(Arch::detect().isa(), isa());
        assert_eq!(Arch::new(Isa::Baseline), Some(Arch::Scalar(Scalar::new())));
        #[cfg(target_arch = "x86_64")]
        {
            let has = |f: &[bool]| f.iter().all(|&x| x);
            use std::arch::is_x86_feature_detected as d;
            assert_eq!(Arch::new(Isa::Avx2).is_some(), has(&[d!("avx2"), d!("popcnt")]));
            assert_eq!(Arch::new(Isa::Avx512).is_some(), has(&[d!("avx512f"), d!("popcnt")]));
        }
        for isa in Isa::ALL {
            assert_eq!(isa.available(), Arch::new(isa).map(Arch::isa) == Some(isa));
        }
    }
}
