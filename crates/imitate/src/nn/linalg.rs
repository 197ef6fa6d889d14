//! Row-major f32 matrix products for an MLP's forward and backward pass.
//!
//! Three layouts cover them without the caller materialising a transpose:
//! `A·B` (forward, with the bias as the starting value), `Aᵀ·B` (weight
//! gradients, accumulated) and `A·Bᵀ` (input gradients).
//!
//! Why our own kernels: the shapes of RL networks are thin (a 12-wide first
//! layer, 64-100-wide hidden layers, 1-6-wide heads, 1-5,000 rows), and at
//! those shapes a general GEMM spends as much time packing and copying tiles
//! as multiplying (the profile in docs/benchmarks.md). Here the weight matrix
//! of an MLP layer fits in L1/L2, so the kernels read both operands in place:
//! a register tile of up to 6 rows × 16 columns, the reduction in the
//! innermost loop, one FMA per element and step. On CPUs without AVX2 + FMA
//! (detected at run time) the `gemm` crate does the work.
//!
//! Every output element is summed in index order of the reduction, starting
//! from its initial value (0, the bias, or the old value), so a result does
//! not depend on tiling, on how many rows a call gets, or on whether a
//! product is computed in one call or in column blocks.

use std::cell::{Cell, RefCell};

use serde::{Deserialize, Serialize};

use super::activation::Activation;

#[cfg(target_arch = "x86_64")]
mod bf16;

/// The number format of the products' operands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Precision {
    /// f32 throughout: the same bits on every CPU with AVX2 + FMA.
    #[default]
    F32,
    /// Operands rounded to bfloat16, sums in f32, on Intel AMX tiles (Xeon
    /// Sapphire Rapids and later) or AVX512-BF16 dot products (AMD Zen 4 and
    /// later, Intel Cooper Lake), for products whose three sides are all at
    /// least 32 (thinner ones stay f32). About 1.5× faster per iteration on
    /// the 2D job on AMX; results differ from `f32` in the third significant
    /// digit, and between the two kinds of CPU.
    Bf16,
}

impl Precision {
    /// An error naming the `matmul` key unless this machine runs products
    /// at this precision.
    pub fn check(self) -> crate::Result<()> {
        self.check_key("matmul")
    }

    /// [`Precision::check`] for a setting stored under another key.
    pub fn check_key(self, key: &str) -> crate::Result<()> {
        if self.available() {
            return Ok(());
        }
        Err(crate::Error::config(
            key,
            "\"bf16\" needs AMX-BF16 tiles (Intel Xeon Sapphire Rapids or later, on Linux) \
             or AVX512-BF16 (AMD Zen 4 or later, Intel Cooper Lake), which this machine \
             lacks; use \"f32\"",
        ))
    }

    /// Whether this machine runs products at this precision.
    pub fn available(self) -> bool {
        match self {
            Precision::F32 => true,
            #[cfg(target_arch = "x86_64")]
            Precision::Bf16 => bf16::engine().is_some(),
            #[cfg(not(target_arch = "x86_64"))]
            Precision::Bf16 => false,
        }
    }
}

thread_local! {
    /// The precision of this thread's products (the pool's workers take
    /// their caller's, see [`crate::par`]).
    static PRECISION: Cell<Precision> = const { Cell::new(Precision::F32) };
}

/// The precision of the calling thread's products.
pub fn precision() -> Precision {
    PRECISION.get()
}

/// Sets the precision of the calling thread's products (and of the parallel
/// sections it starts) and returns the previous one; refuses one this
/// machine does not run.
pub fn set_precision(p: Precision) -> crate::Result<Precision> {
    p.check()?;
    Ok(PRECISION.replace(p))
}

/// Sets the calling thread's precision until the guard is dropped.
pub fn scoped_precision(p: Precision) -> crate::Result<PrecisionGuard> {
    set_precision(p).map(PrecisionGuard)
}

/// Restores the precision it replaced when dropped ([`scoped_precision`]).
pub struct PrecisionGuard(Precision);

impl Drop for PrecisionGuard {
    fn drop(&mut self) {
        PRECISION.set(self.0);
    }
}

/// For the pool's workers: take the caller's precision (checked there).
pub(crate) fn inherit_precision(p: Precision) {
    PRECISION.set(p);
}

/// What the product is added to.
#[derive(Clone, Copy, Debug)]
pub enum Start<'a> {
    /// `dst = A·B`.
    Zero,
    /// `dst += A·B`.
    Acc,
    /// `dst = bias + A·B` with `bias: [n]` broadcast over rows.
    Bias(&'a [f32]),
}

impl Start<'_> {
    /// `Acc` if `acc`, else `Zero`.
    pub fn adding(acc: bool) -> Self {
        if acc {
            Start::Acc
        } else {
            Start::Zero
        }
    }
}

/// What happens to each result element before it is stored: fusing a
/// layer's activation (or its derivative) into the product saves a pass over
/// a `[batch, width]` buffer that no longer fits in L1.
#[derive(Clone, Copy, Debug)]
pub enum Then<'a> {
    /// Stored as computed.
    Store,
    /// The activation applied: a layer's forward.
    Act(Activation),
    /// Multiplied by the activation's derivative, given its output
    /// `y: [m, n]`: the gradient w.r.t. a hidden layer's pre-activation.
    ActGrad(Activation, &'a [f32]),
}

/// `dst[m,n] (+)= a[m,k] · b[k,n]`.
pub fn matmul(dst: &mut [f32], a: &[f32], b: &[f32], m: usize, k: usize, n: usize, acc: bool) {
    matmul_then(dst, a, b, m, k, n, Start::adding(acc), Then::Store);
}

/// `dst[m,n] = start + a[m,k] · b[k,n]`.
pub fn matmul_start(
    dst: &mut [f32],
    a: &[f32],
    b: &[f32],
    m: usize,
    k: usize,
    n: usize,
    start: Start,
) {
    matmul_then(dst, a, b, m, k, n, start, Then::Store);
}

/// `dst[m,n] = then(start + a[m,k] · b[k,n])`.
#[allow(clippy::too_many_arguments)]
pub fn matmul_then(
    dst: &mut [f32],
    a: &[f32],
    b: &[f32],
    m: usize,
    k: usize,
    n: usize,
    start: Start,
    then: Then,
) {
    assert!(a.len() >= m * k && b.len() >= k * n && dst.len() >= m * n);
    if let Start::Bias(bias) = start {
        assert!(bias.len() >= n, "bias: expected [{n}], got {}", bias.len());
    }
    if let Then::ActGrad(_, y) = then {
        assert!(y.len() >= m * n, "activation output: expected [{m}, {n}]");
    }
    let op = Op {
        m,
        n,
        k,
        a: a.as_ptr(),
        a_row: k,
        a_step: 1,
        b: b.as_ptr(),
        ldb: n,
    };
    // SAFETY: the asserts above cover every element `op` reads and writes.
    unsafe { op.run(dst.as_mut_ptr(), start, then) }
}

