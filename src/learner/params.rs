//! One definition per learner parameter: its `[learner]` key, spec path (also its grid axis,
//! error key and Parquet column), CLI flag and help, figure label, bounds and default. The spec,
//! the command line, the tables, the figures and [`LearnerParams::validate`] all read [`PARAMS`];
//! [`LearnerOptions`] is what a source sets of them, laid over a base by one function. The
//! parameters' types ([`LearnerParams`] and its enums) are defined here too.

use crate::error::{Error, Result};

/// Which reading of eq. 5 updates the losers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// Losers decay by their own Hebbian term: w <- w (1 - eta eta_t (1 - td)).
    SelfDecay,
    /// The literal reading: w <- w - eta_t (1 - td) delta, with the winner's delta. Can diverge.
    WinnerDelta,
    /// Anchoring rates fixed at 1 (sigma -> infinity): plain Hebbian learning, the baseline.
    Hebbian,
}

impl Rule {
    pub const ALL: [Rule; 3] = [Rule::SelfDecay, Rule::WinnerDelta, Rule::Hebbian];
    pub fn name(self) -> &'static str {
        match self {
            Rule::SelfDecay => "self-decay",
            Rule::WinnerDelta => "winner-delta",
            Rule::Hebbian => "hebbian",
        }
    }
}

/// What a trial with a touch but no detected occlusion does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoOcclusion {
    /// No update.
    Skip,
    /// Every weight of the touch's row moves by -eta w.
    Decay,
}

impl NoOcclusion {
    pub(crate) fn name(self) -> &'static str {
        match self {
            NoOcclusion::Skip => "skip",
            NoOcclusion::Decay => "decay",
        }
    }
}

/// The initial weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Init {
    Zero,
    /// Independent uniform weights in [0, scale), from the run's own init stream.
    Uniform(f64),
}

impl Init {
    pub(crate) fn label(self) -> String {
        match self {
            Init::Zero => "zero".into(),
            Init::Uniform(s) => format!("uniform:{s}"),
        }
    }
}

macro_rules! parse_enum {
    ($ty:ty, $key:expr, $($name:literal => $v:expr),+) => {
        impl std::str::FromStr for $ty {
            type Err = Error;
            fn from_str(s: &str) -> Result<Self> {
                match s {
                    $($name => Ok($v),)+
                    _ => Err(Error::config($key, format!(
                        "unknown value {s:?}; expected one of: {}", [$($name),+].join(", ")))),
                }
            }
        }
    };
}
parse_enum!(Rule, RULE.path, "self-decay" => Rule::SelfDecay, "winner-delta" => Rule::WinnerDelta, "hebbian" => Rule::Hebbian);
parse_enum!(NoOcclusion, NO_OCCLUSION.path, "skip" => NoOcclusion::Skip, "decay" => NoOcclusion::Decay);
parse_enum!(Adapt, ADAPT.path, "none" => Adapt::None, "anneal" => Adapt::Anneal, "topographic" => Adapt::Topographic,
    "competitive" => Adapt::Competitive);

/// How the anchoring widths move during a run (see [`crate::adapt`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Adapt {
    /// Fixed widths: the rule as it is.
    None,
    /// A blind schedule: sigma shrinks geometrically over a fixed part of the run.
    Anneal,
    /// Widths steered by the weights' ambiguity and topographic continuity.
    Topographic,
    /// `topographic`'s widths and the competition coefficients eta_t and eta_o steered by the
    /// same signals, narrowing on past the last ambiguity until the readout has a margin.
    Competitive,
}

impl Adapt {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Adapt::None => "none",
            Adapt::Anneal => "anneal",
            Adapt::Topographic => "topographic",
            Adapt::Competitive => "competitive",
        }
    }

    /// Whether the mode reads the layers' neighbours (`topographic`, `competitive`).
    pub(crate) fn reads_grids(self) -> bool {
        matches!(self, Adapt::Topographic | Adapt::Competitive)
    }

    /// Whether the mode moves eta_t and eta_o (`competitive`): the tables then record them.
    pub(crate) fn steers_competition(self) -> bool {
        self == Adapt::Competitive
    }
}

