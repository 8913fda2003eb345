//! The learner's configuration as its sources give it: options already parsed into their types,
//! each unset one keeping the value beneath it. The command line (`cli`) and the sweep spec
//! (`spec`) both fill a [`LearnerOptions`]; [`LearnerOptions::apply`] is the one place that lays
//! options over [`LearnerParams`] and validates the result.

use crate::error::{Error, Result};
use crate::learner::{Adapt, Init, LearnerParams, NoOcclusion, Rule};

/// Learner options, each optional and already typed; unset ones keep the base's value.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LearnerOptions {
    pub rule: Option<Rule>,
    pub eta: Option<f64>,
    pub eta_t: Option<f64>,
    pub eta_o: Option<f64>,
    /// Sets both `sigma_t` and `sigma_o`; an explicit `sigma_t` or `sigma_o` wins over it.
    pub sigma: Option<f64>,
    pub sigma_t: Option<f64>,
    pub sigma_o: Option<f64>,
    pub no_occlusion: Option<NoOcclusion>,
    pub init: Option<Init>,
    pub adapt: Option<Adapt>,
}

impl LearnerOptions {
    /// Lays the set options over `base` without validating the result (a grid point sets its
    /// swept values one at a time, and is validated once all are set). `sigma` is checked here,
    /// as it sets two values that [`LearnerParams::validate`] would name instead of it.
    pub fn overlay(&self, mut p: LearnerParams) -> Result<LearnerParams> {
        if let Some(r) = self.rule {
            p.rule = r;
        }
        if let Some(v) = self.eta {
            p.eta = v;
        }
        if let Some(v) = self.eta_t {
            p.eta_t = v;
        }
        if let Some(v) = self.eta_o {
            p.eta_o = v;
        }
        if let Some(v) = self.sigma {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::config("learner.sigma", format!("must be a finite number > 0 (got {v})")));
            }
            p.sigma_t = v;
            p.sigma_o = v;
        }
        if let Some(v) = self.sigma_t {
            p.sigma_t = v;
        }
        if let Some(v) = self.sigma_o {
            p.sigma_o = v;
        }
        if let Some(v) = self.no_occlusion {
            p.no_occlusion = v;
        }
        if let Some(v) = self.init {
            p.init = v;
        }
        if let Some(v) = self.adapt {
            p.adapt = v;
        }
        Ok(p)
    }

    /// Lays the set options over `base` and validates the result.
    pub fn apply(&self, base: LearnerParams) -> Result<LearnerParams> {
        check_widths(self.overlay(base)?.validate()?)
    }
}

/// Fails unless each anchoring width's square is a normal number: below about 1e-154 it
/// underflows to zero (and above about 1e154 it overflows), and every run would diverge.
pub fn check_widths(p: LearnerParams) -> Result<LearnerParams> {
    for (key, s) in [("learner.sigma_t", p.sigma_t), ("learner.sigma_o", p.sigma_o)] {
        if !(s * s).is_normal() {
            return Err(Error::config(
                key,
                format!("{s:e} is too extreme: its square is not a normal float; use a width from 1e-150 to 1e150"),
            ));
        }
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Unset options keep the base; sigma sets both widths unless one is given; a bad sigma
    /// names `learner.sigma`, other bad values the key `validate` checks.
    #[test]
    fn options_lay_over_the_base_and_validate() {
        let base = LearnerParams { eta: 0.3, ..Default::default() };
        assert_eq!(LearnerOptions::default().apply(base).unwrap(), base);
        let o =
            LearnerOptions { sigma: Some(0.5), sigma_o: Some(2.0), rule: Some(Rule::Hebbian), ..Default::default() };
        let p = o.apply(base).unwrap();
        assert_eq!((p.sigma_t, p.sigma_o, p.rule, p.eta), (0.5, 2.0, Rule::Hebbian, 0.3));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = LearnerOptions { sigma: Some(bad), ..Default::default() }.apply(base).unwrap_err();
            assert!(e.to_string().starts_with("learner.sigma: "), "{e}");
        }
        let e = LearnerOptions { sigma_o: Some(1e-160), ..Default::default() }.apply(base).unwrap_err();
        assert!(e.to_string().starts_with("learner.sigma_o: "), "{e}");
        let e = LearnerOptions { eta: Some(1.5), ..Default::default() }.apply(base).unwrap_err();
        assert!(e.to_string().starts_with("learner.eta: "), "{e}");
        // overlay alone does not validate.
        assert_eq!(LearnerOptions { eta: Some(1.5), ..Default::default() }.overlay(base).unwrap().eta, 1.5);
    }
}
