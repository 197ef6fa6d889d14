//! Products in bfloat16 with f32 sums: the opt-in [`super::Precision::Bf16`],
//! on Intel AMX tiles ([`amx`]) or on AVX512-BF16 dot products ([`dot`]).
//!
//! Why: one AMX instruction multiplies a 16×32 by a 32×16 bf16 tile into a
//! 16×16 f32 tile; a loop of them ran at 2.35 TFLOP/s on one core of a
//! Sapphire Rapids Xeon, against 213 GFLOP/s for 512-bit f32 FMAs on the same
//! core. CPUs with AVX512-BF16 but no AMX (AMD Zen 4 and later, Intel Cooper
//! Lake) have `vdpbf16ps`, which does twice the multiply-adds of an f32 FMA
//! per instruction. The price is the operands' rounding to bf16 (8
//! significant bits, as in mixed-precision training on GPUs); the sums stay
//! f32. Results then differ from the f32 kernels in the third significant
//! digit, and between the two engines (their sums run in other orders), so
//! the mode is opt-in.
//!
//! Each product packs its operands first: `A` into bf16 rows `[mp, kp]`, `B`
//! into the pair-interleaved rows both instructions read, `[kp/2, np, 2]`
//! (`B[2q][j]` and `B[2q+1][j]` side by side), zeros in all padding (`mp`,
//! `kp` multiples of 32, `np` of 16). For AMX a transposed `A` (weight
//! gradients) is transposed on the way, 16×16 blocks of bf16 pairs in
//! registers; the dot engine packs it in `B`'s layout instead. The
//! engines then compute `C` in blocks of 32 × 32 (or 32 × 16 at the right
//! edge) into a scratch block, which one shared epilogue adds to the start
//! and passes through the activation.

use std::arch::x86_64::*;
use std::cell::Cell;
use std::sync::OnceLock;

use super::{Op, Start, Then};

mod amx;
mod dot;

/// Which instructions run the bf16 products.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Engine {
    /// AMX tiles (`tdpbf16ps`).
    Amx,
    /// 512-bit dot products of bf16 pairs (`vdpbf16ps`).
    Dot,
}

/// The engine this CPU runs (AMX where it has it), or `None`.
pub(super) fn engine() -> Option<Engine> {
    static ENGINE: OnceLock<Option<Engine>> = OnceLock::new();
    let best = *ENGINE.get_or_init(|| {
        if amx::available() {
            Some(Engine::Amx)
        } else if avx512_bf16() {
            Some(Engine::Dot)
        } else {
            None
        }
    });
    #[cfg(test)]
    if FORCE_DOT.get() && best.is_some() {
        return Some(Engine::Dot);
    }
    best
}

/// Whether this CPU has what the packing and the dot engine run on:
/// AVX-512 F and BW, and AVX512-BF16 (`vcvtne2ps2bf16`, `vdpbf16ps`).
fn avx512_bf16() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| {
        is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512bw")
            && is_x86_feature_detected!("avx512bf16")
    })
}

#[cfg(test)]
thread_local! {
    /// Tests set this to run the dot-product engine on an AMX machine (which
    /// has AVX512-BF16 too).
    pub(super) static FORCE_DOT: Cell<bool> = const { Cell::new(false) };
}

/// Rows of `C` per block (two tiles).
const BM: usize = 32;
/// bf16 reduction steps per tile row (64 bytes).
const TK: usize = 32;
/// f32 columns per tile.
const TN: usize = 16;

/// 64 bytes on a cache line of their own.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Line([u16; 32]);

/// A buffer of cache lines. Why aligned: a tile row is 64 bytes, and one
/// that straddles two lines costs two loads.
#[derive(Default)]
struct Lines(Vec<Line>);

impl Lines {
    /// At least `n` bf16 (or `n / 2` f32) of room; returns its start.
    fn room(&mut self, n: usize) -> *mut u16 {
        self.0.resize(n.div_ceil(32), Line([0; 32]));
        self.0.as_mut_ptr() as *mut u16
    }
}

/// Per-thread buffers of the packed operands and of one block of `C`.
#[derive(Default)]
struct Scratch {
    a: Lines,
    b: Lines,
    c: Lines,
}

thread_local! {
    static SCRATCH: Cell<Scratch> = Cell::default();
}

/// `C = start + A·B`, then `then`, with `A` and `B` rounded to bf16.
///
/// # Safety
/// As [`Op::run`], and [`engine`] returned `Some`.
pub(super) unsafe fn run(op: &Op, c: *mut f32, start: Start, then: Then) {
    let Some(engine) = engine() else {
        unreachable!("bf16 products without an engine (set_precision checks)")
    };
    // Taken out of the thread-local and put back, so that the kernel is not
    // called inside a closure (which would not inherit its target features).
    let mut s = SCRATCH.take();
    product(op, c, start, then, &mut s, engine);
    SCRATCH.set(s);
}

