//! The opacity expression of a scene: cues combined by fuzzy operators as a tree
//! (thesis 2.4: "combine distance with shape by probabilistic sum, then the result with
//! importance by the maximum").
//!
//! Written in the spec either as JSON —
//! `{"op": "max", "args": [{"op": "probsum", "args": [{"cue": "curvature", "sP": 0.25}, {"cue": "fog", "dP": 25}]}, "importance"]}` —
//! or as the same tree in a string: `"max(probsum(curvature(sP=0.25), fog(dP=25)), importance)"`.
//! Both parse to [`OpacityExpr`], which serialises back to the JSON form.

use serde::de::{self, Deserializer};
use serde::{Deserialize, Serialize, Serializer};
use serde_json::{Map, Value, json};

use super::ops::Op;

/// Why an opacity expression was refused, with the dotted path of the offending part in
/// the spec (`method.opacity.args[1].sP: must be in [0, 100], got -1`). It reaches the
/// user through serde's error, so its text is the whole interface.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct ExprError(String);

impl From<String> for ExprError {
    fn from(message: String) -> ExprError {
        ExprError(message)
    }
}

/// A cue with its parameters. Shape cues are raised to the shape power sP; depth cues
/// are scaled by the distance power dP (see `cues.rs` for the formulas).
#[derive(Clone, Debug, PartialEq)]
pub enum Cue {
    /// The mesh's opacity (`material.opacity` / `meshes.<name>.opacity`).
    Base,
    /// The mesh's importance.
    Importance,
    /// Eq. 2.7 + 2.8 by probabilistic sum, then `^sP`.
    Curvature { s_power: f64, depth_gain: f64 },
    /// Eq. 2.6 with the key light, then `^sP`.
    Light { s_power: f64 },
    /// Listing 2.3 with the three-point rig, then `^sP`.
    ThreePoint { s_power: f64 },
    /// Eq. 2.1, linear, clamped.
    Distance { d_power: f64 },
    /// Eq. 2.3, exponential fog.
    Fog { d_power: f64 },
    /// Eq. 2.9–2.10, with the mesh's importance and the key light.
    Bruckner { d_power: f64, s_power: f64 },
}

#[derive(Clone, Debug, PartialEq)]
pub enum OpacityExpr {
    Constant(f64),
    Cue(Cue),
    Op {
        op: Op,
        args: Vec<OpacityExpr>,
        /// `weighted` only: one non-negative weight per argument.
        weights: Vec<f64>,
        /// `dubois_prade` only: α in [0, 1].
        alpha: f64,
    },
}

/// Largest number of nodes in an expression.
pub const MAX_NODES: usize = 32;
/// Largest number of parameters (constants, cue parameters, weights, alphas) in an
/// expression: they live in a fixed uniform array of the shade pass.
pub const MAX_PARAMS: usize = 64;

impl Cue {
    pub fn name(&self) -> &'static str {
        match self {
            Cue::Base => "base",
            Cue::Importance => "importance",
            Cue::Curvature { .. } => "curvature",
            Cue::Light { .. } => "light",
            Cue::ThreePoint { .. } => "three_point",
            Cue::Distance { .. } => "distance",
            Cue::Fog { .. } => "fog",
            Cue::Bruckner { .. } => "bruckner",
        }
    }

    /// Default parameters by name: the thesis's figures where its units are ours
    /// (sP = 0.25 in fig. 4.8; Bruckner dP = 2, sP = 2.5 in fig. 4.6). The fog's dP is
    /// 5, not the 25 of fig. 4.8: our distances are fractions of the depth range (about
    /// the model's diameter), and dP = 25 makes every shell thicker than a tenth of it
    /// opaque (docs/effects.md).
    pub fn by_name(name: &str) -> Option<Cue> {
        Some(match name {
            "base" => Cue::Base,
            "importance" => Cue::Importance,
            "curvature" => Cue::Curvature {
                s_power: 0.25,
                depth_gain: 10.0,
            },
            "light" => Cue::Light { s_power: 1.0 },
            "three_point" => Cue::ThreePoint { s_power: 1.0 },
            "distance" => Cue::Distance { d_power: 1.0 },
            "fog" => Cue::Fog { d_power: 5.0 },
            "bruckner" => Cue::Bruckner {
                d_power: 2.0,
                s_power: 2.5,
            },
            _ => return None,
        })
    }

    pub const NAMES: [&'static str; 8] = [
        "base",
        "importance",
        "curvature",
        "light",
        "three_point",
        "distance",
        "fog",
        "bruckner",
    ];

    /// (name in the spec, value, allowed range) of each parameter.
    pub fn params(&self) -> Vec<(&'static str, f64, (f64, f64))> {
        const SP: (f64, f64) = (0.0, 100.0);
        const DP: (f64, f64) = (0.0, 1000.0);
        match *self {
            Cue::Base | Cue::Importance => vec![],
            Cue::Curvature { s_power, depth_gain } => {
                vec![("sP", s_power, SP), ("depth_gain", depth_gain, (0.0, 1000.0))]
            }
            Cue::Light { s_power } | Cue::ThreePoint { s_power } => vec![("sP", s_power, SP)],
            Cue::Distance { d_power } | Cue::Fog { d_power } => vec![("dP", d_power, DP)],
            Cue::Bruckner { d_power, s_power } => vec![("dP", d_power, DP), ("sP", s_power, SP)],
        }
    }

    fn set(&mut self, key: &str, v: f64) -> bool {
        match (self, key) {
            (Cue::Curvature { s_power, .. }, "sP")
            | (Cue::Light { s_power }, "sP")
            | (Cue::ThreePoint { s_power }, "sP")
            | (Cue::Bruckner { s_power, .. }, "sP") => *s_power = v,
            (Cue::Curvature { depth_gain, .. }, "depth_gain") => *depth_gain = v,
            (Cue::Distance { d_power }, "dP")
            | (Cue::Fog { d_power }, "dP")
            | (Cue::Bruckner { d_power, .. }, "dP") => *d_power = v,
            _ => return false,
        }
        true
    }
}