impl std::str::FromStr for Init {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let bad = || {
            Error::config(INIT.path, format!("expected \"zero\" or \"uniform:SCALE\" with 0 < SCALE <= 1, got {s:?}"))
        };
        if s == "zero" {
            return Ok(Init::Zero);
        }
        let scale: f64 = s.strip_prefix("uniform:").ok_or_else(bad)?.parse().map_err(|_| bad())?;
        if !(scale > 0.0 && scale <= 1.0) {
            return Err(bad());
        }
        Ok(Init::Uniform(scale))
    }
}

/// Validated learner parameters (each one's key, bounds and default: [`params`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnerParams {
    pub rule: Rule,
    pub eta: f64,
    pub eta_t: f64,
    pub eta_o: f64,
    pub sigma_t: f64,
    pub sigma_o: f64,
    pub no_occlusion: NoOcclusion,
    pub init: Init,
    /// How sigma_t and sigma_o move during a run (`none`: they stay as set).
    pub adapt: Adapt,
}

impl Default for LearnerParams {
    /// [`DEFAULT`]: the paper's §5.1 values.
    fn default() -> Self {
        DEFAULT
    }
}

impl LearnerParams {
    /// Checks every value's range ([`PARAMS`]'s bounds); the error names the key.
    pub fn validate(self) -> Result<Self> {
        validate(&self)?;
        Ok(self)
    }
}

/// One value as a spec, a grid axis or a flag gives it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Value {
    Num(f64),
    Str(String),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::Num(x) => write!(f, "{x}"),
            Value::Str(s) => f.write_str(s),
        }
    }
}

/// The number in `v`, or an error naming `key`.
pub(crate) fn num(key: &str, v: &Value) -> Result<f64> {
    match v {
        Value::Num(x) => Ok(*x),
        Value::Str(s) => Err(Error::config(key, format!("expected a number, got {s:?}"))),
    }
}

/// The text in `v`, or an error naming `key`.
pub(crate) fn text<'a>(key: &str, v: &'a Value) -> Result<&'a str> {
    match v {
        Value::Str(s) => Ok(s),
        Value::Num(x) => Err(Error::config(key, format!("expected a string, got {x}"))),
    }
}

/// What values a parameter takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Domain {
    /// A finite number above `min` (or at it, when `closed`), at most `max` where it has one
    /// (with the reason the error gives).
    Number { min: f64, closed: bool, max: Option<(f64, &'static str)> },
    /// A name its type parses (`init` also takes `uniform:SCALE`).
    Text,
}

/// A finite number > 0.
const POSITIVE: Domain = Domain::Number { min: 0.0, closed: false, max: None };
/// A finite number >= 0.
const NONNEG: Domain = Domain::Number { min: 0.0, closed: true, max: None };

/// Where a parameter appears among the `runs` and `points` tables' parameter columns (a swept
/// parameter always does, as its axis).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Recorded {
    /// Always, as a fixed parameter column.
    Always,
    /// Only when swept (`sigma` is the two columns `learner.sigma_t` and `learner.sigma_o`).
    WhenSwept,
}

/// One learner parameter.
#[derive(Clone, Copy)]
pub(crate) struct Param {
    /// Its key in `[learner]`.
    pub(crate) key: &'static str,
    /// `learner.<key>`: its grid axis, the key its errors name, its Parquet column.
    pub(crate) path: &'static str,
    /// Its command-line flag, `--<flag>` (the key with `-` for `_`).
    pub(crate) flag: &'static str,
    /// Its short name in figures and reports.
    pub(crate) label: &'static str,
    /// What it does (the flag's help, before its default).
    pub(crate) help: &'static str,
    pub(crate) domain: Domain,
    pub(crate) recorded: Recorded,
    /// Sets it in options from a value (parsing a name into its type), naming `key` on error.
    set: fn(&mut LearnerOptions, &str, &Value) -> Result<()>,
    /// Its value in params (`None` for `sigma`, which sets two).
    get: Option<fn(&LearnerParams) -> Value>,
}

impl std::fmt::Debug for Param {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Param").field("path", &self.path).finish_non_exhaustive()
    }
}

