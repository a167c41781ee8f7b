//! Small numeric kernels: branch-free `exp`/`ln` approximations that the
//! compiler vectorises, stable softmax and log-sum-exp, seeded hashing.

/// `e^x` for f32 with relative error below 2e-7 on [-87, 88]; inputs below
/// -87 give 0, above 88 saturate. Branch-free so loops over it vectorise.
#[inline(always)]
pub fn fast_exp(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    // e^x = 2^n · e^r, n = round(x / ln 2), |r| ≤ ln2 / 2.
    let n = (x * std::f32::consts::LOG2_E).round();
    let r = x - n * 0.693_145_75 - n * 1.428_606_8e-6;
    // Minimax polynomial for e^r on [-ln2/2, ln2/2] (Cephes expf).
    let mut p = 1.987_569_1e-4_f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let e = p * r * r + r + 1.0;
    // 2^n by building the exponent bits; |n| ≤ 127 so adding 1.5·2²³ puts n
    // in the low mantissa bits (no saturating float→int cast, so the loop
    // vectorises).
    let ni = (n + 12_582_912.0).to_bits().wrapping_sub(0x4B40_0000);
    let bits = ni.wrapping_add(127) << 23;
    e * f32::from_bits(bits)
}

/// Natural log for positive normal f32 (relative error ~1e-7); inputs at or
/// below `f32::MIN_POSITIVE` are treated as `MIN_POSITIVE`. Branch-free.
#[inline(always)]
pub fn fast_ln(x: f32) -> f32 {
    let x = x.max(f32::MIN_POSITIVE);
    let bits = x.to_bits();
    let mut e = ((bits >> 23) & 0xff) as i32 - 127;
    // Mantissa in [1, 2); shift to [sqrt(1/2), sqrt(2)).
    let mut m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let big = m > std::f32::consts::SQRT_2;
    m = if big { m * 0.5 } else { m };
    e += big as i32;
    let f = m - 1.0;
    // Cephes logf polynomial.
    let z = f * f;
    let mut y = 7.037_683_6e-2_f32;
    y = y * f - 1.151_461e-1;
    y = y * f + 1.167_699_9e-1;
    y = y * f - 1.242_014_1e-1;
    y = y * f + 1.424_932_3e-1;
    y = y * f - 1.666_805_8e-1;
    y = y * f + 2.000_071_5e-1;
    y = y * f - 2.499_999_4e-1;
    y = y * f + 3.333_333e-1;
    y *= f * z;
    let ef = e as f32;
    y += -2.121_944_4e-4 * ef;
    y += -0.5 * z;
    f + y + 0.693_359_4 * ef
}

/// Maximum of a slice (−∞ when empty).
#[inline]
pub fn max_of(v: &[f32]) -> f32 {
    // Eight lanes so the reduction vectorises (a plain fold stays scalar).
    let mut acc = [f32::NEG_INFINITY; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..8 {
            acc[l] = acc[l].max(c[l]);
        }
    }
    let m = rest.iter().fold(f32::NEG_INFINITY, |m, &x| m.max(x));
    acc.iter().fold(m, |m, &x| m.max(x))
}

/// log Σ exp(v), stable (the definition that the LBP's blockwise
/// `log_sum_exp_padded` is tested against).
#[cfg(test)]
pub fn log_sum_exp(v: &[f32]) -> f32 {
    let m = max_of(v);
    if !m.is_finite() {
        return m;
    }
    let mut acc = [0.0f32; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..8 {
            acc[l] += fast_exp(c[l] - m);
        }
    }
    let s = rest.iter().map(|&x| fast_exp(x - m)).sum::<f32>() + acc.iter().sum::<f32>();
    m + fast_ln(s)
}

/// Writes `softmax(logits)` into `out` (same length), stable.
pub fn softmax_into(logits: &[f32], out: &mut [f32]) {
    let m = max_of(logits);
    let mut s = 0.0;
    for (o, &l) in out.iter_mut().zip(logits) {
        *o = fast_exp(l - m);
        s += *o;
    }
    let inv = 1.0 / s;
    for o in out.iter_mut() {
        *o *= inv;
    }
}

/// SplitMix64: a fast, well-mixed 64-bit hash for seeding per-agent streams.
#[inline]
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Uniform in [0, 1) from a hash.
#[inline]
pub fn unit_from(h: u64) -> f32 {
    ((h >> 40) as f32) * (1.0 / (1u64 << 24) as f32)
}

/// Wraps an angle to (−π, π].
#[inline]
pub fn wrap_angle(a: f32) -> f32 {
    let two_pi = std::f32::consts::TAU;
    let mut x = (a + std::f32::consts::PI) % two_pi;
    if x < 0.0 {
        x += two_pi;
    }
    x - std::f32::consts::PI
}

/// Heading and curvature of a path stepping by (dx, dy) from heading `h`:
/// the step's direction (unwrapped next to `h`) and the heading change per
/// metre, clamped to ±`kappa_max`; a step under 1 mm keeps `h` and 0.
#[inline(always)]
pub fn step_heading(h: f32, dx: f32, dy: f32, kappa_max: f32) -> (f32, f32) {
    let ds = (dx * dx + dy * dy).sqrt();
    if ds > 1e-3 {
        let h_new = h + wrap_angle(dy.atan2(dx) - h);
        (h_new, ((h_new - h) / ds).clamp(-kappa_max, kappa_max))
    } else {
        (h, 0.0)
    }
}

/// Bit `l` set where `a[l] < b[l]` (one compare and a move-mask with
/// AVX; the scalar loop elsewhere): compacting the lanes that pass a test
/// from the mask's set bits costs per passing lane, not per lane.
#[inline(always)]
pub fn lt_mask(a: &[f32; 8], b: &[f32; 8]) -> u32 {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    {
        use std::arch::x86_64::{_mm256_cmp_ps, _mm256_loadu_ps, _mm256_movemask_ps, _CMP_LT_OQ};
        // SAFETY: AVX is enabled at compile time and both loads read
        // exactly the eight f32 of a borrowed array.
        unsafe {
            let (va, vb) = (_mm256_loadu_ps(a.as_ptr()), _mm256_loadu_ps(b.as_ptr()));
            _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(va, vb)) as u32
        }
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
    {
        let mut m = 0u32;
        for l in 0..8 {
            m |= ((a[l] < b[l]) as u32) << l;
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_matches_std() {
        let mut x = -80.0f32;
        while x < 80.0 {
            let a = fast_exp(x);
            let b = x.exp();
            assert!(((a - b) / b).abs() < 5e-7, "x={x} {a} {b}");
            x += 0.0137;
        }
        assert!(fast_exp(-1000.0) < 1e-37);
    }

    #[test]
    fn ln_matches_std() {
        let mut x = 1e-30f32;
        while x < 1e30 {
            let a = fast_ln(x);
            let b = x.ln();
            assert!((a - b).abs() < 2e-6 * b.abs().max(1.0), "x={x} {a} {b}");
            x *= 1.37;
        }
    }

    #[test]
    fn wrap_is_in_range() {
        for i in -100..100 {
            let a = i as f32 * 0.77;
            let w = wrap_angle(a);
            assert!(w > -std::f32::consts::PI - 1e-6 && w <= std::f32::consts::PI + 1e-6);
            assert!((w.sin() - a.sin()).abs() < 1e-4 && (w.cos() - a.cos()).abs() < 1e-4);
        }
    }
}
