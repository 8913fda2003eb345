//! Named, documented geometry parameters shared by the bodies: a parameter list with defaults
//! and the `KEY=VALUE` override mechanism used by `--set` and by sweep specs.

use crate::error::{Error, Result};

/// One geometry parameter: its name, default value, unit and meaning.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ParamDef {
    pub(crate) name: &'static str,
    pub(crate) default: f64,
    pub(crate) unit: &'static str,
    pub(crate) doc: &'static str,
    /// Smallest allowed value (inclusive when `min_inclusive`).
    pub(crate) min: f64,
    pub(crate) min_inclusive: bool,
    /// Largest allowed value, inclusive (`f64::INFINITY`: none).
    pub(crate) max: f64,
}

/// A [`ParamDef`], for the bodies' parameter lists.
pub(crate) const fn param(
    name: &'static str,
    default: f64,
    unit: &'static str,
    doc: &'static str,
    min: f64,
    min_inclusive: bool,
) -> ParamDef {
    ParamDef { name, default, unit, doc, min, min_inclusive, max: f64::INFINITY }
}

/// A probability parameter: default 0, allowed in `[0, 1]`.
pub(crate) const fn rate(name: &'static str, doc: &'static str) -> ParamDef {
    ParamDef { name, default: 0.0, unit: "prob", doc, min: 0.0, min_inclusive: true, max: 1.0 }
}

/// A concrete set of values for a body's parameter list.
#[derive(Debug, Clone)]
pub(crate) struct ParamValues {
    defs: &'static [ParamDef],
    values: Vec<f64>,
}

impl PartialEq for ParamValues {
    fn eq(&self, other: &Self) -> bool {
        std::ptr::eq(self.defs, other.defs) && self.values == other.values
    }
}

impl ParamValues {
    pub(crate) fn defaults(defs: &'static [ParamDef]) -> Self {
        Self { defs, values: defs.iter().map(|d| d.default).collect() }
    }

    pub(crate) fn defs(&self) -> &'static [ParamDef] {
        self.defs
    }

    /// The value of parameter `name`; an error (naming `body.<name>` and the known ones) if
    /// this body has none of that name.
    pub(crate) fn get(&self, name: &str) -> Result<f64> {
        match self.index(name) {
            Some(k) => Ok(self.values[k]),
            None => Err(self.unknown(name)),
        }
    }

    fn unknown(&self, name: &str) -> Error {
        let known: Vec<&str> = self.defs.iter().map(|d| d.name).collect();
        Error::config(format!("body.{name}"), format!("not a parameter of this body; known: {}", known.join(", ")))
    }

    fn index(&self, name: &str) -> Option<usize> {
        self.defs.iter().position(|d| d.name == name)
    }

    /// Sets one parameter, checking the name and the range.
    pub(crate) fn set(&mut self, body: &str, name: &str, value: f64) -> Result<()> {
        let Some(k) = self.index(name) else {
            let known: Vec<&str> = self.defs.iter().map(|d| d.name).collect();
            return Err(Error::config(
                format!("body.{name}"),
                format!("unknown parameter for body {body}; known: {}", known.join(", ")),
            ));
        };
        let d = &self.defs[k];
        if d.max.is_finite() && !(value >= d.min && value <= d.max) {
            return Err(Error::config(
                format!("body.{name}"),
                format!("must be a number in [{}, {}] (got {value})", d.min, d.max),
            ));
        }
        let ok = value.is_finite() && if d.min_inclusive { value >= d.min } else { value > d.min };
        if !ok {
            let op = if d.min_inclusive { ">=" } else { ">" };
            return Err(Error::config(
                format!("body.{name}"),
                format!("must be finite and {op} {} {} (got {value})", d.min, d.unit),
            ));
        }
        self.values[k] = value;
        Ok(())
    }

    /// Iterates `(name, value)` in definition order.
    pub(crate) fn iter(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
        self.defs.iter().zip(&self.values).map(|(d, v)| (d.name, *v))
    }
}

/// Parses one `KEY=VALUE` override.
pub(crate) fn parse_assignment(s: &str) -> Result<(String, String)> {
    match s.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() => Ok((k.trim().to_string(), v.trim().to_string())),
        _ => Err(Error::config(
            "--set",
            format!("expected KEY=VALUE, got {s:?} (for example --set camera_distance=0.6)"),
        )),
    }
}