macro_rules! param {
    ($key:literal, $flag:literal, $label:literal, $domain:expr, $recorded:ident, $help:literal,
     set |$o:ident, $k:ident, $v:ident| $set:expr, get $get:expr) => {
        Param {
            key: $key,
            path: concat!("learner.", $key),
            flag: $flag,
            label: $label,
            help: $help,
            domain: $domain,
            recorded: Recorded::$recorded,
            set: |$o, $k, $v| {
                $set;
                Ok(())
            },
            get: $get,
        }
    };
}

pub(crate) const RULE: Param = param!("rule", "rule", "rule", Domain::Text, Always,
    "Learning rule: self-decay, winner-delta or hebbian",
    set |o, k, v| o.rule = Some(text(k, v)?.parse()?), get Some(|p| Value::Str(p.rule.name().into())));
pub(crate) const ETA: Param = param!("eta", "eta", "η",
    Domain::Number { min: 0.0, closed: false, max: Some((1.0, "eq. 3 overshoots beyond")) }, Always,
    "Learning rate eta (eq. 3)",
    set |o, k, v| o.eta = Some(num(k, v)?), get Some(|p| Value::Num(p.eta)));
pub(crate) const ETA_T: Param = param!("eta_t", "eta-t", "η_t", NONNEG, Always,
    "Competition coefficient eta_t of the double-touching layer (eq. 5)",
    set |o, k, v| o.eta_t = Some(num(k, v)?), get Some(|p| Value::Num(p.eta_t)));
pub(crate) const ETA_O: Param = param!("eta_o", "eta-o", "η_o", NONNEG, Always,
    "Competition coefficient eta_o of the self-occlusion layer (eq. 5)",
    set |o, k, v| o.eta_o = Some(num(k, v)?), get Some(|p| Value::Num(p.eta_o)));
pub(crate) const SIGMA: Param = param!("sigma", "sigma", "σ", POSITIVE, WhenSwept,
    "Anchoring width sigma, sets both sigma_t and sigma_o (eq. 4)",
    set |o, k, v| o.sigma = Some(num(k, v)?), get None);
pub(crate) const SIGMA_T: Param = param!("sigma_t", "sigma-t", "σ_t", POSITIVE, Always,
    "Anchoring width sigma_t of the double-touching layer",
    set |o, k, v| o.sigma_t = Some(num(k, v)?), get Some(|p| Value::Num(p.sigma_t)));
pub(crate) const SIGMA_O: Param = param!("sigma_o", "sigma-o", "σ_o", POSITIVE, Always,
    "Anchoring width sigma_o of the self-occlusion layer",
    set |o, k, v| o.sigma_o = Some(num(k, v)?), get Some(|p| Value::Num(p.sigma_o)));
pub(crate) const NO_OCCLUSION: Param = param!("no_occlusion", "no-occlusion", "no_occlusion", Domain::Text, Always,
    "Touches without a detected occlusion: skip (no update) or decay (row moves by -eta w)",
    set |o, k, v| o.no_occlusion = Some(text(k, v)?.parse()?), get Some(|p| Value::Str(p.no_occlusion.name().into())));
pub(crate) const INIT: Param = param!("init", "init", "init", Domain::Text, Always,
    "Initial weights: zero, or uniform:SCALE for uniform random weights in [0, SCALE) from the run's own init stream",
    set |o, k, v| o.init = Some(text(k, v)?.parse()?), get Some(|p| Value::Str(p.init.label())));
pub(crate) const ADAPT: Param = param!("adapt", "adapt", "adapt", Domain::Text, Always,
    "Adaptive anchoring: none, anneal (sigma shrinks on a fixed schedule), topographic (sigma steered by the weights' ambiguity and continuity) or competitive (topographic's sigma and eta_t, eta_o steered by the same signals, with a margin past the last ambiguity)",
    set |o, k, v| o.adapt = Some(text(k, v)?.parse()?), get Some(|p| Value::Str(p.adapt.name().into())));

/// Every learner parameter, in the order the spec, the flags and the checks take them.
pub(crate) static PARAMS: [Param; 10] = [RULE, ETA, ETA_T, ETA_O, SIGMA, SIGMA_T, SIGMA_O, NO_OCCLUSION, INIT, ADAPT];

