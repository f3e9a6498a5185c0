//! The three parts of a session (thesis appendix A) and the variables their trials
//! measure: one definition that the plan, scoring, the store, the export and the
//! analysis all read.

use crate::columns::trials;
use serde::{Deserialize, Serialize};

/// How a variable is summarised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    /// Mean with a t interval; compared by Welch's t.
    Mean,
    /// Geometric mean with a t interval on logs; compared by Welch on logs (a ratio).
    LogMean,
    /// A proportion of 0/1 values: binomial intervals and Newcombe at trial level; the
    /// participants' proportions with t intervals and Welch at participant level.
    Rate,
}

/// A measured variable: a column of `trials.csv`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Var {
    AngleError,
    AbsTiltError,
    AbsSlantError,
    TiltError,
    SlantError,
    DepthError,
    TextError,
    Time,
}

/// What a report says of a variable.
#[derive(Clone, Copy, Debug)]
pub struct Variable {
    pub var: Var,
    /// The column of `trials.csv`.
    pub name: &'static str,
    pub scale: Scale,
    /// The axis label of its plot.
    pub label: &'static str,
}

/// Every variable, in the order reports list them (each named by its `trials.csv` column) (and `Var as usize` indexes).
pub const VARIABLES: [Variable; 8] = [
    Variable {
        var: Var::AngleError,
        name: trials::ANGLE_ERROR_DEG.name,
        scale: Scale::Mean,
        label: "angular error (°)",
    },
    Variable {
        var: Var::AbsTiltError,
        name: trials::ABS_TILT_ERROR_DEG.name,
        scale: Scale::Mean,
        label: "absolute tilt error (°)",
    },
    Variable {
        var: Var::AbsSlantError,
        name: trials::ABS_SLANT_ERROR_DEG.name,
        scale: Scale::Mean,
        label: "absolute slant error (°)",
    },
    Variable {
        var: Var::TiltError,
        name: trials::TILT_ERROR_DEG.name,
        scale: Scale::Mean,
        label: "tilt error, true − set (°)",
    },
    Variable {
        var: Var::SlantError,
        name: trials::SLANT_ERROR_DEG.name,
        scale: Scale::Mean,
        label: "slant error, true − set (°)",
    },
    Variable {
        var: Var::DepthError,
        name: trials::DEPTH_ERROR.name,
        scale: Scale::Rate,
        label: "depth error rate",
    },
    Variable {
        var: Var::TextError,
        name: trials::TEXT_ERROR.name,
        scale: Scale::Rate,
        label: "text error rate",
    },
    Variable {
        var: Var::Time,
        name: trials::TIME_MS.name,
        scale: Scale::LogMean,
        label: "completion time (ms, geometric mean)",
    },
];

impl Var {
    pub const ALL: [Var; 8] = [
        Var::AngleError,
        Var::AbsTiltError,
        Var::AbsSlantError,
        Var::TiltError,
        Var::SlantError,
        Var::DepthError,
        Var::TextError,
        Var::Time,
    ];

    /// Its place in [`VARIABLES`] and in an observation's values.
    pub fn index(self) -> usize {
        self as usize
    }

    pub fn info(self) -> &'static Variable {
        &VARIABLES[self.index()]
    }

    pub fn name(self) -> &'static str {
        self.info().name
    }

    pub fn scale(self) -> Scale {
        self.info().scale
    }

    pub fn by_name(name: &str) -> Option<Var> {
        VARIABLES.iter().find(|v| v.name == name).map(|v| v.var)
    }
}

/// A part of the session: its trials' kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Part {
    Shape,
    Depth,
    Text,
}

impl Part {
    /// In session order (and the order reports list them).
    pub const ALL: [Part; 3] = [Part::Shape, Part::Depth, Part::Text];

    pub fn as_str(self) -> &'static str {
        match self {
            Part::Shape => "shape",
            Part::Depth => "depth",
            Part::Text => "text",
        }
    }

    pub fn parse(s: &str) -> Option<Part> {
        Part::ALL.into_iter().find(|p| p.as_str() == s)
    }

    /// Its place in [`Part::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The variables its trials have (every part is timed).
    pub fn variables(self) -> &'static [Var] {
        match self {
            Part::Shape => &[
                Var::AngleError,
                Var::AbsTiltError,
                Var::AbsSlantError,
                Var::TiltError,
                Var::SlantError,
                Var::Time,
            ],
            Part::Depth => &[Var::DepthError, Var::Time],
            Part::Text => &[Var::TextError, Var::Time],
        }
    }

    /// The variable its accuracy is read from (lower is better): what the accuracy
    /// against time charts put on their vertical axis.
    pub fn accuracy(self) -> Var {
        match self {
            Part::Shape => Var::AngleError,
            Part::Depth => Var::DepthError,
            Part::Text => Var::TextError,
        }
    }
}

/// A variable is written as its column of `trials.csv`, in reports and their JSON.
impl Serialize for Var {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl std::fmt::Display for Var {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

impl std::fmt::Display for Part {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_and_variables_agree_with_their_tables() {
        for (i, v) in VARIABLES.iter().enumerate() {
            assert_eq!(v.var.index(), i);
            assert_eq!(Var::by_name(v.name), Some(v.var));
            assert_eq!(Var::ALL[i], v.var);
        }
        assert_eq!(Var::by_name("nope"), None);
        for p in Part::ALL {
            assert_eq!(Part::parse(p.as_str()), Some(p));
            assert_eq!(Part::ALL[p.index()], p);
            assert!(p.variables().contains(&p.accuracy()));
            assert!(p.variables().contains(&Var::Time));
        }
        assert_eq!(Part::parse("colour"), None);
        // Every variable belongs to some part.
        for v in Var::ALL {
            assert!(Part::ALL.iter().any(|p| p.variables().contains(&v)), "{v:?}");
        }
    }
}