impl OpacityExpr {
    pub fn base() -> OpacityExpr {
        OpacityExpr::Cue(Cue::Base)
    }

    /// Every cue of the tree, depth first.
    pub fn cues(&self) -> Vec<&Cue> {
        let mut out = Vec::new();
        fn walk<'a>(e: &'a OpacityExpr, out: &mut Vec<&'a Cue>) {
            match e {
                OpacityExpr::Constant(_) => {}
                OpacityExpr::Cue(c) => out.push(c),
                OpacityExpr::Op { args, .. } => args.iter().for_each(|a| walk(a, out)),
            }
        }
        walk(self, &mut out);
        out
    }

    /// Parameters the expression stores (the shader reads each from a uniform slot).
    pub fn param_count(&self) -> usize {
        match self {
            OpacityExpr::Constant(_) => 1,
            OpacityExpr::Cue(c) => c.params().len(),
            OpacityExpr::Op { op, args, .. } => {
                let own = match op {
                    Op::Weighted => args.len(),
                    Op::DuboisPrade => 1,
                    _ => 0,
                };
                own + args.iter().map(OpacityExpr::param_count).sum::<usize>()
            }
        }
    }

    pub fn node_count(&self) -> usize {
        match self {
            OpacityExpr::Op { args, .. } => 1 + args.iter().map(OpacityExpr::node_count).sum::<usize>(),
            _ => 1,
        }
    }

    /// The tree as JSON (what the manifest records).
    pub fn to_json(&self) -> Value {
        match self {
            OpacityExpr::Constant(v) => json!(v),
            OpacityExpr::Cue(c) => {
                let mut m = Map::new();
                m.insert("cue".into(), json!(c.name()));
                for (k, v, _) in c.params() {
                    m.insert(k.into(), json!(v));
                }
                Value::Object(m)
            }
            OpacityExpr::Op {
                op,
                args,
                weights,
                alpha,
            } => {
                let mut m = Map::new();
                m.insert("op".into(), json!(op.name()));
                m.insert(
                    "args".into(),
                    Value::Array(args.iter().map(OpacityExpr::to_json).collect()),
                );
                if *op == Op::Weighted {
                    m.insert("weights".into(), json!(weights));
                }
                if *op == Op::DuboisPrade {
                    m.insert("alpha".into(), json!(alpha));
                }
                Value::Object(m)
            }
        }
    }

    /// The tree in the string syntax, every parameter written out (what the gallery
    /// prints under a card). `from_json` of the text gives the same tree back: Rust
    /// prints the shortest decimal that reads back to the same `f64`.
    pub fn to_text(&self) -> String {
        let list = |items: &[f64]| items.iter().map(f64::to_string).collect::<Vec<_>>().join(", ");
        match self {
            OpacityExpr::Constant(v) => v.to_string(),
            OpacityExpr::Cue(c) => {
                let params = c.params();
                if params.is_empty() {
                    c.name().to_string()
                } else {
                    let kv: Vec<String> = params.iter().map(|(k, v, _)| format!("{k}={v}")).collect();
                    format!("{}({})", c.name(), kv.join(", "))
                }
            }
            OpacityExpr::Op {
                op,
                args,
                weights,
                alpha,
            } => {
                let mut parts: Vec<String> = args.iter().map(OpacityExpr::to_text).collect();
                if *op == Op::Weighted {
                    parts.push(format!("weights=[{}]", list(weights)));
                }
                if *op == Op::DuboisPrade {
                    parts.push(format!("alpha={alpha}"));
                }
                format!("{}({})", op.name(), parts.join(", "))
            }
        }
    }

    /// Parses the JSON form (or a string in the expression syntax); `path` is used in
    /// error messages.
    pub fn from_json(v: &Value, path: &str) -> Result<OpacityExpr, ExprError> {
        let e = parse_value(v, path)?;
        if e.node_count() > MAX_NODES {
            return Err(ExprError::from(format!(
                "{path}: at most {MAX_NODES} nodes, got {}",
                e.node_count()
            )));
        }
        if e.param_count() > MAX_PARAMS {
            return Err(ExprError::from(format!(
                "{path}: at most {MAX_PARAMS} parameters (constants, cue parameters, weights), got {}",
                e.param_count()
            )));
        }
        Ok(e)
    }
}

