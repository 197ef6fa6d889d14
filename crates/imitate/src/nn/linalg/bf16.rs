//! Products in bfloat16 on Intel AMX tiles with f32 sums: the opt-in
//! [`super::Precision::Bf16`].
//!
//! Why: one AMX instruction multiplies a 16×32 by a 32×16 bf16 tile into a
//! 16×16 f32 tile; a loop of them ran at 2.35 TFLOP/s on one core of a
//! Sapphire Rapids Xeon, against 213 GFLOP/s for 512-bit f32 FMAs on the same
//! core. The price is the operands' rounding to bf16 (8 significant bits, as
//! in mixed-precision training on GPUs); the sums stay f32. Results then
//! differ from the f32 kernels in the third significant digit, and from a
//! machine without AMX, so the mode is opt-in.
//!
//! Each product packs its operands first: `A` into bf16 rows `[mp, kp]`, `B`
//! into the pair-interleaved rows the instruction reads, `[kp/2, np, 2]`
//! (`B[2q][j]` and `B[2q+1][j]` side by side), zeros in all padding (`mp`,
//! `kp` multiples of 32, `np` of 16). A transposed `A` (weight gradients) is
//! transposed on the way, 16×16 blocks of bf16 pairs in registers.

use std::arch::asm;
use std::arch::x86_64::*;
use std::cell::Cell;
use std::sync::OnceLock;

use super::{Op, Start, Then};

/// Rows of `C` per block (two tiles).
const BM: usize = 32;
/// bf16 reduction steps per tile row (64 bytes).
const TK: usize = 32;
/// f32 columns per tile.
const TN: usize = 16;

/// Whether this CPU and OS run the AMX kernels: AMX-TILE, AMX-BF16 and
/// AVX512-BF16 (for the packing), and Linux granted the tile state.
pub fn available() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| {
        let simd = is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512bw")
            && is_x86_feature_detected!("avx512bf16");
        // cpuid leaf 7, EDX: bit 22 AMX-BF16, bit 24 AMX-TILE.
        let leaf7 = __cpuid_count(7, 0);
        let amx = (leaf7.edx >> 22) & 1 == 1 && (leaf7.edx >> 24) & 1 == 1;
        simd && amx && request_tile_state()
    })
}

/// Asks Linux for the tile data state (`arch_prctl(ARCH_REQ_XCOMP_PERM,
/// XFEATURE_XTILEDATA)`), granted to the whole process; without it the first
/// tile instruction faults.
#[cfg(target_os = "linux")]
fn request_tile_state() -> bool {
    const SYS_ARCH_PRCTL: i64 = 158;
    const ARCH_REQ_XCOMP_PERM: i64 = 0x1023;
    const XFEATURE_XTILEDATA: i64 = 18;
    let ret: i64;
    // SAFETY: a plain system call; it reads no memory of ours.
    unsafe {
        asm!(
            "syscall",
            inlateout("rax") SYS_ARCH_PRCTL => ret,
            in("rdi") ARCH_REQ_XCOMP_PERM,
            in("rsi") XFEATURE_XTILEDATA,
            lateout("rcx") _,
            lateout("r11") _,
            options(nostack),
        );
    }
    ret == 0
}

#[cfg(not(target_os = "linux"))]
fn request_tile_state() -> bool {
    false
}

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
/// As [`Op::run`], and [`available`] returned true.
pub(super) unsafe fn run(op: &Op, c: *mut f32, start: Start, then: Then) {
    // Taken out of the thread-local and put back, so that the kernel is not
    // called inside a closure (which would not inherit its target features).
    let mut s = SCRATCH.take();
    product(op, c, start, then, &mut s);
    SCRATCH.set(s);
}

/// The tile configuration: palette 1, all eight tiles 16 rows × 64 bytes.
#[repr(C, align(64))]
struct TileConfig([u8; 64]);

impl TileConfig {
    fn full() -> Self {
        let mut c = [0u8; 64];
        c[0] = 1;
        for t in 0..8 {
            c[16 + 2 * t] = 64;
            c[48 + t] = 16;
        }
        TileConfig(c)
    }
}