#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
unsafe fn product(op: &Op, c: *mut f32, start: Start, then: Then, s: &mut Scratch, e: Engine) {
    let (m, n, k) = (op.m, op.n, op.k);
    let (mp, kp, np) = (
        m.next_multiple_of(BM),
        k.next_multiple_of(TK),
        n.next_multiple_of(TN),
    );
    let pa = s.a.room(mp * kp);
    let pb = s.b.room(kp * np);
    // One block of `C` and, for the dot engine's transposed products, its transpose.
    let pc = s.c.room(2 * 2 * BM * 2 * TN) as *mut f32;
    // The dot engine takes a transposed `A` (`Xᵀ` of a weight gradient) as
    // `X`'s pairs, in `B`'s layout, with no transposing pack: it sums
    // `Cᵀ`'s columns in registers and transposes each block at the end.
    let by_pairs = e == Engine::Dot && op.a_step != 1;
    if by_pairs {
        pack_pairs_of(op.a, op.a_step, k, m, kp, mp, pa);
    } else if op.a_step == 1 {
        pack_rows(op, mp, kp, pa);
    } else {
        pack_transposed(op, mp, kp, pa);
    }
    pack_pairs(op, kp, np, pb);
    if e == Engine::Amx {
        amx::configure();
    }
    for i0 in (0..mp).step_by(BM) {
        let mut j0 = 0;
        while j0 < np {
            let b = pb.add(2 * j0);
            let w = if j0 + 2 * TN <= np { 2 * TN } else { TN };
            if by_pairs {
                dot::block_t(pa.add(2 * i0), mp, b, np, kp, w, pc);
            } else {
                let a = pa.add(i0 * kp);
                match (e, w == 2 * TN) {
                    (Engine::Amx, true) => amx::block2(a, kp, b, np, pc),
                    (Engine::Amx, false) => amx::block1(a, kp, b, np, pc),
                    (Engine::Dot, _) => dot::block(a, kp, b, np, w, pc),
                }
            }
            epilogue(c, m, n, i0, j0, w.min(n - j0), pc, start, then);
            j0 += w;
        }
    }
    if e == Engine::Amx {
        amx::release();
    }
}

/// Writes the block `blk: [32, 32]` of `C` at rows `i0..`, columns
/// `j0..j0+w` into `c: [m, n]`: added to its start, then `then`, 16 lanes
/// at a time (a per-row call of the slice activations cost half the time).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn epilogue(
    c: *mut f32,
    m: usize,
    n: usize,
    i0: usize,
    j0: usize,
    w: usize,
    blk: *const f32,
    start: Start,
    then: Then,
) {
    use crate::nn::activation::simd;
    use crate::nn::Activation::{Identity, Relu, Tanh};
    for r in 0..BM.min(m - i0) {
        let at = (i0 + r) * n + j0;
        for v in (0..w).step_by(16) {
            let (mk, at) = (lanes(w - v), at + v);
            let x = _mm512_loadu_ps(blk.add(r * 2 * TN + v));
            let x = match start {
                Start::Zero => x,
                Start::Acc => _mm512_add_ps(x, _mm512_maskz_loadu_ps(mk, c.add(at))),
                Start::Bias(b) => {
                    _mm512_add_ps(x, _mm512_maskz_loadu_ps(mk, b.as_ptr().add(j0 + v)))
                }
            };
            let x = match then {
                Then::Store | Then::Act(Identity) | Then::ActGrad(Identity, _) => x,
                Then::Act(Tanh) => simd::tanh16_newton(x),
                Then::Act(Relu) => simd::relu16(x),
                Then::ActGrad(Tanh, y) => {
                    simd::tanh_grad16(_mm512_maskz_loadu_ps(mk, y.as_ptr().add(at)), x)
                }
                Then::ActGrad(Relu, y) => {
                    simd::relu_grad16(_mm512_maskz_loadu_ps(mk, y.as_ptr().add(at)), x)
                }
            };
            _mm512_mask_storeu_ps(c.add(at), mk, x);
        }
    }
}

/// `valid` low lanes set.
#[inline(always)]
fn lanes(valid: usize) -> __mmask16 {
    ((1u32 << valid.min(16)) - 1) as __mmask16
}

/// Up to 16 f32 at `p` (`valid` of them; the rest 0; nothing read if 0).
#[inline(always)]
unsafe fn load16(p: *const f32, valid: usize) -> __m512 {
    if valid >= 16 {
        _mm512_loadu_ps(p)
    } else {
        _mm512_maskz_loadu_ps(lanes(valid), p)
    }
}

/// 16 pairs `(x[i], y[i])` as bf16, one pair per 32-bit lane.
#[inline(always)]
unsafe fn zip_bf16(x: __m512, y: __m512) -> __m512i {
    // [bf16(x) ×16 | bf16(y) ×16], then lane 2i ← x[i], 2i+1 ← y[i].
    let both: __m512i = std::mem::transmute(_mm512_cvtne2ps_pbh(y, x));
    let idx = _mm512_set_epi16(
        31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8, 23, 7, 22, 6, 21, 5, 20, 4,
        19, 3, 18, 2, 17, 1, 16, 0,
    );
    _mm512_permutexvar_epi16(idx, both)
}