fn op_by_name(name: &str) -> Option<Op> {
    Op::ALL.iter().copied().find(|o| o.name() == name)
}

fn check_range(path: &str, key: &str, v: f64, (lo, hi): (f64, f64)) -> Result<(), ExprError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ExprError::from(format!(
            "{path}.{key}: must be in [{lo}, {hi}], got {v}"
        )))
    }
}

fn make_cue(name: &str, params: &[(String, f64)], path: &str) -> Result<Cue, ExprError> {
    let mut cue =
        Cue::by_name(name).ok_or_else(|| format!("{path}: unknown cue {name:?} (cues: {})", Cue::NAMES.join(", ")))?;
    for (k, v) in params {
        if !cue.set(k, *v) {
            let known: Vec<&str> = cue.params().iter().map(|p| p.0).collect();
            return Err(ExprError::from(format!(
                "{path}: cue {name:?} has no parameter {k:?} (it has: {})",
                if known.is_empty() {
                    "none".to_string()
                } else {
                    known.join(", ")
                }
            )));
        }
    }
    for (k, v, range) in cue.params() {
        check_range(path, k, v, range)?;
    }
    Ok(cue)
}

fn make_op(
    name: &str,
    args: Vec<OpacityExpr>,
    weights: Option<Vec<f64>>,
    alpha: Option<f64>,
    path: &str,
) -> Result<OpacityExpr, ExprError> {
    let op = op_by_name(name).ok_or_else(|| {
        let names: Vec<&str> = Op::ALL.iter().map(|o| o.name()).collect();
        format!("{path}: unknown operator {name:?} (operators: {})", names.join(", "))
    })?;
    let min_args = if op == Op::DuboisPrade { 2 } else { 1 };
    if args.len() < min_args || (op == Op::DuboisPrade && args.len() != 2) {
        return Err(ExprError::from(format!(
            "{path}: {name} takes {} arguments, got {}",
            if op == Op::DuboisPrade {
                "exactly 2"
            } else {
                "at least 1"
            },
            args.len()
        )));
    }
    if op != Op::Weighted && weights.is_some() {
        return Err(ExprError::from(format!("{path}: only \"weighted\" takes weights")));
    }
    if op != Op::DuboisPrade && alpha.is_some() {
        return Err(ExprError::from(format!("{path}: only \"dubois_prade\" takes alpha")));
    }
    let weights = if op == Op::Weighted {
        let w = weights.unwrap_or_else(|| vec![1.0; args.len()]);
        if w.len() != args.len() {
            return Err(ExprError::from(format!(
                "{path}.weights: one weight per argument ({}), got {}",
                args.len(),
                w.len()
            )));
        }
        for (i, v) in w.iter().enumerate() {
            // 0, or in [1e-6, 1e6]: smaller weights would be f32 denormals on the GPU,
            // which some drivers flush to zero.
            if *v != 0.0 {
                check_range(path, &format!("weights[{i}]"), *v, (1e-6, 1e6))?;
            }
        }
        w
    } else {
        Vec::new()
    };
    let alpha = alpha.unwrap_or(0.5);
    if op == Op::DuboisPrade {
        check_range(path, "alpha", alpha, (0.0, 1.0))?;
    }
    Ok(OpacityExpr::Op {
        op,
        args,
        weights,
        alpha,
    })
}

