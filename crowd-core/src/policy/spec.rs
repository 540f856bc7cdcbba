//! The command-line form of a policy (DESIGN.md "Interfaces"): `screen:PIXELS` (the default,
//! `screen:1`; plain `screen` means that too), `paper:N:ALPHA`, `fixed:RATIO`, `full`.

use super::{fixed::Fixed, paper::Paper, screen::Screen, LodPolicy};
use std::fmt;
use std::str::FromStr;

/// A policy and its parameters, without a budget.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PolicySpec {
    /// Fewest vertices whose error projects to at most `pixels`.
    Screen {
        /// Largest projected error, pixels (finite, >= 0).
        pixels: f32,
    },
    /// The paper's budget formula.
    Paper {
        /// Vertex budget N (> 0).
        n: u64,
        /// Exponent alpha (finite, > 1).
        alpha: f32,
    },
    /// A fixed fraction of each character's triangles.
    Fixed {
        /// The fraction, in [0, 1].
        ratio: f32,
    },
    /// Every instance at full detail.
    Full,
}

impl Default for PolicySpec {
    fn default() -> Self {
        PolicySpec::Screen { pixels: 1.0 }
    }
}

/// A policy string that does not parse, with the reason.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("LOD policy {text:?}: {why} (expected screen:PIXELS, paper:N:ALPHA, fixed:RATIO or full)")]
pub struct PolicyParseError {
    /// The text given.
    pub text: String,
    /// What is wrong with it.
    pub why: String,
}

impl PolicySpec {
    /// The policy with an optional frame vertex budget.
    pub fn build(self, budget: Option<u64>) -> Box<dyn LodPolicy> {
        match self {
            PolicySpec::Screen { pixels } => Box::new(Screen { pixels, budget }),
            PolicySpec::Paper { n, alpha } => Box::new(Paper { n, alpha, budget }),
            PolicySpec::Fixed { ratio } => Box::new(Fixed {
                ratio,
                full: false,
                budget,
            }),
            PolicySpec::Full => Box::new(Fixed {
                ratio: 1.0,
                full: true,
                budget,
            }),
        }
    }
}

impl fmt::Display for PolicySpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PolicySpec::Screen { pixels } => write!(f, "screen:{pixels}"),
            PolicySpec::Paper { n, alpha } => write!(f, "paper:{n}:{alpha}"),
            PolicySpec::Fixed { ratio } => write!(f, "fixed:{ratio}"),
            PolicySpec::Full => write!(f, "full"),
        }
    }
}

impl FromStr for PolicySpec {
    type Err = PolicyParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |why: &str| PolicyParseError {
            text: s.to_string(),
            why: why.to_string(),
        };
        let parts: Vec<&str> = s.trim().split(':').collect();
        let float = |t: &str, what: &str| -> Result<f32, PolicyParseError> {
            t.trim()
                .parse::<f32>()
                .map_err(|_| err(&format!("{what} {t:?} is not a number")))
        };
        match parts.as_slice() {
            ["full"] => Ok(PolicySpec::Full),
            ["screen"] => Ok(PolicySpec::default()),
            ["screen", p] => {
                let pixels = float(p, "pixel threshold")?;
                if !(pixels.is_finite() && pixels >= 0.0) {
                    return Err(err("the pixel threshold must be finite and >= 0"));
                }
                Ok(PolicySpec::Screen { pixels })
            }
            ["fixed", r] => {
                let ratio = float(r, "ratio")?;
                if !(0.0..=1.0).contains(&ratio) {
                    return Err(err("the ratio must lie in [0, 1]"));
                }
                Ok(PolicySpec::Fixed { ratio })
            }
            ["paper", n, a] => {
                let n: u64 = n
                    .trim()
                    .parse()
                    .map_err(|_| err(&format!("budget {n:?} is not a whole number")))?;
                if n == 0 {
                    return Err(err("the budget must be > 0"));
                }
                let alpha = float(a, "alpha")?;
                if !(alpha.is_finite() && alpha > 1.0) {
                    return Err(err("alpha must be finite and > 1 (beta = alpha - 1 > 0)"));
                }
                Ok(PolicySpec::Paper { n, alpha })
            }
            _ => Err(err("unknown form")),
        }
    }
}

impl serde::Serialize for PolicySpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for PolicySpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_form_and_round_trips() {
        for s in [
            "screen:1",
            "screen:0.5",
            "paper:5000000:3",
            "fixed:0.25",
            "full",
        ] {
            let p: PolicySpec = s.parse().unwrap();
            assert_eq!(p.to_string(), s);
            assert_eq!(p.to_string().parse::<PolicySpec>().unwrap(), p);
        }
        assert_eq!(
            "screen".parse::<PolicySpec>().unwrap(),
            PolicySpec::default()
        );
    }

    #[test]
    fn rejects_bad_forms_with_a_reason() {
        for s in [
            "",
            "screen:-1",
            "screen:nan",
            "paper:0:3",
            "paper:10:1",
            "fixed:2",
            "best",
            "paper:10",
        ] {
            let e = s.parse::<PolicySpec>().unwrap_err();
            assert!(e.to_string().contains("expected"), "{e}");
        }
    }
}