/// The anchoring widths, whose squares must be normal floats (see [`check_widths`]).
const WIDTHS: [Param; 2] = [SIGMA_T, SIGMA_O];

/// The paper's §5.1 values: eta = 0.1, eta_t = eta_o = 0.5, sigma = 1.0, self-decay, skipped
/// touches without occlusion, zero initial weights, fixed widths.
pub(crate) const DEFAULT: LearnerParams = LearnerParams {
    rule: Rule::SelfDecay,
    eta: 0.1,
    eta_t: 0.5,
    eta_o: 0.5,
    sigma_t: 1.0,
    sigma_o: 1.0,
    no_occlusion: NoOcclusion::Skip,
    init: Init::Zero,
    adapt: Adapt::None,
};

/// The parameter of `[learner]` key `k`; `key` names it in the error.
pub(crate) fn find(key: &str, k: &str) -> Result<&'static Param> {
    PARAMS.iter().find(|p| p.key == k).ok_or_else(|| {
        let known: Vec<&str> = PARAMS.iter().map(|p| p.key).collect();
        Error::config(key, format!("unknown learner key; known: {}", known.join(", ")))
    })
}

/// The parameter whose path is `path`, if it is one.
pub(crate) fn by_path(path: &str) -> Option<&'static Param> {
    PARAMS.iter().find(|p| p.path == path)
}

impl Param {
    /// Sets this parameter in `o` from `v`, naming `key` (its path, or the grid axis) on error.
    pub(crate) fn set(&self, o: &mut LearnerOptions, key: &str, v: &Value) -> Result<()> {
        (self.set)(o, key, v)
    }

    /// Its value in `p` (`None` for `sigma`, which sets two).
    pub(crate) fn get(&self, p: &LearnerParams) -> Option<Value> {
        self.get.map(|g| g(p))
    }

    pub(crate) fn is_number(&self) -> bool {
        matches!(self.domain, Domain::Number { .. })
    }

    /// Fails unless `v` is within this parameter's bounds; the error names its path.
    pub(crate) fn check(&self, v: f64) -> Result<()> {
        let Domain::Number { min, closed, max } = self.domain else { return Ok(()) };
        if !(v.is_finite() && if closed { v >= min } else { v > min }) {
            let op = if closed { ">=" } else { ">" };
            return Err(Error::config(self.path, format!("must be a finite number {op} {min} (got {v})")));
        }
        match max {
            Some((m, why)) if v > m => Err(Error::config(self.path, format!("must be <= {m} (got {v}); {why}"))),
            _ => Ok(()),
        }
    }

    /// The flag's help: what it does and its default.
    pub(crate) fn help_with_default(&self) -> String {
        let default = match self.get(&DEFAULT) {
            Some(v) => v.to_string(),
            // `sigma`: the two widths it sets.
            None => WIDTHS
                .map(|w| format!("{} = {}", w.key, w.get(&DEFAULT).map_or_else(String::new, |v| v.to_string())))
                .join(", "),
        };
        format!("{} [default: {default}].", self.help)
    }
}

/// Learner options, each optional and already typed; unset ones keep the base's value. The
/// command line (`cli`) and the sweep spec (`spec`) both fill one from [`PARAMS`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct LearnerOptions {
    pub(crate) rule: Option<Rule>,
    pub(crate) eta: Option<f64>,
    pub(crate) eta_t: Option<f64>,
    pub(crate) eta_o: Option<f64>,
    /// Sets both `sigma_t` and `sigma_o`; an explicit `sigma_t` or `sigma_o` wins over it.
    pub(crate) sigma: Option<f64>,
    pub(crate) sigma_t: Option<f64>,
    pub(crate) sigma_o: Option<f64>,
    pub(crate) no_occlusion: Option<NoOcclusion>,
    pub(crate) init: Option<Init>,
    pub(crate) adapt: Option<Adapt>,
}