fn parse_value(v: &Value, path: &str) -> Result<OpacityExpr, ExprError> {
    match v {
        Value::Number(n) => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            check_range(path, "value", x, (0.0, 1.0))
                .map_err(|_| format!("{path}: a constant must be in [0, 1], got {x}"))?;
            Ok(OpacityExpr::Constant(x))
        }
        Value::String(s) => parse_text(s, path),
        Value::Object(m) => {
            if let Some(cue) = m.get("cue") {
                let name = cue.as_str().ok_or_else(|| format!("{path}.cue: must be a cue name"))?;
                let mut params = Vec::new();
                for (k, v) in m {
                    if k == "cue" {
                        continue;
                    }
                    let x = v.as_f64().ok_or_else(|| format!("{path}.{k}: must be a number"))?;
                    params.push((k.clone(), x));
                }
                Ok(OpacityExpr::Cue(make_cue(name, &params, path)?))
            } else if let Some(op) = m.get("op") {
                let name = op
                    .as_str()
                    .ok_or_else(|| format!("{path}.op: must be an operator name"))?;
                for k in m.keys() {
                    if !["op", "args", "weights", "alpha"].contains(&k.as_str()) {
                        return Err(ExprError::from(format!(
                            "{path}: unknown field `{k}` (an operator has op, args, weights, alpha)"
                        )));
                    }
                }
                let args = m
                    .get("args")
                    .and_then(Value::as_array)
                    .ok_or_else(|| format!("{path}.args: must be an array of expressions"))?
                    .iter()
                    .enumerate()
                    .map(|(i, a)| parse_value(a, &format!("{path}.args[{i}]")))
                    .collect::<Result<Vec<_>, _>>()?;
                let weights = match m.get("weights") {
                    None => None,
                    Some(w) => Some(
                        w.as_array()
                            .ok_or_else(|| format!("{path}.weights: must be an array of numbers"))?
                            .iter()
                            .map(|x| x.as_f64().ok_or_else(|| format!("{path}.weights: must be numbers")))
                            .collect::<Result<Vec<_>, _>>()?,
                    ),
                };
                let alpha = match m.get("alpha") {
                    None => None,
                    Some(a) => Some(a.as_f64().ok_or_else(|| format!("{path}.alpha: must be a number"))?),
                };
                make_op(name, args, weights, alpha, path)
            } else {
                Err(ExprError::from(format!(
                    "{path}: an expression object needs \"cue\" or \"op\""
                )))
            }
        }
        _ => Err(ExprError::from(format!(
            "{path}: an opacity expression is a number in [0, 1], a cue name, an expression string, or an object with \"cue\" or \"op\""
        ))),
    }
}

/// Recursive-descent parser of the string syntax:
/// `expr := number | name | name "(" [item ("," item)*] ")"`,
/// `item := expr | key "=" number | "weights" "=" "[" number ("," number)* "]"`.
struct Parser<'a> {
    s: &'a [u8],
    i: usize,
    path: &'a str,
}

