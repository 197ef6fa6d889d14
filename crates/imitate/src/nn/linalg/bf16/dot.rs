//! The dot-product engine of the bf16 products, for CPUs with AVX512-BF16
//! but no AMX (AMD Zen 4 and later, Intel Cooper Lake): `vdpbf16ps` adds to
//! each of 16 f32 lanes the dot product of one bf16 pair of `A` (the same
//! pair broadcast to every lane) with the lane's pair of `B`.
//!
//! The register tile is 8 rows × 32 columns (16 accumulators of the 32
//! registers) or, at a 16-column right edge, 16 rows × 16 columns: per
//! reduction pair, one or two 64-byte loads of packed `B` and one broadcast
//! of `A` per row. A weight gradient's `Xᵀ·B` runs the same tile on `Cᵀ`
//! ([`block_t`]): `X` packed in `B`'s pair layout, which needs no
//! transposing pack (the costly part of that product on AMX). Each tile
//! shape is a function of its own: with several inlined copies of a tile
//! loop LLVM has kept accumulators in memory (the f32 kernels' lesson,
//! docs/benchmarks.md).

use std::arch::x86_64::*;

use super::TN;

/// `C` rows `0..32`, columns `0..w` (32 or 16) of the block into
/// `c: [32, 32]` (at 16, `c`'s columns 16..32 untouched).
///
/// `a` points at the block's first row of packed `A` (`kp` bf16 per row),
/// `b` at its first column of packed `B` (`np` pairs per row).
///
/// # Safety
/// [`super::avx512_bf16`] returned true; the packed operands cover the block.
#[inline(always)]
pub(super) unsafe fn block(
    a: *const u16,
    kp: usize,
    b: *const u16,
    np: usize,
    w: usize,
    c: *mut f32,
) {
    // Row `r0` of the block's `A` as the tile's broadcast pairs.
    let rows = |r0: usize| Pairs {
        at: a.add(r0 * kp),
        row: kp,
        step: 2,
    };
    if w == 2 * TN {
        for r0 in (0..32).step_by(8) {
            tile::<8, 2>(rows(r0), b, 2 * np, kp / 2, c.add(r0 * 2 * TN));
        }
    } else {
        for r0 in (0..32).step_by(16) {
            tile::<16, 1>(rows(r0), b, 2 * np, kp / 2, c.add(r0 * 2 * TN));
        }
    }
}

/// `C = Xᵀ·B` rows `0..32`, columns `0..w` (32 or 16) of the block into
/// `c: [32, 32]`, with `X` packed like `B` (`x` at the block's first
/// column of `X`'s pairs, `mp` pairs per row): the tile sums `Cᵀ`, 8 of its
/// rows (columns `j` of `C`, `B`'s pairs broadcast) × 32 columns (`X`'s
/// pairs loaded), into `c`'s second half, then transposes it into `c`.
///
/// # Safety
/// As [`block`]; `c` has room for two blocks.
#[inline(always)]
pub(super) unsafe fn block_t(
    x: *const u16,
    mp: usize,
    b: *const u16,
    np: usize,
    kp: usize,
    w: usize,
    c: *mut f32,
) {
    let ct = c.add(2 * TN * 2 * TN);
    for g in 0..w / 8 {
        let cols = Pairs {
            at: b.add(2 * 8 * g),
            row: 2,
            step: 2 * np,
        };
        tile::<8, 2>(cols, x, 2 * mp, kp / 2, ct.add(8 * g * 2 * TN));
    }
    // c[16I + r][16J + s] = ct[16J + s][16I + r], 16 × 16 at a time.
    for bi in 0..2 {
        for bj in 0..w / TN {
            let mut v = [_mm512_setzero_si512(); 16];
            for (s, v) in v.iter_mut().enumerate() {
                *v = _mm512_loadu_si512(ct.add((TN * bj + s) * 2 * TN + TN * bi) as *const _);
            }
            super::transpose16(&mut v);
            for (r, v) in v.iter().enumerate() {
                _mm512_storeu_si512(c.add((TN * bi + r) * 2 * TN + TN * bj) as *mut _, *v);
            }
        }
    }
}

/// Where a tile's broadcast bf16 pairs are: pair `q` of its row `r` at
/// `at + r·row + q·step` (in bf16).
#[derive(Clone, Copy)]
struct Pairs {
    at: *const u16,
    row: usize,
    step: usize,
}

/// `R` rows × `V`·16 columns of a product, summed over `steps` reduction
/// pairs in registers, stored into `c` (rows `2·TN` floats apart): per step
/// `q`, row `r`'s pair from `rows` broadcast against `V` vectors of 16 pairs
/// at `b + q·b_step`.
#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
#[inline(never)]
unsafe fn tile<const R: usize, const V: usize>(
    rows: Pairs,
    b: *const u16,
    b_step: usize,
    steps: usize,
    c: *mut f32,
) {
    let mut acc = [[_mm512_setzero_ps(); V]; R];
    for q in 0..steps {
        let bq = b.add(q * b_step);
        let mut bv = [pairs(_mm512_setzero_si512()); V];
        for (v, bv) in bv.iter_mut().enumerate() {
            *bv = pairs(_mm512_loadu_si512(bq.add(32 * v) as *const _));
        }
        let aq = rows.at.add(q * rows.step);
        for (r, acc) in acc.iter_mut().enumerate() {
            // Row r's pair as one 32-bit lane, in all 16 lanes.
            let x = pairs(_mm512_set1_epi32(
                (aq.add(r * rows.row) as *const i32).read(),
            ));
            for (acc, bv) in acc.iter_mut().zip(&bv) {
                *acc = _mm512_dpbf16_ps(*acc, x, *bv);
            }
        }
    }
    for (r, acc) in acc.iter().enumerate() {
        for (v, acc) in acc.iter().enumerate() {
            _mm512_storeu_ps(c.add(r * 2 * TN + 16 * v), *acc);
        }
    }
}

/// 32 bf16 (16 pairs) taken as the dot product's operand type.
#[inline(always)]
fn pairs(v: __m512i) -> __m512bh {
    // SAFETY: both are 512 bits of plain data.
    unsafe { std::mem::transmute::<__m512i, __m512bh>(v) }
}