/// `dst[m,n] (+)= aᵀ · b` with `a` stored as `[k,m]` and `b` as `[k,n]`.
pub fn matmul_tn(dst: &mut [f32], a: &[f32], b: &[f32], k: usize, m: usize, n: usize, acc: bool) {
    assert!(a.len() >= k * m && b.len() >= k * n && dst.len() >= m * n);
    let op = Op {
        m,
        n,
        k,
        a: a.as_ptr(),
        a_row: 1,
        a_step: m,
        b: b.as_ptr(),
        ldb: n,
    };
    // SAFETY: as in `matmul_then`.
    unsafe { op.run(dst.as_mut_ptr(), Start::adding(acc), Then::Store) }
}

/// `dst[m,n] (+)= a · bᵀ` with `a` stored as `[m,k]` and `b` as `[n,k]`.
///
/// `b` is transposed into a per-thread scratch first (it is a weight matrix,
/// small next to `a`), so the product runs in the `A·B` kernel.
pub fn matmul_nt(dst: &mut [f32], a: &[f32], b: &[f32], m: usize, k: usize, n: usize, acc: bool) {
    assert!(a.len() >= m * k && b.len() >= n * k && dst.len() >= m * n);
    thread_local! {
        static BT: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
    }
    BT.with(|bt| {
        let mut bt = bt.borrow_mut();
        transpose(&b[..n * k], n, k, &mut bt);
        matmul(dst, a, &bt, m, k, n, acc);
    });
}

/// `sums[j] += Σ_r x[r·ld + j]` for the `rows` rows of a matrix `ld` wide,
/// `j < sums.len()` (a layer's bias gradient, or a head's from its columns of
/// a fused product), each sum added to in row order, so in the same order (and
/// to the same bits) as a row-by-row loop; the sums stay in registers over
/// the rows instead of a load and a store per row.
pub fn add_col_sums(sums: &mut [f32], x: &[f32], rows: usize, ld: usize) {
    let cols = sums.len();
    if cols == 0 || rows == 0 {
        return;
    }
    assert!(
        cols <= ld && x.len() >= (rows - 1) * ld + cols,
        "add_col_sums: {rows} rows of {cols} columns {ld} apart need more than {} elements",
        x.len()
    );
    #[cfg(target_arch = "x86_64")]
    match path() {
        // SAFETY: the assert covers both regions; the path was detected.
        Path::Avx512 => {
            return unsafe { x86::col_sums_avx512(sums.as_mut_ptr(), x.as_ptr(), rows, ld, cols) }
        }
        Path::Avx2 => {
            return unsafe { x86::col_sums_avx2(sums.as_mut_ptr(), x.as_ptr(), rows, ld, cols) }
        }
        Path::Fallback => {}
    }
    for r in 0..rows {
        let row = &x[r * ld..r * ld + cols];
        sums.iter_mut().zip(row).for_each(|(s, v)| *s += v);
    }
}

/// `dst: [cols, rows]` = the transpose of `src: [rows, cols]` (resized to fit).
pub fn transpose(src: &[f32], rows: usize, cols: usize, dst: &mut Vec<f32>) {
    assert_eq!(
        src.len(),
        rows * cols,
        "transpose: expected [{rows}, {cols}]"
    );
    dst.resize(rows * cols, 0.0);
    #[cfg(target_arch = "x86_64")]
    if path() == Path::Avx512 {
        // SAFETY: the assert and the resize give both extents; the path was detected.
        unsafe { x86::transpose_avx512(src.as_ptr(), rows, cols, dst.as_mut_ptr()) };
        return;
    }
    // In 16×16 blocks: a row-by-row transpose of a 256-wide weight writes
    // each element to another cache line, and spent 5% of a SAC step there.
    const B: usize = 16;
    for r0 in (0..rows).step_by(B) {
        for c0 in (0..cols).step_by(B) {
            for r in r0..(r0 + B).min(rows) {
                let row = &src[r * cols..(r + 1) * cols];
                for c in c0..(c0 + B).min(cols) {
                    dst[c * rows + r] = row[c];
                }
            }
        }
    }
}

/// Which kernels run a product.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Path {
    /// The `gemm` crate (CPUs without AVX2 + FMA).
    Fallback,
    /// 8-lane registers.
    Avx2,
    /// 16-lane registers.
    Avx512,
}

thread_local! {
    /// Tests set this to run a narrower path than the CPU allows.
    static FORCE: std::cell::Cell<Option<Path>> = const { std::cell::Cell::new(None) };
}

/// The path products run on: the widest this CPU has, or a narrower one a
/// test forced (a forced path never widens what the CPU has).
fn path() -> Path {
    match (FORCE.get(), best_path()) {
        (Some(Path::Fallback), _) | (_, Path::Fallback) => Path::Fallback,
        (Some(Path::Avx2), _) => Path::Avx2,
        (_, best) => best,
    }
}

/// The widest path this CPU runs.
fn best_path() -> Path {
    use std::sync::OnceLock;
    static BEST: OnceLock<Path> = OnceLock::new();
    *BEST.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // IMITATE_NO_AVX512=1 keeps the 8-lane kernels (for comparisons).
            let off = std::env::var_os("IMITATE_NO_AVX512").is_some();
            return match std::is_x86_feature_detected!("avx512f") && !off {
                true => Path::Avx512,
                false => Path::Avx2,
            };
        }
        Path::Fallback
    })
}

/// One product `C[m,n] = start + Σ_p A[i,p]·B[p,j]`, `A[i,p]` at
/// `a + i·a_row + p·a_step` (a plain or a transposed matrix), `B[p, j]` at
/// `b + p·ldb + j`, `C` row-major with `n` columns.
struct Op {
    m: usize,
    n: usize,
    k: usize,
    a: *const f32,
    a_row: usize,
    a_step: usize,
    b: *const f32,
    ldb: usize,
}