#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
unsafe fn product(op: &Op, c: *mut f32, start: Start, then: Then, s: &mut Scratch) {
    let (m, n, k) = (op.m, op.n, op.k);
    let (mp, kp, np) = (
        m.next_multiple_of(BM),
        k.next_multiple_of(TK),
        n.next_multiple_of(TN),
    );
    let pa = s.a.room(mp * kp);
    let pb = s.b.room(kp * np);
    let pc = s.c.room(2 * BM * 2 * TN) as *mut f32;
    if op.a_step == 1 {
        pack_rows(op, mp, kp, pa);
    } else {
        pack_transposed(op, mp, kp, pa);
    }
    pack_pairs(op, kp, np, pb);
    let cfg = TileConfig::full();
    asm!("ldtilecfg [{}]", in(reg) cfg.0.as_ptr(), options(nostack, readonly));
    let steps = kp / TK;
    for i0 in (0..mp).step_by(BM) {
        let a = pa.add(i0 * kp);
        let mut j0 = 0;
        while j0 < np {
            let b = pb.add(2 * j0);
            let w = if j0 + 2 * TN <= np {
                block2(a, kp, b, np, steps, pc);
                2 * TN
            } else {
                block1(a, kp, b, np, steps, pc);
                TN
            };
            epilogue(c, m, n, i0, j0, w.min(n - j0), pc, start, then);
            j0 += w;
        }
    }
    asm!("tilerelease", options(nostack, nomem));
}

/// The reduction loop over `steps` tile steps: the accumulators zeroed, per
/// step the two `A` tiles (rows `0..16`, `16..32`) loaded into tmm4/tmm5 and
/// the step's own loads and products, then the accumulators stored into
/// `c: [32, 32]` (128 bytes a row).
macro_rules! tile_loop {
    ($a:expr, $kp:expr, $b:expr, $np:expr, $steps:expr, $c:expr,
     zero: [$($zero:literal),*], step: [$($step:literal),*], store: [$($store:literal),*]) => {
        asm!(
            $($zero,)*
            "2:",
            "tileloadd tmm4, [{a0} + {sa}*1]",
            "tileloadd tmm5, [{a1} + {sa}*1]",
            $($step,)*
            "add {a0}, 64",
            "add {a1}, 64",
            "add {b}, {bstep}",
            "dec {n}",
            "jnz 2b",
            $($store,)*
            a0 = inout(reg) $a => _,
            a1 = inout(reg) $a.add(16 * $kp) => _,
            b = inout(reg) $b => _,
            n = inout(reg) $steps => _,
            sa = in(reg) 2 * $kp,
            sb = in(reg) 4 * $np,
            bstep = in(reg) 16 * 4 * $np,
            c = in(reg) $c,
            sc = in(reg) 4 * 2 * TN,
            options(nostack),
        )
    };
}

/// `C` rows `i0..i0+32`, columns `j0..j0+32` into `c: [32, 32]`.
///
/// `a` points at row `i0` of packed `A` (`kp` bf16 per row), `b` at column
/// `j0` of packed `B` (`np` pairs per row).
#[inline(always)]
unsafe fn block2(a: *const u16, kp: usize, b: *const u16, np: usize, steps: usize, c: *mut f32) {
    tile_loop!(a, kp, b, np, steps, c,
        zero: ["tilezero tmm0", "tilezero tmm1", "tilezero tmm2", "tilezero tmm3"],
        step: [
            "tileloadd tmm6, [{b} + {sb}*1]",
            "tileloadd tmm7, [{b} + {sb}*1 + 64]",
            "tdpbf16ps tmm0, tmm4, tmm6",
            "tdpbf16ps tmm1, tmm4, tmm7",
            "tdpbf16ps tmm2, tmm5, tmm6",
            "tdpbf16ps tmm3, tmm5, tmm7"
        ],
        store: [
            "tilestored [{c} + {sc}*1], tmm0",
            "tilestored [{c} + {sc}*1 + 64], tmm1",
            "tilestored [{c} + {sc}*1 + 2048], tmm2",
            "tilestored [{c} + {sc}*1 + 2112], tmm3"
        ]
    );
}

/// As [`block2`] for one column tile (`c`'s columns 16..32 untouched).
#[inline(always)]
unsafe fn block1(a: *const u16, kp: usize, b: *const u16, np: usize, steps: usize, c: *mut f32) {
    tile_loop!(a, kp, b, np, steps, c,
        zero: ["tilezero tmm0", "tilezero tmm2"],
        step: [
            "tileloadd tmm6, [{b} + {sb}*1]",
            "tdpbf16ps tmm0, tmm4, tmm6",
            "tdpbf16ps tmm2, tmm5, tmm6"
        ],
        store: ["tilestored [{c} + {sc}*1], tmm0", "tilestored [{c} + {sc}*1 + 2048], tmm2"]
    );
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
    let (k, n) = (op.k, op.n);
    for q in 0..kp / 2 {
        let (p, dst) = (2 * q, out.add(q * 2 * np));
        for j in (0..np).step_by(TN) {
            let v = zip_rows(op.b.wrapping_add(j), op.ldb, p, k, n.saturating_sub(j));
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