impl LearnerOptions {
    /// Lays the set options over `base` without validating the result (a grid point sets its
    /// swept values one at a time, and is validated once all are set). `sigma` is checked here,
    /// as it sets two values that [`LearnerParams::validate`] would name instead of it.
    pub(crate) fn overlay(&self, mut p: LearnerParams) -> Result<LearnerParams> {
        fn put<T: Copy>(to: &mut T, v: Option<T>) {
            if let Some(v) = v {
                *to = v;
            }
        }
        put(&mut p.rule, self.rule);
        put(&mut p.eta, self.eta);
        put(&mut p.eta_t, self.eta_t);
        put(&mut p.eta_o, self.eta_o);
        if let Some(v) = self.sigma {
            SIGMA.check(v)?;
            p.sigma_t = v;
            p.sigma_o = v;
        }
        put(&mut p.sigma_t, self.sigma_t);
        put(&mut p.sigma_o, self.sigma_o);
        put(&mut p.no_occlusion, self.no_occlusion);
        put(&mut p.init, self.init);
        put(&mut p.adapt, self.adapt);
        Ok(p)
    }

    /// Lays the set options over `base` and validates the result.
    pub(crate) fn apply(&self, base: LearnerParams) -> Result<LearnerParams> {
        check_widths(self.overlay(base)?.validate()?)
    }
}

/// Fails unless every number of `p` is within its parameter's bounds; the error names the key.
pub(super) fn validate(p: &LearnerParams) -> Result<()> {
    for param in &PARAMS {
        if let Some(Value::Num(v)) = param.get(p) {
            param.check(v)?;
        }
    }
    Ok(())
}

/// Fails unless each anchoring width's square is a normal number: below about 1e-154 it
/// underflows to zero (and above about 1e154 it overflows), and every run would diverge.
pub(crate) fn check_widths(p: LearnerParams) -> Result<LearnerParams> {
    for w in &WIDTHS {
        let Some(Value::Num(s)) = w.get(&p) else { continue };
        if !(s * s).is_normal() {
            return Err(Error::config(
                w.path,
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
        assert_eq!(e.to_string(), "learner.eta: must be <= 1 (got 1.5); eq. 3 overshoots beyond");
        let e = LearnerOptions { eta_t: Some(-0.5), ..Default::default() }.apply(base).unwrap_err();
        assert_eq!(e.to_string(), "learner.eta_t: must be a finite number >= 0 (got -0.5)");
        // overlay alone does not validate.
        assert_eq!(LearnerOptions { eta: Some(1.5), ..Default::default() }.overlay(base).unwrap().eta, 1.5);
    }

    /// Every parameter's path is `learner.<key>` and its flag the key with dashes; each is found
    /// by its key and path; each sets the option it reads back (the defaults are valid).
    #[test]
    fn every_parameter_is_defined_once_and_consistently() {
        for p in &PARAMS {
            assert_eq!(p.path, format!("learner.{}", p.key));
            assert_eq!(p.flag, p.key.replace('_', "-"));
            assert_eq!(find(p.path, p.key).unwrap().path, p.path);
            assert_eq!(by_path(p.path).unwrap().key, p.key);
            assert!(PARAMS.iter().filter(|q| q.key == p.key || q.label == p.label).count() == 1, "{}", p.key);
            if let Some(v) = p.get(&DEFAULT) {
                let mut o = LearnerOptions::default();
                p.set(&mut o, p.path, &v).unwrap();
                assert_eq!(p.get(&o.apply(DEFAULT).unwrap()), Some(v), "{}", p.key);
            }
        }
        assert_eq!(DEFAULT.validate().unwrap(), DEFAULT);
        let e = find("learner.sigmaa", "sigmaa").unwrap_err().to_string();
        assert!(e.starts_with("learner.sigmaa: unknown learner key; known: rule, eta, "), "{e}");
        // A value of the wrong type names the key given.
        let e = ETA.set(&mut LearnerOptions::default(), "grid.learner.eta", &Value::Str("x".into())).unwrap_err();
        assert_eq!(e.to_string(), "grid.learner.eta: expected a number, got \"x\"");
        let e = RULE.set(&mut LearnerOptions::default(), "learner.rule", &Value::Num(1.0)).unwrap_err();
        assert_eq!(e.to_string(), "learner.rule: expected a string, got 1");
        assert_eq!(SIGMA.help_with_default(), format!("{} [default: sigma_t = 1, sigma_o = 1].", SIGMA.help));
        assert_eq!(ETA.help_with_default(), "Learning rate eta (eq. 3) [default: 0.1].");
    }
}
