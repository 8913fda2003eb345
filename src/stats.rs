//! Order statistics shared by the merge's aggregates (`points`, `curve_summary`) and the report's
//! figures: one definition of a quantile, so a number in a figure and the same number in a table
//! are computed alike.

/// The `q` quantile of `n` values with linear interpolation (polars' `QuantileMethod::Linear`):
/// at the fractional rank (n - 1) q, between the order statistics below and above it. `nth(k)`
/// gives the k-th smallest value (0-based, k < n). `None` without values.
pub(crate) fn quantile(n: u64, q: f64, mut nth: impl FnMut(u64) -> f64) -> Option<f64> {
    if n == 0 {
        return None;
    }
    let idx = (n - 1) as f64 * q;
    let lo = (idx as u64).min(n - 1);
    let hi = idx.ceil() as u64;
    let lower = nth(lo);
    if hi == lo {
        return Some(lower);
    }
    let upper = nth(hi.min(n - 1));
    Some(if lower == upper { lower } else { (idx - lo as f64) * (upper - lower) + lower })
}

/// [`quantile`] of values sorted ascending; NaN without values.
pub(crate) fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    quantile(sorted.len() as u64, q, |k| sorted[k as usize]).unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_between_order_statistics() {
        let v = [1.0, 2.0, 4.0, 8.0];
        assert_eq!(quantile_sorted(&v, 0.0), 1.0);
        assert_eq!(quantile_sorted(&v, 1.0), 8.0);
        assert_eq!(quantile_sorted(&v, 0.5), 3.0);
        assert_eq!(quantile_sorted(&[5.0], 0.9), 5.0);
        assert!(quantile_sorted(&[], 0.5).is_nan());
        assert_eq!(quantile(0, 0.5, |_| unreachable!()), None);
    }
}