impl Op {
    /// # Safety
    /// `a`, `b` and `c` must cover the regions the strides describe.
    unsafe fn run(&self, c: *mut f32, start: Start, then: Then) {
        let path = path();
        if self.m == 0 || self.n == 0 {
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if PRECISION.get() == Precision::Bf16 && self.m.min(self.n).min(self.k) >= 32 {
            // Set only where `bf16::engine()` is some (see `set_precision`).
            return bf16::run(self, c, start, then);
        }
        #[cfg(target_arch = "x86_64")]
        match path {
            Path::Avx512 => return x86::run_avx512(self, c, start, then),
            Path::Avx2 => return x86::run_avx2(self, c, start, then),
            Path::Fallback => {}
        }
        let _ = path;
        self.fallback(c, start);
        let out = std::slice::from_raw_parts_mut(c, self.m * self.n);
        match then {
            Then::Store => {}
            Then::Act(act) => act.forward(out),
            Then::ActGrad(act, y) => act.backward(y, out),
        }
    }

    /// The `gemm` crate, for CPUs without AVX2 + FMA.
    unsafe fn fallback(&self, c: *mut f32, start: Start) {
        let (m, n) = (self.m, self.n);
        let acc = match start {
            Start::Zero => false,
            Start::Acc => true,
            Start::Bias(bias) => {
                for i in 0..m {
                    std::ptr::copy_nonoverlapping(bias.as_ptr(), c.add(i * n), n);
                }
                true
            }
        };
        if self.k == 0 {
            if !acc {
                std::slice::from_raw_parts_mut(c, m * n).fill(0.0);
            }
            return;
        }
        gemm::gemm(
            m,
            n,
            self.k,
            c,
            1,
            n as isize,
            acc,
            self.a,
            self.a_step as isize,
            self.a_row as isize,
            self.b,
            1,
            self.ldb as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    }
}

/// The register kernels, written once over [`x86::Lanes`] and compiled for
/// AVX2 (8 lanes) and AVX-512 (16 lanes). Lane for lane both run the same
/// operations in the same order (FMA by FMA along the reduction, the same
/// activation formulas), so a result has the same bits on either.
#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Activation, Op, Start, Then};
    use crate::nn::activation::simd;
    use std::arch::x86_64::*;

    /// Rows of a register tile.
    const MR: usize = 6;
    /// Rows of `C` per block: its `A` rows stay in L1/L2 while every column
    /// strip of `B` passes over them.
    const MC: usize = 96;
    /// Reduction steps per block when `A` is read transposed (weight
    /// gradients, where the reduction runs over thousands of rows): keeps the
    /// block of both operands in L2.
    const KC: usize = 64;

    /// One vector register of `W` f32 lanes and what the kernels do with it.
    pub(super) trait Lanes {
        type V: Copy;
        /// Which lanes of a partial vector are in the matrix.
        type M: Copy;
        const W: usize;
        /// Vectors of a full column strip: 2 on AVX2 (a 6×2 tile of 12
        /// accumulators in 16 registers), 4 on AVX-512 (4×4: 16 of 32
        /// registers; a 6×4 tile spilled and ran at half the speed).
        const MAIN: usize;
        /// The most vectors of the last strip, which takes what is left of
        /// the columns in one strip (its last vector masked).
        const WIDE: usize;
        unsafe fn mask(valid: usize) -> Self::M;
        unsafe fn zero() -> Self::V;
        unsafe fn load<const FULL: bool>(p: *const f32, m: Self::M) -> Self::V;
        unsafe fn store<const FULL: bool>(p: *mut f32, m: Self::M, v: Self::V);
        unsafe fn bcast(p: *const f32) -> Self::V;
        unsafe fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
        unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
        unsafe fn tanh(x: Self::V) -> Self::V;
        unsafe fn tanh_grad(y: Self::V, g: Self::V) -> Self::V;
        unsafe fn relu(x: Self::V) -> Self::V;
        unsafe fn relu_grad(y: Self::V, g: Self::V) -> Self::V;
    }

    pub(super) struct Avx2;

    impl Lanes for Avx2 {
        type V = __m256;
        type M = __m256i;
        const W: usize = 8;
        const MAIN: usize = 2;
        const WIDE: usize = 2;
        #[inline(always)]
        unsafe fn mask(valid: usize) -> __m256i {
            let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
            _mm256_cmpgt_epi32(_mm256_set1_epi32(valid.min(8) as i32), lanes)
        }
        #[inline(always)]
        unsafe fn zero() -> __m256 {
            _mm256_setzero_ps()
        }
        #[inline(always)]
        unsafe fn load<const FULL: bool>(p: *const f32, m: __m256i) -> __m256 {
            if FULL {
                _mm256_loadu_ps(p)
            } else {
                _mm256_maskload_ps(p, m)
            }
        }
        #[inline(always)]
        unsafe fn store<const FULL: bool>(p: *mut f32, m: __m256i, v: __m256) {
            if FULL {
                _mm256_storeu_ps(p, v)
            } else {
                _mm256_maskstore_ps(p, m, v)
            }
        }
        #[inline(always)]
        unsafe fn bcast(p: *const f32) -> __m256 {
            _mm256_broadcast_ss(&*p)
        }
        #[inline(always)]
        unsafe fn fma(a: __m256, b: __m256, c: __m256) -> __m256 {
            _mm256_fmadd_ps(a, b, c)
        }
        #[inline(always)]
        unsafe fn add(a: __m256, b: __m256) -> __m256 {
            _mm256_add_ps(a, b)
        }
        #[inline(always)]
        unsafe fn tanh(x: __m256) -> __m256 {
            simd::tanh8(x)
        }
        #[inline(always)]
        unsafe fn tanh_grad(y: __m256, g: __m256) -> __m256 {
            simd::tanh_grad8(y, g)
        }
        #[inline(always)]
        unsafe fn relu(x: __m256) -> __m256 {
            simd::relu8(x)
        }
        #[inline(always)]
        unsafe fn relu_grad(y: __m256, g: __m256) -> __m256 {
            simd::relu_grad8(y, g)
        }
    }

    pub(super) struct Avx512;

    impl Lanes for Avx512 {
        type V = __m512;
        type M = __mmask16;
        const W: usize = 16;
        const MAIN: usize = 4;
        const WIDE: usize = 3;
        #[inline(always)]
        unsafe fn mask(valid: usize) -> __mmask16 {
            ((1u32 << valid.min(16)) - 1) as __mmask16
        }
        #[inline(always)]
        unsafe fn zero() -> __m512 {
            _mm512_setzero_ps()
        }
        #[inline(always)]
        unsafe fn load<const FULL: bool>(p: *const f32, m: __mmask16) -> __m512 {
            if FULL {
                _mm512_loadu_ps(p)
            } else {
                _mm512_maskz_loadu_ps(m, p)
            }
        }
        #[inline(always)]
        unsafe fn store<const FULL: bool>(p: *mut f32, m: __mmask16, v: __m512) {
            if FULL {
                _mm512_storeu_ps(p, v)
            } else {
                _mm512_mask_storeu_ps(p, m, v)
            }
        }
        #[inline(always)]
        unsafe fn bcast(p: *const f32) -> __m512 {
            _mm512_set1_ps(*p)
        }
        #[inline(always)]
        unsafe fn fma(a: __m512, b: __m512, c: __m512) -> __m512 {
            _mm512_fmadd_ps(a, b, c)
        }
        #[inline(always)]
        unsafe fn add(a: __m512, b: __m512) -> __m512 {
            _mm512_add_ps(a, b)
        }
        #[inline(always)]
        unsafe fn tanh(x: __m512) -> __m512 {
            simd::tanh16(x)
        }
        #[inline(always)]
        unsafe fn tanh_grad(y: __m512, g: __m512) -> __m512 {
            simd::tanh_grad16(y, g)
        }
        #[inline(always)]
        unsafe fn relu(x: __m512) -> __m512 {
            simd::relu16(x)
        }
        #[inline(always)]
        unsafe fn relu_grad(y: __m512, g: __m512) -> __m512 {
            simd::relu_grad16(y, g)
        }
    }

    /// Where a tile's accumulators start.
    #[derive(Clone, Copy)]
    enum TileStart {
        Zero,
        /// The tile's current values in `C`.
        Load,
        /// The bias, at the tile's first column.
        Bias(*const f32),
    }

    /// What a tile does before its store; `y` (laid out like `C`) for the
    /// derivatives.
    #[derive(Clone, Copy)]
    enum Epi {
        Store,
        Tanh,
        Relu,
        TanhGrad,
        ReluGrad,
    }

    impl Epi {
        fn of(then: Then) -> (Epi, *const f32) {
            let none = std::ptr::null();
            match then {
                Then::Store | Then::Act(Activation::Identity) => (Epi::Store, none),
                Then::ActGrad(Activation::Identity, _) => (Epi::Store, none),
                Then::Act(Activation::Tanh) => (Epi::Tanh, none),
                Then::Act(Activation::Relu) => (Epi::Relu, none),
                Then::ActGrad(Activation::Tanh, y) => (Epi::TanhGrad, y.as_ptr()),
                Then::ActGrad(Activation::Relu, y) => (Epi::ReluGrad, y.as_ptr()),
            }
        }
    }

    /// Where a tile writes: `C` and, for the derivatives, the matching
    /// element of `y` (null otherwise, and then never read).
    #[derive(Clone, Copy)]
    struct Out {
        c: *mut f32,
        y: *const f32,
        epi: Epi,
    }

    impl Out {
        #[inline(always)]
        fn add(self, off: usize) -> Out {
            Out {
                c: self.c.wrapping_add(off),
                y: self.y.wrapping_add(off),
                epi: self.epi,
            }
        }
    }

    /// `C[R, NV·W (masked to cols)] = then(start + Σ_{p<k} A[r, p] · B[p, ·])`.
    ///
    /// # Safety
    /// Pointers at the tile's origin; the strides and `cols` describe memory
    /// the caller owns.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn tile<L: Lanes, const R: usize, const NV: usize, const FULL: bool>(
        k: usize,
        a: *const f32,
        a_row: usize,
        a_step: usize,
        b: *const f32,
        ldb: usize,
        out: Out,
        ldc: usize,
        cols: usize,
        start: TileStart,
    ) {
        let (c, w) = (out.c, L::W);
        let masks: [L::M; NV] = std::array::from_fn(|v| L::mask(cols.saturating_sub(v * w)));
        let mut acc = [[L::zero(); NV]; R];
        match start {
            TileStart::Zero => {}
            TileStart::Load => {
                for (r, row) in acc.iter_mut().enumerate() {
                    for (v, x) in row.iter_mut().enumerate() {
                        *x = L::load::<FULL>(c.add(r * ldc + w * v), masks[v]);
                    }
                }
            }
            TileStart::Bias(bias) => {
                for v in 0..NV {
                    let x = L::load::<FULL>(bias.add(w * v), masks[v]);
                    for row in acc.iter_mut() {
                        row[v] = x;
                    }
                }
            }
        }
        // Each row of A from its own base pointer at one shared offset: the
        // broadcasts' addresses then depend on one add per step, not on a
        // chain of R adds (what LLVM made of `ap + r·a_row`).
        let rows: [*const f32; R] = std::array::from_fn(|r| a.add(r * a_row));
        let mut bp = b;
        let mut off = 0usize;
        for _ in 0..k {
            let mut bv = [L::zero(); NV];
            for (v, x) in bv.iter_mut().enumerate() {
                *x = L::load::<FULL>(bp.add(w * v), masks[v]);
            }
            for (row, base) in acc.iter_mut().zip(&rows) {
                let av = L::bcast(base.add(off));
                for (x, bx) in row.iter_mut().zip(&bv) {
                    *x = L::fma(av, *bx, *x);
                }
            }
            off += a_step;
            bp = bp.add(ldb);
        }
        // One unrolled pass per epilogue: a `match` inside the loop became a
        // jump per vector and kept the accumulators in memory.
        macro_rules! each {
            (|$x:ident, $y:ident| $f:expr) => {
                for (r, row) in acc.iter().enumerate() {
                    for (v, &$x) in row.iter().enumerate() {
                        let at = r * ldc + w * v;
                        let $y = || L::load::<FULL>(out.y.add(at), masks[v]);
                        L::store::<FULL>(c.add(at), masks[v], $f);
                    }
                }
            };
        }
        match out.epi {
            Epi::Store => each!(|x, _y| x),
            Epi::Tanh => each!(|x, _y| L::tanh(x)),
            Epi::Relu => each!(|x, _y| L::relu(x)),
            Epi::TanhGrad => each!(|x, y| L::tanh_grad(y(), x)),
            Epi::ReluGrad => each!(|x, y| L::relu_grad(y(), x)),
        }
    }

