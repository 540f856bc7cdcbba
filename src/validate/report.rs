//! The comparison's result: one line per quantity (how many were compared, how many agree, how
//! many were exempted as near ties, the largest difference) for a person or, as JSON, a script.

use serde::Serialize;
use std::fmt;

/// One compared quantity.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Quantity {
    /// What is compared (`culled set`, `n_i`, ...).
    pub name: String,
    /// Items compared (instances, vertices, pixels).
    pub compared: u64,
    /// Items that agree within the tolerance.
    pub agree: u64,
    /// Disagreeing items exempted as near ties.
    pub exempt: u64,
    /// The largest difference seen (in `unit`), over all items compared.
    pub largest: f64,
    /// What `largest` measures.
    pub unit: String,
    /// The tolerance, in words.
    pub tolerance: String,
    /// Whether the quantity passes.
    pub ok: bool,
    /// The first few disagreements, for a person to look at.
    pub examples: Vec<String>,
}

impl Quantity {
    /// A quantity with nothing compared yet.
    pub fn new(name: &str, unit: &str, tolerance: &str) -> Self {
        Quantity {
            name: name.into(),
            unit: unit.into(),
            tolerance: tolerance.into(),
            ok: true,
            ..Quantity::default()
        }
    }

    /// Records one item: `agree`, `exempt` (a near tie; ignored when it agrees), its difference.
    pub fn record(
        &mut self,
        agree: bool,
        exempt: bool,
        diff: f64,
        example: impl FnOnce() -> String,
    ) {
        self.compared += 1;
        if diff.is_nan() || diff > self.largest {
            self.largest = if diff.is_nan() { f64::INFINITY } else { diff };
        }
        if agree {
            self.agree += 1;
        } else if exempt {
            self.exempt += 1;
        } else {
            self.ok = false;
            if self.examples.len() < 5 {
                self.examples.push(example());
            }
        }
    }
}

/// The comparison of one frame drawn by two backends.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Report {
    /// The first backend (the reference side).
    pub a: String,
    /// The second backend.
    pub b: String,
    /// Instances in the scene.
    pub instances: usize,
    /// Decisions taken (cull decisions plus level decisions) that a near tie could touch.
    pub decisions: u64,
    /// Near ties exempted, culling and levels together.
    pub near_ties: u64,
    /// One entry per quantity.
    pub quantities: Vec<Quantity>,
    /// A line per side whose frame was clamped to its capacities (empty when both frames are
    /// whole): the comparison then covers only the entries both sides have, and no images.
    pub clamped: Vec<String>,
    /// Whether every quantity passes.
    pub ok: bool,
}

impl Report {
    /// Near ties as a fraction of the decisions (0 with no decision).
    pub fn near_tie_fraction(&self) -> f64 {
        if self.decisions == 0 {
            0.0
        } else {
            self.near_ties as f64 / self.decisions as f64
        }
    }

    /// The quantity called `name`.
    pub fn quantity(&self, name: &str) -> Option<&Quantity> {
        self.quantities.iter().find(|q| q.name == name)
    }

    /// The names of the failing quantities.
    pub fn failures(&self) -> Vec<&str> {
        self.quantities
            .iter()
            .filter(|q| !q.ok)
            .map(|q| q.name.as_str())
            .collect()
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "comparing {}", self.a)?;
        writeln!(f, "     with {}", self.b)?;
        writeln!(f, "{} instances", self.instances)?;
        writeln!(
            f,
            "{:<22} {:>10} {:>10} {:>7} {:>14}  {:<10} tolerance",
            "quantity", "compared", "agree", "exempt", "largest diff", "unit"
        )?;
        for q in &self.quantities {
            writeln!(
                f,
                "{:<22} {:>10} {:>10} {:>7} {:>14.4e}  {:<10} {}  {}",
                q.name,
                q.compared,
                q.agree,
                q.exempt,
                q.largest,
                q.unit,
                q.tolerance,
                if q.ok { "ok" } else { "DISAGREE" }
            )?;
            for e in &q.examples {
                writeln!(f, "    {e}")?;
            }
        }
        for c in &self.clamped {
            writeln!(f, "CLAMPED: {c}")?;
        }
        writeln!(
            f,
            "near ties exempted: {} of {} decisions ({:.4}%)",
            self.near_ties,
            self.decisions,
            100.0 * self.near_tie_fraction()
        )?;
        write!(
            f,
            "{}",
            if self.ok && !self.clamped.is_empty() {
                "the backends agree on what both drew (a frame was clamped: partial comparison)"
            } else if self.ok {
                "the backends agree"
            } else {
                "the backends DISAGREE"
            }
        )
    }
}