impl Parser<'_> {
    fn err(&self, msg: &str) -> ExprError {
        ExprError(format!(
            "{}: {msg} at character {} of the expression",
            self.path,
            self.i + 1
        ))
    }
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }
    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.s.get(self.i).copied()
    }
    fn eat(&mut self, c: u8) -> bool {
        if self.peek() == Some(c) {
            self.i += 1;
            true
        } else {
            false
        }
    }
    fn ident(&mut self) -> Option<String> {
        self.ws();
        let start = self.i;
        while self.i < self.s.len() && (self.s[self.i].is_ascii_alphanumeric() || self.s[self.i] == b'_') {
            self.i += 1;
        }
        (self.i > start && !self.s[start].is_ascii_digit())
            .then(|| String::from_utf8_lossy(&self.s[start..self.i]).into_owned())
            .or_else(|| {
                self.i = start;
                None
            })
    }
    fn number(&mut self) -> Result<f64, ExprError> {
        self.ws();
        let start = self.i;
        while self.i < self.s.len() && (self.s[self.i].is_ascii_digit() || b".eE+-".contains(&self.s[self.i])) {
            self.i += 1;
        }
        std::str::from_utf8(&self.s[start..self.i])
            .ok()
            .and_then(|t| t.parse::<f64>().ok())
            .ok_or_else(|| {
                self.i = start;
                self.err("expected a number")
            })
    }
    fn expr(&mut self, depth: usize) -> Result<OpacityExpr, ExprError> {
        if depth > MAX_NODES {
            return Err(self.err("expression nested too deeply"));
        }
        let Some(name) = self.ident() else {
            let x = self.number()?;
            return parse_value(&json!(x), self.path);
        };
        if !self.eat(b'(') {
            return Ok(OpacityExpr::Cue(make_cue(&name, &[], self.path)?));
        }
        let mut args = Vec::new();
        let mut params = Vec::new();
        let mut weights = None;
        if !self.eat(b')') {
            loop {
                let save = self.i;
                match self.ident() {
                    Some(key) if self.eat(b'=') => {
                        if key == "weights" {
                            if !self.eat(b'[') {
                                return Err(self.err("expected [ after weights="));
                            }
                            let mut w = vec![self.number()?];
                            while self.eat(b',') {
                                w.push(self.number()?);
                            }
                            if !self.eat(b']') {
                                return Err(self.err("expected ]"));
                            }
                            weights = Some(w);
                        } else {
                            params.push((key, self.number()?));
                        }
                    }
                    _ => {
                        self.i = save;
                        args.push(self.expr(depth + 1)?);
                    }
                }
                if self.eat(b')') {
                    break;
                }
                if !self.eat(b',') {
                    return Err(self.err("expected , or )"));
                }
            }
        }
        if op_by_name(&name).is_some() {
            let mut alpha = None;
            for (k, v) in params {
                if k == "alpha" {
                    alpha = Some(v);
                } else {
                    return Err(ExprError::from(format!(
                        "{}: operator {name:?} has no parameter {k:?}",
                        self.path
                    )));
                }
            }
            make_op(&name, args, weights, alpha, self.path)
        } else if Cue::by_name(&name).is_none() {
            let ops: Vec<&str> = Op::ALL.iter().map(|o| o.name()).collect();
            Err(ExprError::from(format!(
                "{}: unknown cue or operator {name:?} (cues: {}; operators: {})",
                self.path,
                Cue::NAMES.join(", "),
                ops.join(", ")
            )))
        } else {
            if !args.is_empty() || weights.is_some() {
                return Err(ExprError::from(format!(
                    "{}: cue {name:?} takes parameters (key=value), not expressions",
                    self.path
                )));
            }
            Ok(OpacityExpr::Cue(make_cue(&name, &params, self.path)?))
        }
    }
}

fn parse_text(text: &str, path: &str) -> Result<OpacityExpr, ExprError> {
    let mut p = Parser {
        s: text.as_bytes(),
        i: 0,
        path,
    };
    let e = p.expr(0)?;
    if p.peek().is_some() {
        return Err(p.err("unexpected text after the expression"));
    }
    Ok(e)
}

impl Serialize for OpacityExpr {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.to_json().serialize(s)
    }
}

