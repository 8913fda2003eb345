//! The one number formatter behind the figures' ticks and legends, REPORT.md and SUMMARY.md.
//! A [`Style`] names each format the output needs; a missing or non-finite value shows as "-".

/// How a number is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// About three significant digits, trailing zeros trimmed: `1212`, `33.5`, `0.72`, `0.044`.
    /// Whole numbers print as integers, so counts use it too.
    Compact,
    /// A fixed number of decimals: `0.727`.
    Fixed(usize),
    /// A share in [0, 1] as a whole percentage: `96%`.
    Percent,
}

impl Style {
    /// `v` in this style.
    pub(crate) fn of(self, v: f64) -> String {
        match self {
            Style::Compact => compact(v),
            Style::Fixed(d) => format!("{v:.d$}"),
            Style::Percent => format!("{:.0}%", v * 100.0),
        }
    }

    /// `v` in this style, or "-" when it is missing or not finite.
    pub(crate) fn or_dash(self, v: Option<f64>) -> String {
        v.filter(|v| v.is_finite()).map_or_else(|| "-".into(), |v| self.of(v))
    }
}

/// [`Style::Compact`]: the format of tick labels, legends and REPORT.md's numbers.
pub fn num(v: f64) -> String {
    Style::Compact.of(v)
}

fn compact(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    let s = if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 0.1 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    };
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn styles() {
        assert_eq!(num(1212.0), "1212");
        assert_eq!(num(50.0), "50");
        assert_eq!(num(33.46), "33.5");
        assert_eq!(num(0.7271), "0.73");
        assert_eq!(num(0.0444), "0.044");
        assert_eq!(num(0.0), "0");
        assert_eq!(Style::Fixed(3).of(0.72727), "0.727");
        assert_eq!(Style::Percent.of(0.96), "96%");
        assert_eq!(Style::Percent.or_dash(None), "-");
        assert_eq!(Style::Compact.or_dash(Some(f64::NAN)), "-");
    }
}
