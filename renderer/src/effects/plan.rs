//! What a scene enables, and the code it needs: [`EffectPlan`] is resolved from the
//! spec (method presets filled in), generates the WGSL of the shade pass with only the
//! enabled effects in it, and evaluates the same pipeline on the CPU for the reference.
//!
//! Per sample, both renderers do, in this order:
//! 1. base colour: the mesh's, or the colour mode's (chromadepth, attention);
//! 2. shading (unlit, Lambert, Phong, Gooch, NPR);
//! 3. opacity: the mesh's fixed opacity if `meshes.<name>.opacity` is set, else the
//!    opacity expression; selective transparency makes the last sample opaque;
//! 4. edges darken (and by default make opaque) where curvature is high.

use std::fmt::Write as _;

use glam::DVec3;

use super::cues::{self, Neighbours};
use super::expr::{Cue, OpacityExpr};
use super::ops::{self, Op};
use crate::scene::Light;
use crate::spec::{ColourSpec, EdgesSpec, Method, SceneSpec, ShadingSpec};

/// Parameter slots of the opacity expression live in a uniform `array<vec4<f32>, 16>`;
/// validation keeps every expression within them (`expr::MAX_PARAMS`).
pub const MAX_SLOTS: usize = super::expr::MAX_PARAMS;

/// Depth gain of the curvature measure used by chromadepth's curvature term (eq. 2.8).
pub const CHROMA_DEPTH_GAIN: f64 = 10.0;

#[derive(Clone, Debug, PartialEq)]
pub struct EffectPlan {
    pub method: Option<Method>,
    pub opacity: OpacityExpr,
    pub shading: ShadingSpec,
    pub selective: bool,
    pub edges: Option<EdgesSpec>,
    pub colour: Option<ColourSpec>,
}

/// Everything the per-sample pipeline reads, as both renderers assemble it.
#[derive(Clone, Copy, Debug)]
pub struct SampleInputs {
    /// Unit view-space normal as modelled.
    pub normal: DVec3,
    /// Unit vector towards the eye.
    pub eye: DVec3,
    /// Normalised depth.
    pub depth: f64,
    /// Normalised distance to the next sample, or −1.
    pub next: f64,
    /// Accumulated opacity in front of this sample.
    pub accumulated: f64,
    /// Eq. 2.7 and the Laplacian of depth (4 x_d − Σ neighbours), for eq. 2.8.
    pub curv_normals: f64,
    pub laplacian: f64,
    pub colour: [f64; 3],
    pub opacity: f64,
    pub importance: f64,
    /// The mesh's opacity is fixed by `meshes.<name>.opacity` (or the sample is a label).
    pub fixed_opacity: bool,
    /// On a label: the glyphs' coverage of the sample's texel. Labels are neither
    /// shaded nor modulated: their colour as is, opacity times coverage.
    pub label_coverage: Option<f64>,
}

impl SampleInputs {
    /// Eq. 2.7 and the Laplacian from a pixel's neighbours.
    pub fn curvature_terms(normal: DVec3, depth: f64, nb: &Neighbours) -> (f64, f64) {
        (
            cues::curvature_normals(normal, nb),
            4.0 * depth - nb.depth.iter().sum::<f64>(),
        )
    }
}

impl EffectPlan {
    /// The plan of a spec: explicit fields first, then the method's, then the defaults.
    pub fn resolve(spec: &SceneSpec) -> EffectPlan {
        let method = spec.method;
        EffectPlan {
            method,
            opacity: spec
                .opacity
                .clone()
                .or_else(|| method.map(Method::opacity))
                .unwrap_or_else(OpacityExpr::base),
            shading: spec
                .shading
                .clone()
                .or_else(|| method.map(Method::shading))
                .unwrap_or_default(),
            selective: spec.selective_transparency,
            edges: spec.edges.clone(),
            colour: spec.colour.clone(),
        }
    }

    /// How many lights the plan reads: the three-point rig for NPR shading and the
    /// three-point cue, else one (more may be given; Phong and Lambert use all).
    pub fn lights_needed(&self) -> usize {
        let three = matches!(self.shading, ShadingSpec::Npr { .. })
            || self.opacity.cues().iter().any(|c| matches!(c, Cue::ThreePoint { .. }));
        if three { 3 } else { 1 }
    }

    /// Whether neighbouring pixels of the layer are read (curvature).
    pub fn needs_neighbours(&self) -> bool {
        self.neighbour_reason().is_some()
    }

