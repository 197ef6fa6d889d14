//! The AMX engine of the bf16 products: 32 × 32 blocks of `C` in four
//! 16 × 16 f32 tiles, `tdpbf16ps` on 16 × 32 bf16 tiles of packed `A` and
//! pair-interleaved `B` (the layouts of [`super`]).

use std::arch::asm;
use std::arch::x86_64::*;
use std::sync::OnceLock;

use super::{TK, TN};

/// Whether this CPU and OS run the AMX kernels: AMX-TILE, AMX-BF16 and
/// AVX512-BF16 (for the packing), and Linux granted the tile state.
pub(super) fn available() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| {
        let simd = super::avx512_bf16();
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

/// Loads the tile configuration on this thread (before the blocks).
///
/// # Safety
/// [`available`] returned true.
#[inline(always)]
pub(super) unsafe fn configure() {
    let cfg = TileConfig::full();
    asm!("ldtilecfg [{}]", in(reg) cfg.0.as_ptr(), options(nostack, readonly));
}

/// Releases the tile state (after the blocks).
///
/// # Safety
/// [`available`] returned true.
#[inline(always)]
pub(super) unsafe fn release() {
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
pub(super) unsafe fn block2(a: *const u16, kp: usize, b: *const u16, np: usize, c: *mut f32) {
    tile_loop!(a, kp, b, np, kp / TK, c,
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
pub(super) unsafe fn block1(a: *const u16, kp: usize, b: *const u16, np: usize, c: *mut f32) {
    tile_loop!(a, kp, b, np, kp / TK, c,
        zero: ["tilezero tmm0", "tilezero tmm2"],
        step: [
            "tileloadd tmm6, [{b} + {sb}*1]",
            "tdpbf16ps tmm0, tmm4, tmm6",
            "tdpbf16ps tmm2, tmm5, tmm6"
        ],
        store: ["tilestored [{c} + {sc}*1], tmm0", "tilestored [{c} + {sc}*1 + 2048], tmm2"]
    );
}