    /// One column strip of up to `NV·W` columns, rows `0..rows`, in tiles of
    /// 6 rows (4 for a 4-vector strip).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn strip<L: Lanes, const NV: usize, const FULL: bool>(
        op: &Op,
        k: usize,
        a: *const f32,
        b: *const f32,
        c: Out,
        rows: usize,
        cols: usize,
        start: TileStart,
    ) {
        let n = op.n;
        macro_rules! t {
            ($r:literal, $i:expr) => {
                tile::<L, $r, NV, FULL>(
                    k,
                    a.add($i * op.a_row),
                    op.a_row,
                    op.a_step,
                    b,
                    op.ldb,
                    c.add($i * n),
                    n,
                    cols,
                    start,
                )
            };
        }
        let mut i = 0;
        if NV >= 4 {
            while i + 4 <= rows {
                t!(4, i);
                i += 4;
            }
        }
        while i + MR <= rows {
            t!(6, i);
            i += MR;
        }
        match rows - i {
            0 => {}
            1 => t!(1, i),
            2 => t!(2, i),
            3 => t!(3, i),
            4 => t!(4, i),
            _ => t!(5, i),
        }
    }

    /// Every column strip over rows `0..rows` of a block; `start(j)` says
    /// where the strip at column `j` starts.
    #[inline(always)]
    unsafe fn block<L: Lanes>(
        op: &Op,
        k: usize,
        a: *const f32,
        b: *const f32,
        c: Out,
        rows: usize,
        start: impl Fn(usize) -> TileStart,
    ) {
        let (n, w) = (op.n, L::W);
        macro_rules! s {
            ($nv:literal, $full:literal, $j:expr, $cols:expr) => {
                strip::<L, $nv, $full>(op, k, a, b.add($j), c.add($j), rows, $cols, start($j))
            };
        }
        // Full strips of `MAIN` vectors, then the rest in one strip with its
        // last vector masked unless full: 100 columns on AVX-512 are 64 + 36,
        // not 96 + a 4-column strip whose FMAs wait on each other.
        let mut j = 0;
        while n - j > L::WIDE * w && n - j >= L::MAIN * w {
            match L::MAIN {
                4 => s!(4, true, j, 4 * w),
                _ => s!(2, true, j, 2 * w),
            }
            j += L::MAIN * w;
        }
        let cols = n - j;
        match (cols.div_ceil(w), cols % w == 0) {
            (0, _) => {}
            (1, true) => s!(1, true, j, cols),
            (1, false) => s!(1, false, j, cols),
            (2, true) => s!(2, true, j, cols),
            (2, false) => s!(2, false, j, cols),
            (3, true) => s!(3, true, j, cols),
            (3, false) => s!(3, false, j, cols),
            _ => s!(4, false, j, cols),
        }
    }

    /// The whole product in `L`'s registers.
    #[inline(always)]
    unsafe fn run<L: Lanes>(op: &Op, c: *mut f32, start: Start, then: Then) {
        let (m, n, k) = (op.m, op.n, op.k);
        let (epi, y) = Epi::of(then);
        let c = Out { c, y, epi };
        let first = |col: usize| match start {
            Start::Zero => TileStart::Zero,
            Start::Acc => TileStart::Load,
            Start::Bias(bias) => TileStart::Bias(bias.as_ptr().add(col)),
        };
        if op.a_row == 1 && op.a_step != 1 {
            // A read transposed: the reduction is long (rows of a batch);
            // block it so both operands' rows of a block stay in L2, later
            // blocks adding on to what the earlier ones stored.
            assert!(
                matches!(epi, Epi::Store),
                "no epilogue on a blocked reduction"
            );
            let mut p = 0;
            loop {
                let kc = KC.min(k - p);
                let (a, b) = (op.a.add(p * op.a_step), op.b.add(p * op.ldb));
                if p == 0 {
                    block::<L>(op, kc, a, b, c, m, first);
                } else {
                    block::<L>(op, kc, a, b, c, m, |_| TileStart::Load);
                }
                p += kc;
                if p >= k {
                    return;
                }
            }
        }
        let mut i = 0;
        while i < m {
            let rows = MC.min(m - i);
            let a = op.a.add(i * op.a_row);
            block::<L>(op, k, a, op.b, c.add(i * n), rows, first);
            i += rows;
        }
    }

    /// `sums[0..cols] += Σ_r x[r, 0..cols]` for one block of up to `NV`
    /// vectors, the sums held in registers over all rows.
    #[inline(always)]
    unsafe fn col_sums_block<L: Lanes, const NV: usize>(
        sums: *mut f32,
        x: *const f32,
        rows: usize,
        ldx: usize,
        cols: usize,
    ) {
        let w = L::W;
        let masks: [L::M; NV] = std::array::from_fn(|v| L::mask(cols.saturating_sub(v * w)));
        let mut acc: [L::V; NV] =
            std::array::from_fn(|v| L::load::<false>(sums.add(v * w), masks[v]));
        for r in 0..rows {
            for (v, a) in acc.iter_mut().enumerate() {
                *a = L::add(*a, L::load::<false>(x.add(r * ldx + v * w), masks[v]));
            }
        }
        for (v, a) in acc.iter().enumerate() {
            L::store::<false>(sums.add(v * w), masks[v], *a);
        }
    }

    #[inline(always)]
    unsafe fn col_sums<L: Lanes>(
        sums: *mut f32,
        x: *const f32,
        rows: usize,
        ld: usize,
        cols: usize,
    ) {
        let w = L::W;
        let mut j = 0;
        while j < cols {
            let (s, xj, left) = (sums.add(j), x.add(j), cols - j);
            match left.div_ceil(w) {
                1 => col_sums_block::<L, 1>(s, xj, rows, ld, left),
                2 => col_sums_block::<L, 2>(s, xj, rows, ld, left),
                3 => col_sums_block::<L, 3>(s, xj, rows, ld, left),
                _ => col_sums_block::<L, 4>(s, xj, rows, ld, left),
            }
            j += 4 * w;
        }
    }

    /// # Safety
    /// `sums` holds `cols` elements and `x` rows of `cols` elements `ld`
    /// apart; the CPU has AVX2.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn col_sums_avx2(
        sums: *mut f32,
        x: *const f32,
        rows: usize,
        ld: usize,
        cols: usize,
    ) {
        col_sums::<Avx2>(sums, x, rows, ld, cols)
    }

    /// # Safety
    /// As [`col_sums_avx2`]; the CPU has AVX-512F.
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(super) unsafe fn col_sums_avx512(
        sums: *mut f32,
        x: *const f32,
        rows: usize,
        ld: usize,
        cols: usize,
    ) {
        col_sums::<Avx512>(sums, x, rows, ld, cols)
    }

    /// `dst: [cols, rows]` = the transpose of `src: [rows, cols]`: each full
    /// 16×16 block in registers, the edges element by element. A block is
    /// transposed in four rounds (b = 8, 4, 2, 1), each swapping the
    /// off-diagonal b×b quarters of every 2b×2b block, i.e. the bit b of an
    /// element's row and column indices: rows i and i + b (bit b clear in i)
    /// become, lane c, `c & b == 0 ? (i, c) : (i + b, c − b)` and
    /// `c & b == 0 ? (i, c + b) : (i + b, c)`, one two-source permute each.
    /// Why: the scalar blocked loop moved 5 GB/s, 4% of a Humanoid SAC step.
    ///
    /// # Safety
    /// `src` holds `rows·cols` and `dst` `rows·cols` floats; the CPU has AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn transpose_avx512(
        src: *const f32,
        rows: usize,
        cols: usize,
        dst: *mut f32,
    ) {
        let index = |b: usize, upper: bool| {
            let lanes: [i32; 16] = std::array::from_fn(|c| {
                let c = c as i32;
                let b = b as i32;
                match (c & b == 0, upper) {
                    (true, false) => c,
                    (false, false) => 16 + c - b,
                    (true, true) => c + b,
                    (false, true) => 16 + c,
                }
            });
            _mm512_loadu_si512(lanes.as_ptr().cast())
        };
        let (l8, u8, l4, u4) = (
            index(8, false),
            index(8, true),
            index(4, false),
            index(4, true),
        );
        let (l2, u2, l1, u1) = (
            index(2, false),
            index(2, true),
            index(1, false),
            index(1, true),
        );
        let (full_r, full_c) = (rows / 16 * 16, cols / 16 * 16);
        for r0 in (0..full_r).step_by(16) {
            for c0 in (0..full_c).step_by(16) {
                let mut v: [__m512; 16] =
                    std::array::from_fn(|i| _mm512_loadu_ps(src.add((r0 + i) * cols + c0)));
                transpose_round::<8>(&mut v, l8, u8);
                transpose_round::<4>(&mut v, l4, u4);
                transpose_round::<2>(&mut v, l2, u2);
                transpose_round::<1>(&mut v, l1, u1);
                for (i, row) in v.iter().enumerate() {
                    _mm512_storeu_ps(dst.add((c0 + i) * rows + r0), *row);
                }
            }
        }
        for r in 0..rows {
            let from = if r < full_r { full_c } else { 0 };
            for c in from..cols {
                *dst.add(c * rows + r) = *src.add(r * cols + c);
            }
        }
    }

    /// One round of [`transpose_avx512`], its rows and lanes fixed at compile
    /// time so that the block stays in registers.
    #[inline(always)]
    unsafe fn transpose_round<const B: usize>(
        v: &mut [__m512; 16],
        lower: __m512i,
        upper: __m512i,
    ) {
        for i in 0..16 {
            if i & B == 0 {
                let (x, y) = (v[i], v[i + B]);
                v[i] = _mm512_permutex2var_ps(x, lower, y);
                v[i + B] = _mm512_permutex2var_ps(x, upper, y);
            }
        }
    }

    /// # Safety
    /// As [`Op::run`]; the CPU has AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn run_avx2(op: &Op, c: *mut f32, start: Start, then: Then) {
        run::<Avx2>(op, c, start, then)
    }

    /// # Safety
    /// As [`Op::run`]; the CPU has AVX-512F (and AVX2 and FMA).
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(super) unsafe fn run_avx512(op: &Op, c: *mut f32, start: Start, then: Then) {
        run::<Avx512>(op, c, start, then)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f64> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k)
                    .map(|p| a[i * k + p] as f64 * b[p * n + j] as f64)
                    .sum();
            }
        }
        c
    }
    fn transpose(a: &[f32], r: usize, c: usize) -> Vec<f32> {
        let mut t = vec![0.0; r * c];
        for i in 0..r {
            for j in 0..c {
                t[j * r + i] = a[i * c + j];
            }
        }
        t
    }
    fn close(got: &[f32], want: &[f64], k: usize) -> bool {
        let tol = 1e-5 * (k as f64 + 1.0);
        got.iter()
            .zip(want)
            .all(|(p, q)| (*p as f64 - q).abs() < tol * (1.0 + q.abs()))
    }

    /// Runs `f` on every path this CPU has, each forced in turn.
    fn each_path(f: impl Fn(Path)) {
        for p in [Path::Fallback, Path::Avx2, Path::Avx512] {
            if p == Path::Avx512 && best_path() != Path::Avx512 {
                continue;
            }
            FORCE.set(Some(p));
            f(p);
        }
        FORCE.set(None);
    }

    #[test]
    fn column_sums_equal_the_row_by_row_loop_bit_for_bit() {
        // (columns, row stride): whole rows, and a block of columns inside wider rows.
        for (cols, ld) in [
            (1, 1),
            (6, 6),
            (16, 16),
            (33, 33),
            (64, 64),
            (100, 100),
            (130, 130),
            (4, 6),
            (37, 100),
        ] {
            let rows = 37;
            let x: Vec<f32> = (0..rows * ld)
                .map(|i| (i as f32 * 0.73).sin() * 1e3)
                .collect();
            let start: Vec<f32> = (0..cols).map(|j| j as f32 * 0.1).collect();
            let mut want = start.clone();
            for row in x.chunks_exact(ld) {
                want.iter_mut().zip(row).for_each(|(s, v)| *s += v);
            }
            each_path(|p| {
                let mut got = start.clone();
                add_col_sums(&mut got, &x[..(rows - 1) * ld + cols], rows, ld);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&want), "{cols} of {ld} columns ({p:?})");
            });
        }
    }

    #[test]
    fn three_layouts_match_naive_product() {
        each_path(three_layouts);
    }

    fn three_layouts(fallback: Path) {
        // Shapes on both sides of every tile edge (4 / 6 rows, 8 / 16 / 32 /
        // 48 / 64 columns, 96-row blocks, 64-step reduction blocks), and
        // empty reductions.
        let shapes = [
            (7, 5, 3),
            (5, 9, 33),
            (3, 20, 48),
            (4, 7, 31),
            (1, 1, 1),
            (6, 12, 16),
            (13, 100, 100),
            (97, 12, 8),
            (5, 0, 9),
            (300, 17, 6),
            (2, 64, 1),
            (11, 7, 25),
            (9, 14, 80),
            (6, 5, 64),
            (10, 9, 50),
            (7, 6, 113),
            (5, 130, 20),
        ];
        for &(m, k, n) in &shapes {
            let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
            let bias: Vec<f32> = (0..n).map(|i| i as f32 * 0.5 - 1.0).collect();
            let want = naive(&a, &b, m, k, n);
            let ok = |c: &[f32]| close(c, &want, k);
            // Garbage in dst must not leak into a non-accumulating product.
            let mut c = vec![f32::NAN; m * n];
            matmul(&mut c, &a, &b, m, k, n, false);
            assert!(ok(&c), "nn {m}x{k}x{n} ({fallback:?})");
            let mut c = vec![f32::NAN; m * n];
            matmul_tn(&mut c, &transpose(&a, m, k), &b, k, m, n, false);
            assert!(ok(&c), "tn {m}x{k}x{n}");
            let mut c = vec![f32::NAN; m * n];
            matmul_nt(&mut c, &a, &transpose(&b, k, n), m, k, n, false);
            assert!(ok(&c), "nt {m}x{k}x{n}");
            // Accumulation adds on top; the bias starts every row.
            matmul(&mut c, &a, &b, m, k, n, true);
            let twice: Vec<f64> = want.iter().map(|v| 2.0 * v).collect();
            assert!(close(&c, &twice, k), "acc {m}x{k}x{n}");
            matmul_tn(&mut c, &transpose(&a, m, k), &b, k, m, n, true);
            let thrice: Vec<f64> = want.iter().map(|v| 3.0 * v).collect();
            assert!(close(&c, &thrice, k), "tn acc {m}x{k}x{n}");
            let mut c = vec![f32::NAN; m * n];
            matmul_start(&mut c, &a, &b, m, k, n, Start::Bias(&bias));
            let with_bias: Vec<f64> = (0..m * n).map(|i| want[i] + bias[i % n] as f64).collect();
            assert!(close(&c, &with_bias, k), "bias {m}x{k}x{n}");
        }
    }

    /// `x` rounded to the nearest bfloat16 (ties to even), as f32.
    fn bf16(x: f32) -> f32 {
        let b = x.to_bits();
        f32::from_bits((b + 0x7fff + ((b >> 16) & 1)) & 0xffff_0000)
    }

    /// Runs `f` at `Precision::Bf16`, or says why not and skips.
    fn with_bf16(f: impl FnOnce()) -> bool {
        if !Precision::Bf16.available() {
            eprintln!("no AMX-BF16 or AVX512-BF16 here: the bf16 kernels are not exercised");
            return false;
        }
        let old = set_precision(Precision::Bf16).unwrap();
        f();
        set_precision(old).unwrap();
        true
    }

    /// Both bf16 engines (AMX tiles, AVX512-BF16 dot products) compute the
    /// exact product of the bf16-rounded operands (up to f32 sums), in all
    /// three layouts and with every start and epilogue, across the edges of
    /// their 32×32 blocks and 32-step reductions; thinner products keep the
    /// f32 kernels' bits. (On a CPU with AMX the dot engine is forced for
    /// the second round; elsewhere both rounds run the one engine there is.)
    #[test]
    fn bf16_products_are_the_rounded_operands_products() {
        bf16_rounded_products();
        #[cfg(target_arch = "x86_64")]
        {
            bf16::FORCE_DOT.set(true);
            bf16_rounded_products();
            bf16::FORCE_DOT.set(false);
        }
    }

    fn bf16_rounded_products() {
        with_bf16(|| {
            for &(m, k, n) in &[
                (32, 32, 32),
                (37, 45, 50),
                (100, 100, 100),
                (1500, 100, 100),
                (33, 1500, 48),
                (64, 33, 17 + 16),
                (40, 64, 112),
            ] {
                let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
                let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
                let y: Vec<f32> = (0..m * n).map(|i| (i as f32 * 0.29).sin()).collect();
                let bias: Vec<f32> = (0..n).map(|i| i as f32 * 0.1 - 0.5).collect();
                let (ar, br): (Vec<f32>, Vec<f32>) = (
                    a.iter().map(|&x| bf16(x)).collect(),
                    b.iter().map(|&x| bf16(x)).collect(),
                );
                let want = naive(&ar, &br, m, k, n);
                let ok = |c: &[f32], want: &[f64]| close(c, want, k);
                let mut c = vec![f32::NAN; m * n];
                matmul(&mut c, &a, &b, m, k, n, false);
                assert!(ok(&c, &want), "nn {m}x{k}x{n}");
                // Not the f32 product: the rounding is there.
                let exact = naive(&a, &b, m, k, n);
                assert!(!close(&c, &exact, 1), "nn {m}x{k}x{n}: not rounded?");
                let mut c = vec![f32::NAN; m * n];
                matmul_tn(&mut c, &transpose(&a, m, k), &b, k, m, n, false);
                assert!(ok(&c, &want), "tn {m}x{k}x{n}");
                let mut c = vec![f32::NAN; m * n];
                matmul_nt(&mut c, &a, &transpose(&b, k, n), m, k, n, false);
                assert!(ok(&c, &want), "nt {m}x{k}x{n}");
                let mut c = vec![1.0; m * n];
                matmul_tn(&mut c, &transpose(&a, m, k), &b, k, m, n, true);
                let plus1: Vec<f64> = want.iter().map(|v| v + 1.0).collect();
                assert!(ok(&c, &plus1), "tn acc {m}x{k}x{n}");
                for act in [Activation::Tanh, Activation::Relu] {
                    let mut c = vec![f32::NAN; m * n];
                    matmul_then(&mut c, &a, &b, m, k, n, Start::Bias(&bias), Then::Act(act));
                    let mut pre: Vec<f32> = (0..m * n)
                        .map(|i| (want[i] + bias[i % n] as f64) as f32)
                        .collect();
                    act.forward(&mut pre);
                    let pre64: Vec<f64> = pre.iter().map(|&v| v as f64).collect();
                    assert!(ok(&c, &pre64), "act {act:?} {m}x{k}x{n}");
                    let mut c = vec![f32::NAN; m * n];
                    matmul_then(&mut c, &a, &b, m, k, n, Start::Zero, Then::ActGrad(act, &y));
                    let mut g: Vec<f32> = want.iter().map(|&v| v as f32).collect();
                    act.backward(&y, &mut g);
                    let g64: Vec<f64> = g.iter().map(|&v| v as f64).collect();
                    assert!(ok(&c, &g64), "act grad {act:?} {m}x{k}x{n}");
                }
            }
            // A reduction shorter than 32 keeps the f32 kernels.
            let (m, k, n) = (40, 12, 64);
            let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
            let mut c = vec![0.0; m * n];
            matmul(&mut c, &a, &b, m, k, n, false);
            assert!(close(&c, &naive(&a, &b, m, k, n), k));
        });
    }

    /// A parallel section's tasks run at the precision of the thread that
    /// started it, and a thread's setting does not leak into other threads.
    #[test]
    fn workers_take_their_callers_precision() {
        let seen = std::sync::Mutex::new(Vec::new());
        let run = || {
            crate::par::scope(2, |sc| {
                for _ in 0..4 {
                    sc.spawn(|| seen.lock().unwrap().push(precision()));
                }
            })
        };
        run();
        assert!(seen.lock().unwrap().iter().all(|&p| p == Precision::F32));
        seen.lock().unwrap().clear();
        if with_bf16(run) {
            assert!(seen.lock().unwrap().iter().all(|&p| p == Precision::Bf16));
            assert_eq!(precision(), Precision::F32);
        } else {
            let e = set_precision(Precision::Bf16).unwrap_err().to_string();
            assert!(e.contains("matmul") && e.contains("AMX"), "{e}");
        }
    }

    #[test]
    fn fused_activations_equal_the_separate_pass_bit_for_bit() {
        each_path(|_| fused_activations());
    }

    /// The 16-lane kernels give the 8-lane kernels' bits, products and
    /// epilogues alike, so a result does not depend on the CPU's width.
    #[test]
    fn avx512_and_avx2_agree_bit_for_bit() {
        if best_path() != Path::Avx512 {
            eprintln!("no AVX-512 here: nothing to compare");
            return;
        }
        for &(m, k, n) in &[
            (13, 100, 100),
            (7, 12, 5),
            (9, 6, 33),
            (300, 17, 6),
            (40, 300, 47),
        ] {
            let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
            let y: Vec<f32> = (0..m * n).map(|i| (i as f32 * 0.29).sin()).collect();
            let bias: Vec<f32> = (0..n).map(|i| i as f32 * 0.1 - 0.5).collect();
            let at = transpose(&a, m, k);
            let run = |p: Path| {
                FORCE.set(Some(p));
                let mut outs = Vec::new();
                for act in [Activation::Tanh, Activation::Relu] {
                    for then in [Then::Act(act), Then::ActGrad(act, &y)] {
                        let mut c = vec![f32::NAN; m * n];
                        matmul_then(&mut c, &a, &b, m, k, n, Start::Bias(&bias), then);
                        outs.push(c);
                    }
                }
                let mut c = vec![0.5; m * n];
                matmul_tn(&mut c, &at, &b, k, m, n, true);
                outs.push(c);
                FORCE.set(None);
                outs
            };
            let (wide, narrow) = (run(Path::Avx512), run(Path::Avx2));
            for (i, (w, n8)) in wide.iter().zip(&narrow).enumerate() {
                let same = w.iter().zip(n8).all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "{m}x{k}x{n}, product {i}: AVX-512 and AVX2 differ");
            }
        }
    }

    fn fused_activations() {
        for &(m, k, n) in &[(13, 100, 100), (7, 12, 5), (9, 6, 17), (5, 20, 37)] {
            let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
            let y: Vec<f32> = (0..m * n).map(|i| (i as f32 * 0.29).sin()).collect();
            let bias: Vec<f32> = (0..n).map(|i| i as f32 * 0.1 - 0.5).collect();
            for act in [Activation::Tanh, Activation::Relu, Activation::Identity] {
                let mut sep = vec![0.0; m * n];
                matmul_start(&mut sep, &a, &b, m, k, n, Start::Bias(&bias));
                let mut grad = sep.clone();
                act.forward(&mut sep);
                act.backward(&y, &mut grad);
                let mut fused = vec![f32::NAN; m * n];
                let start = Start::Bias(&bias);
                matmul_then(&mut fused, &a, &b, m, k, n, start, Then::Act(act));
                assert_eq!(fused, sep, "{act:?} forward {m}x{k}x{n}");
                let then = Then::ActGrad(act, &y);
                matmul_then(&mut fused, &a, &b, m, k, n, start, then);
                assert_eq!(fused, grad, "{act:?} backward {m}x{k}x{n}");
                // The input-gradient path of an MLP: the weight transposed
                // once, then the fused product.
                let mut bt = Vec::new();
                super::transpose(&transpose(&b, k, n), n, k, &mut bt);
                assert_eq!(bt, b, "transpose twice");
                let mut nt = vec![f32::NAN; m * n];
                matmul_then(&mut nt, &a, &bt, m, k, n, Start::Zero, then);
                let mut want = vec![0.0; m * n];
                matmul(&mut want, &a, &b, m, k, n, false);
                act.backward(&y, &mut want);
                assert_eq!(nt, want, "{act:?} nt backward {m}x{k}x{n}");
            }
        }
    }

    #[test]
    fn blocked_transpose_moves_every_element() {
        for (r, c) in [
            (0, 5),
            (1, 1),
            (3, 37),
            (16, 16),
            (17, 16),
            (40, 33),
            (256, 23),
            (256, 256),
            (48, 81),
            (365, 256),
        ] {
            let a: Vec<f32> = (0..r * c).map(|i| i as f32).collect();
            let mut t = vec![f32::NAN; 3];
            super::transpose(&a, r, c, &mut t);
            assert_eq!(t, transpose(&a, r, c), "{r}×{c}");
        }
    }

    #[test]
    fn long_transposed_reduction_is_blocked_exactly() {
        // Weight-gradient shape: the reduction (rows of a batch) spans several
        // 256-step blocks; the result equals one sequential sum per element.
        let (k, m, n) = (1000, 12, 100);
        let a: Vec<f32> = (0..k * m).map(|i| (i as f32 * 0.013).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.007).cos()).collect();
        let mut c = vec![0.0; m * n];
        matmul_tn(&mut c, &a, &b, k, m, n, false);
        let want = naive(&transpose(&a, k, m), &b, m, k, n);
        assert!(close(&c, &want, k));
    }

    #[test]
    fn a_result_does_not_depend_on_the_row_split() {
        let (m, k, n) = (50, 100, 100);
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
        let mut whole = vec![0.0; m * n];
        matmul(&mut whole, &a, &b, m, k, n, false);
        let mut parts = vec![0.0; m * n];
        let cut = 23;
        matmul(&mut parts[..cut * n], &a[..cut * k], &b, cut, k, n, false);
        matmul(
            &mut parts[cut * n..],
            &a[cut * k..],
            &b,
            m - cut,
            k,
            n,
            false,
        );
        assert_eq!(whole, parts);
    }
}