    /// What reads a layer's neighbouring pixels, if anything does: such a scene needs
    /// every layer as an image (the per-layer path); every other scene is one geometry
    /// pass plus one compute pass (the one-pass path, docs/peeling.md).
    pub fn neighbour_reason(&self) -> Option<&'static str> {
        if self.edges.is_some() {
            Some("edges read each layer's neighbouring pixels")
        } else if self.opacity.cues().iter().any(|c| matches!(c, Cue::Curvature { .. })) {
            Some("the curvature cue reads each layer's neighbouring pixels")
        } else if matches!(self.colour, Some(ColourSpec::Chromadepth { curvature_weight, .. }) if curvature_weight > 0.0)
        {
            Some("chromadepth's curvature term reads each layer's neighbouring pixels")
        } else {
            None
        }
    }

    /// Whether the next sample's depth is read.
    pub fn needs_next(&self) -> bool {
        self.selective
            || self
                .opacity
                .cues()
                .iter()
                .any(|c| matches!(c, Cue::Distance { .. } | Cue::Fog { .. }))
            || matches!(self.colour, Some(ColourSpec::Chromadepth { distance_weight, .. }) if distance_weight > 0.0)
    }

    /// The parameter values of the opacity expression, in slot order.
    pub fn slots(&self) -> Vec<f32> {
        let mut out = Vec::new();
        fn walk(e: &OpacityExpr, out: &mut Vec<f32>) {
            match e {
                OpacityExpr::Constant(v) => out.push(*v as f32),
                OpacityExpr::Cue(c) => out.extend(c.params().iter().map(|p| p.1 as f32)),
                OpacityExpr::Op {
                    op,
                    args,
                    weights,
                    alpha,
                } => {
                    if *op == Op::Weighted {
                        out.extend(weights.iter().map(|w| *w as f32));
                    }
                    if *op == Op::DuboisPrade {
                        out.push(*alpha as f32);
                    }
                    args.iter().for_each(|a| walk(a, out));
                }
            }
        }
        walk(&self.opacity, &mut out);
        out
    }

    /// The WGSL of `sample_alpha(c: Ctx) -> f32` for this plan's expression; parameters
    /// are read from uniform slots, so one shader serves every value of them.
    pub fn wgsl_opacity(&self) -> String {
        let mut slot = 0usize;
        let mut next = || {
            let s = format!("params.slots[{}].{}", slot / 4, ['x', 'y', 'z', 'w'][slot % 4]);
            slot += 1;
            s
        };
        fn emit(e: &OpacityExpr, next: &mut dyn FnMut() -> String) -> String {
            match e {
                OpacityExpr::Constant(_) => format!("unit({})", next()),
                OpacityExpr::Cue(c) => match c {
                    Cue::Base => "c.opacity".into(),
                    Cue::Importance => "c.importance".into(),
                    Cue::Curvature { .. } => {
                        let (s, g) = (next(), next());
                        format!("cue_shape(cue_curvature_measure(c.curv_normals, c.laplacian, {g}), {s})")
                    }
                    Cue::Light { .. } => format!("cue_shape(light_shape(c.normal, c.key), {})", next()),
                    Cue::ThreePoint { .. } => {
                        format!(
                            "cue_shape(three_point_shape(c.normal, c.key, c.fill, c.rim), {})",
                            next()
                        )
                    }
                    Cue::Distance { .. } => format!("cue_distance(c.next, {})", next()),
                    Cue::Fog { .. } => format!("cue_fog(c.next, {})", next()),
                    Cue::Bruckner { .. } => {
                        let (d, s) = (next(), next());
                        format!("cue_bruckner(c.importance, c.normal, c.key, c.depth, c.accumulated, {d}, {s})")
                    }
                },
                OpacityExpr::Op { op, args, .. } => match op {
                    Op::Weighted => {
                        let w: Vec<String> = args.iter().map(|_| next()).collect();
                        let terms: Vec<String> = args
                            .iter()
                            .zip(&w)
                            .map(|(a, w)| format!("{w} * unit({})", emit(a, next)))
                            .collect();
                        format!("op_weighted_finish({}, {})", terms.join(" + "), w.join(" + "))
                    }
                    Op::DuboisPrade => {
                        let alpha = next();
                        let (a, b) = (emit(&args[0], next), emit(&args[1], next));
                        format!("op_dubois_prade({a}, {b}, {alpha})")
                    }
                    _ => {
                        let mut acc = emit(&args[0], next);
                        if args.len() == 1 {
                            return format!("unit({acc})");
                        }
                        for a in &args[1..] {
                            acc = format!("op_{}({acc}, {})", op.name(), emit(a, next));
                        }
                        acc
                    }
                },
            }
        }
        let body = emit(&self.opacity, &mut next);
        format!("fn sample_alpha(c: Ctx) -> f32 {{\n    return {body};\n}}\n")
    }

    /// The CPU twin of `sample_alpha`.
    pub fn eval_opacity(&self, s: &SampleInputs, lights: &[Light]) -> f64 {
        let dir = |i: usize| lights.get(i).map(|l| DVec3::from(l.direction)).unwrap_or(DVec3::Z);
        fn eval(e: &OpacityExpr, s: &SampleInputs, dir: &dyn Fn(usize) -> DVec3) -> f64 {
            match e {
                OpacityExpr::Constant(v) => ops::unit(*v as f32 as f64),
                OpacityExpr::Cue(c) => {
                    // Parameters pass through f32, as the shader reads them.
                    let f = |v: f64| v as f32 as f64;
                    match *c {
                        Cue::Base => s.opacity,
                        Cue::Importance => s.importance,
                        Cue::Curvature { s_power, depth_gain } => cues::shape_power(
                            ops::probsum(s.curv_normals, ops::unit(f(depth_gain) * s.laplacian.abs())),
                            f(s_power),
                        ),
                        Cue::Light { s_power } => cues::shape_power(cues::light_shape(s.normal, dir(0)), f(s_power)),
                        Cue::ThreePoint { s_power } => {
                            cues::shape_power(cues::three_point_shape(s.normal, dir(0), dir(1), dir(2)), f(s_power))
                        }
                        Cue::Distance { d_power } => cues::distance_linear(s.next, f(d_power)),
                        Cue::Fog { d_power } => cues::fog(s.next, f(d_power)),
                        Cue::Bruckner { d_power, s_power } => cues::bruckner(
                            s.importance,
                            s.normal,
                            dir(0),
                            s.depth,
                            s.accumulated,
                            f(d_power),
                            f(s_power),
                        ),
                    }
                }
                OpacityExpr::Op {
                    op,
                    args,
                    weights,
                    alpha,
                } => {
                    let vals: Vec<f64> = args.iter().map(|a| eval(a, s, dir)).collect();
                    match op {
                        Op::Weighted => {
                            let w: Vec<f64> = weights.iter().map(|w| *w as f32 as f64).collect();
                            ops::weighted(&vals, &w)
                        }
                        Op::DuboisPrade => ops::dubois_prade(vals[0], vals[1], *alpha as f32 as f64),
                        _ if vals.len() == 1 => ops::unit(vals[0]),
                        _ => vals[1..].iter().fold(vals[0], |acc, v| ops::apply2(*op, acc, *v, 0.0)),
                    }
                }
            }
        }
        eval(&self.opacity, s, &dir)
    }

    /// The whole per-sample pipeline on the CPU: straight colour and opacity.
    pub fn sample(&self, s: &SampleInputs, lights: &[Light]) -> ([f64; 3], f64) {
        if let Some(c) = s.label_coverage {
            return (s.colour.map(ops::unit), ops::unit(s.opacity * (c as f32 as f64)));
        }
        let mut base = DVec3::from(s.colour);
        match self.colour {
            Some(ColourSpec::Chromadepth {
                near,
                far,
                distance_weight,
                curvature_weight,
            }) => {
                let curv = ops::probsum(s.curv_normals, ops::unit(CHROMA_DEPTH_GAIN * s.laplacian.abs()));
                base = cues::chromadepth(
                    DVec3::from(near.0),
                    DVec3::from(far.0),
                    s.depth,
                    s.next,
                    curv,
                    distance_weight,
                    curvature_weight,
                );
            }
            Some(ColourSpec::Attention {}) => base = cues::attention(base, s.importance),
            None => {}
        }
        let rgb = crate::shading::shade(base.into(), s.normal, s.eye, lights, &self.shading);
        let mut alpha = if s.fixed_opacity {
            s.opacity
        } else {
            self.eval_opacity(s, lights)
        };
        if self.selective && !(s.next >= 0.0) {
            alpha = 1.0;
        }
        let mut rgb = DVec3::from(rgb);
        if let Some(e) = &self.edges {
            let curv = ops::probsum(
                s.curv_normals,
                ops::unit(e.depth_gain as f32 as f64 * s.laplacian.abs()),
            );
            let k = cues::edge_factor(curv, e.threshold as f32 as f64);
            rgb = rgb * (1.0 - k) + DVec3::from(e.colour.0) * k;
            if e.opaque {
                alpha = alpha.max(k);
            }
        }
        (rgb.clamp(DVec3::ZERO, DVec3::ONE).into(), ops::unit(alpha))
    }

    /// A name for the plan's structure (not its parameter values): the shader cache key.
    pub fn key(&self) -> String {
        let mut k = String::new();
        let _ = write!(k, "{}|{}", self.shading.name(), self.wgsl_opacity());
        if let ShadingSpec::Npr { specular: true, .. } = self.shading {
            k += "|specular";
        }
        if self.selective {
            k += "|selective";
        }
        if let Some(e) = &self.edges {
            let _ = write!(k, "|edges{}", e.opaque);
        }
        match &self.colour {
            Some(ColourSpec::Chromadepth { .. }) => k += "|chromadepth",
            Some(ColourSpec::Attention {}) => k += "|attention",
            None => {}
        }
        if self.needs_neighbours() {
            k += "|neighbours";
        }
        if self.needs_next() {
            k += "|next";
        }
        k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(json: &str) -> EffectPlan {
        EffectPlan::resolve(&SceneSpec::from_json(json).unwrap())
    }

    #[test]
    fn presets_fill_in_what_is_left_out_and_explicit_fields_win() {
        let g = plan(r#"{"model": "m.obj", "method": "ghosting"}"#);
        assert!(matches!(g.shading, ShadingSpec::Npr { .. }));
        assert!(g.needs_neighbours() && g.needs_next());
        assert_eq!(g.lights_needed(), 3);
        let c = plan(r#"{"model": "m.obj", "method": "ghosting", "opacity": "base", "shading": {"model": "unlit"}}"#);
        assert_eq!(c.opacity, OpacityExpr::base());
        assert_eq!(c.shading, ShadingSpec::Unlit {});
        assert!(!c.needs_neighbours() && !c.needs_next());
        assert_eq!(plan(r#"{"model": "m.obj"}"#).opacity, OpacityExpr::base());
        // labels-over draws the object as opaque does: the same opacity and shading.
        let (over, opaque) = (
            plan(r#"{"model": "m.obj", "method": "labels-over"}"#),
            plan(r#"{"model": "m.obj", "method": "opaque"}"#),
        );
        assert_eq!(over.opacity, OpacityExpr::Constant(1.0));
        assert_eq!((over.opacity, over.shading), (opaque.opacity, opaque.shading));
    }

    #[test]
    fn generated_code_reads_only_what_the_expression_uses() {
        let classic = plan(r#"{"model": "m.obj"}"#).wgsl_opacity();
        assert!(classic.contains("c.opacity") && !classic.contains("curvature") && !classic.contains("c.next"));
        let g = plan(r#"{"model": "m.obj", "opacity": "weighted(curvature, fog(dP=3), 0.5, weights=[1, 2, 0])"}"#);
        let src = g.wgsl_opacity();
        assert!(src.contains("cue_curvature_measure") && src.contains("cue_fog") && src.contains("op_weighted_finish"));
        // Slots: weights (3), then curvature's sP and gain, fog's dP, the constant.
        assert_eq!(g.slots(), vec![1.0, 2.0, 0.0, 0.25, 10.0, 3.0, 0.5]);
        assert!(src.contains("params.slots[1].z"), "{src}");
    }

    #[test]
    fn the_key_changes_with_structure_not_values() {
        let a = plan(r#"{"model": "m.obj", "opacity": "fog(dP=3)"}"#);
        let b = plan(r#"{"model": "m.obj", "opacity": "fog(dP=30)"}"#);
        let c = plan(r#"{"model": "m.obj", "opacity": "distance(dP=3)"}"#);
        assert_eq!(a.key(), b.key());
        assert_ne!(a.key(), c.key());
    }

    fn inputs() -> SampleInputs {
        SampleInputs {
            normal: DVec3::Z,
            eye: DVec3::Z,
            depth: 0.3,
            next: -1.0,
            accumulated: 0.2,
            curv_normals: 0.4,
            laplacian: 0.01,
            colour: [0.5, 0.6, 0.7],
            opacity: 0.5,
            importance: 0.8,
            fixed_opacity: false,
            label_coverage: None,
        }
    }

    #[test]
    fn selective_transparency_and_fixed_opacity() {
        let lights = [Light {
            direction: [0.0, 0.0, 1.0],
            radiance: [1.0; 3],
        }];
        let p = plan(r#"{"model": "m.obj", "opacity": "fog", "selective_transparency": true}"#);
        assert_eq!(p.sample(&inputs(), &lights).1, 1.0, "the last sample is opaque");
        let mut s = inputs();
        s.next = 0.01;
        assert!((p.sample(&s, &lights).1 - cues::fog(0.01, 5.0)).abs() < 1e-6);
        s.fixed_opacity = true;
        assert_eq!(p.sample(&s, &lights).1, 0.5);
        let without = plan(r#"{"model": "m.obj", "opacity": "fog"}"#);
        assert_eq!(
            without.sample(&inputs(), &lights).1,
            0.0,
            "missing next distance counts as 0"
        );
    }

    #[test]
    fn edges_darken_and_raise_opacity() {
        let lights = [Light {
            direction: [0.0, 0.0, 1.0],
            radiance: [1.0; 3],
        }];
        let p =
            plan(r#"{"model": "m.obj", "opacity": 0.1, "edges": {"threshold": 0.2}, "shading": {"model": "unlit"}}"#);
        let mut s = inputs();
        s.curv_normals = 1.0;
        let (rgb, a) = p.sample(&s, &lights);
        assert_eq!(rgb, [0.0; 3]);
        assert_eq!(a, 1.0);
    }
}