/// Rows `p` and `p + 1` of `x` (rows `stride` apart, `k` of them) zipped
/// into bf16 pairs, their first `cols` (≤ 16) columns; rows past `k` are 0.
#[inline(always)]
unsafe fn zip_rows(x: *const f32, stride: usize, p: usize, k: usize, cols: usize) -> __m512i {
    // (No closure here: one would not inherit the caller's target features.)
    let a = load16(x.wrapping_add(p * stride), if p < k { cols } else { 0 });
    let b = load16(
        x.wrapping_add((p + 1) * stride),
        if p + 1 < k { cols } else { 0 },
    );
    zip_bf16(a, b)
}

/// Packs `A` stored by rows (`A[i][p]` at `a + i·a_row + p`) into `out: [mp, kp]`.
#[inline(always)]
unsafe fn pack_rows(op: &Op, mp: usize, kp: usize, out: *mut u16) {
    let (m, k) = (op.m, op.k);
    for i in 0..mp {
        let row = op.a.wrapping_add(i * op.a_row);
        let dst = out.add(i * kp);
        for p in (0..kp).step_by(TK) {
            let valid = if i < m { k.saturating_sub(p) } else { 0 };
            let lo = load16(row.wrapping_add(p), valid);
            let hi = load16(row.wrapping_add(p + 16), valid.saturating_sub(16));
            let v: __m512i = std::mem::transmute(_mm512_cvtne2ps_pbh(hi, lo));
            _mm512_storeu_si512(dst.add(p) as *mut _, v);
        }
    }
}

/// Packs `A` stored by columns (`A[i][p]` at `a + p·a_step + i`, the weight
/// gradient's `Xᵀ`) into `out: [mp, kp]`: rows `p, p+1` zipped into bf16
/// pairs, then 16×16 blocks of pairs transposed in registers.
#[inline(always)]
unsafe fn pack_transposed(op: &Op, mp: usize, kp: usize, out: *mut u16) {
    let (m, k) = (op.m, op.k);
    let mut v = [_mm512_setzero_si512(); 16];
    for i0 in (0..mp).step_by(16) {
        let cols = m.saturating_sub(i0);
        for p0 in (0..kp).step_by(TK) {
            for (q, v) in v.iter_mut().enumerate() {
                *v = zip_rows(op.a.wrapping_add(i0), op.a_step, p0 + 2 * q, k, cols);
            }
            transpose16(&mut v);
            for (r, v) in v.iter().enumerate() {
                _mm512_storeu_si512(out.add((i0 + r) * kp + p0) as *mut _, *v);
            }
        }
    }
}

/// Packs `B` (`B[p][j]` at `b + p·ldb + j`) into pair rows `out: [kp/2, np, 2]`.
#[inline(always)]
unsafe fn pack_pairs(op: &Op, kp: usize, np: usize, out: *mut u16) {
    pack_pairs_of(op.b, op.ldb, op.k, op.n, kp, np, out);
}

/// Packs `X: [k, n]` (`X[p][j]` at `x + p·ld + j`) into pair rows
/// `out: [kp/2, np, 2]`: pair `(X[2q][j], X[2q+1][j])` at `out + 2(q·np + j)`,
/// zeros past `k` and `n`.
#[inline(always)]
unsafe fn pack_pairs_of(
    x: *const f32,
    ld: usize,
    k: usize,
    n: usize,
    kp: usize,
    np: usize,
    out: *mut u16,
) {
    for q in 0..kp / 2 {
        let (p, dst) = (2 * q, out.add(q * 2 * np));
        for j in (0..np).step_by(TN) {
            let v = zip_rows(x.wrapping_add(j), ld, p, k, n.saturating_sub(j));
            _mm512_storeu_si512(dst.add(2 * j) as *mut _, v);
        }
    }
}

/// Transposes 16×16 32-bit elements in place: four rounds, each swapping the
/// off-diagonal `h×h` blocks of every `2h×2h` block (h = 8, 4, 2, 1).
#[inline(always)]
unsafe fn transpose16(v: &mut [__m512i; 16]) {
    for h in [8usize, 4, 2, 1] {
        let (mut lo, mut hi) = ([0i32; 16], [0i32; 16]);
        for c in 0..16 {
            (lo[c], hi[c]) = if c & h == 0 {
                (c as i32, (c + h) as i32)
            } else {
                ((16 + c - h) as i32, (16 + c) as i32)
            };
        }
        let (lo, hi) = (
            _mm512_loadu_si512(lo.as_ptr() as *const _),
            _mm512_loadu_si512(hi.as_ptr() as *const _),
        );
        for r in 0..16 {
            if r & h == 0 {
                let (a, b) = (v[r], v[r + h]);
                v[r] = _mm512_permutex2var_epi32(a, lo, b);
                v[r + h] = _mm512_permutex2var_epi32(a, hi, b);
            }
        }
    }
}