impl<'de> Deserialize<'de> for OpacityExpr {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Value::deserialize(d)?;
        OpacityExpr::from_json(&v, "expression").map_err(de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Small random trees within the limits, every operator and cue with random parameters.
    fn arb_expr() -> impl Strategy<Value = OpacityExpr> {
        let leaf = prop_oneof![
            (0.0..=1.0f64).prop_map(OpacityExpr::Constant),
            (0..Cue::NAMES.len(), 0.0..=100.0f64, 0.0..=1000.0f64).prop_map(|(i, sp, dp)| {
                let mut c = Cue::by_name(Cue::NAMES[i]).unwrap();
                c.set("sP", sp);
                c.set("dP", dp);
                OpacityExpr::Cue(c)
            }),
        ];
        leaf.prop_recursive(3, 16, 3, |inner| {
            (0..Op::ALL.len(), prop::collection::vec(inner, 1..4), 0.0..=1.0f64).prop_flat_map(|(i, args, alpha)| {
                let n = args.len();
                let op = Op::ALL[i];
                // Dubois–Prade takes exactly two arguments.
                let args = if op == Op::DuboisPrade {
                    vec![args[0].clone(), args[n - 1].clone()]
                } else {
                    args
                };
                let n = args.len();
                prop::collection::vec(prop_oneof![Just(0.0), 1e-6..=1e6f64], n).prop_map(move |weights| {
                    OpacityExpr::Op {
                        op,
                        args: args.clone(),
                        weights: if op == Op::Weighted { weights } else { Vec::new() },
                        alpha: if op == Op::DuboisPrade { alpha } else { 0.5 },
                    }
                })
            })
        })
    }

    proptest! {
        #[test]
        fn text_form_reads_back_to_the_same_tree(e in arb_expr()) {
            prop_assume!(e.param_count() <= MAX_PARAMS && e.node_count() <= MAX_NODES);
            let text = e.to_text();
            let back = parse(&text).map_err(|err| TestCaseError::fail(format!("{text}: {err}")))?;
            prop_assert_eq!(back, e, "{}", text);
        }
    }

    /// Goes through `from_json`, as a scene's string does, so the size limits apply.
    fn parse(s: &str) -> Result<OpacityExpr, ExprError> {
        OpacityExpr::from_json(&Value::String(s.into()), "opacity")
    }

    #[test]
    fn the_string_and_json_forms_are_the_same_tree() {
        let text = parse("max(probsum(curvature(sP=0.25), fog(dP=25)), importance)").unwrap();
        let json = OpacityExpr::from_json(
            &json!({"op": "max", "args": [{"op": "probsum", "args": [{"cue": "curvature", "sP": 0.25}, {"cue": "fog", "dP": 25}]}, "importance"]}),
            "opacity",
        )
        .unwrap();
        assert_eq!(text, json);
        // And the JSON it serialises to parses back to itself.
        assert_eq!(OpacityExpr::from_json(&text.to_json(), "opacity").unwrap(), text);
        assert_eq!(text.cues().len(), 3);
    }

    #[test]
    fn operators_with_parameters() {
        let e = parse("weighted(curvature, fog, 0.2, weights=[2, 1, 0])").unwrap();
        match e {
            OpacityExpr::Op {
                op: Op::Weighted,
                weights,
                args,
                ..
            } => {
                assert_eq!(weights, [2.0, 1.0, 0.0]);
                assert_eq!(args[2], OpacityExpr::Constant(0.2));
            }
            other => panic!("{other:?}"),
        }
        assert!(
            matches!(parse("dubois_prade(base, fog, alpha=0.3)").unwrap(), OpacityExpr::Op { alpha, .. } if alpha == 0.3)
        );
        assert_eq!(parse(" base ").unwrap(), OpacityExpr::base());
        assert_eq!(parse("0.4").unwrap(), OpacityExpr::Constant(0.4));
    }

    #[test]
    fn errors_say_what_and_where() {
        for (text, needle) in [
            ("curvatur", "unknown cue \"curvatur\""),
            ("maxx(base, fog)", "unknown cue or operator \"maxx\""),
            ("fog(sP=2)", "has no parameter \"sP\""),
            ("fog(dP=-1)", "dP: must be in [0, 1000]"),
            ("fog(dP=1e999)", "dP"),
            ("max(base, fog", "expected , or )"),
            ("max()", "at least 1"),
            ("dubois_prade(base)", "exactly 2"),
            ("dubois_prade(base, fog, alpha=2)", "alpha"),
            ("weighted(base, fog, weights=[1])", "one weight per argument"),
            ("probsum(base, fog, weights=[1, 1])", "only \"weighted\""),
            ("1.5", "in [0, 1]"),
            ("base fog", "unexpected text"),
            ("curvature(base)", "takes parameters"),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains(needle) && e.starts_with("opacity"), "{text}: {e}");
        }
        let e = OpacityExpr::from_json(&json!({"op": "max", "args": ["base"], "weight": 1}), "opacity")
            .unwrap_err()
            .to_string();
        assert!(e.contains("`weight`"), "{e}");
        let e = OpacityExpr::from_json(
            &json!({"op": "max", "args": ["base", {"cue": "fog", "dP": "x"}]}),
            "opacity",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("opacity.args[1].dP"), "{e}");
        let deep = (0..40).fold("base".to_string(), |acc, _| format!("max({acc})"));
        assert!(parse(&deep).is_err());
        // 23 nodes, but 22 weights + 44 cue parameters: more than the uniform slots hold.
        let wide = format!("weighted({})", vec!["curvature"; 22].join(", "));
        let e = parse(&wide).unwrap_err().to_string();
        assert!(e.contains("at most 64 parameters"), "{e}");
        let e = parse("weighted(base, fog, weights=[1e-30, 1])")
            .unwrap_err()
            .to_string();
        assert!(e.contains("weights[0]"), "{e}");
        assert!(parse("weighted(base, fog, weights=[0, 1])").is_ok());
    }
}
