//! Assembling the WGSL that shades samples from what a scene enables: the per-layer
//! shade pass (`sample.wgsl` + `shade.wgsl`) and the one-pass composite
//! (`list_nodes.wgsl` + `sample.wgsl` + `background.wgsl` + `onepass.wgsl`).
//!
//! They are templates: blocks between `// #if FLAG` and `// #endif` stay only when the
//! flag is set, and three markers receive the effect library and the code that
//! [`EffectPlan`] generates. The result depends on the plan's structure only (never on
//! parameter values), so one compiled pipeline serves every scene of that structure.

use crate::effects::LIBRARY_WGSL;
use crate::effects::plan::EffectPlan;
use crate::scene::Scene;
use crate::spec::{ColourSpec, MAX_LIGHTS, Projection, ShadingSpec};

const SAMPLE: &str = include_str!("sample.wgsl");
const LAYER: &str = include_str!("shade.wgsl");
const ONE_PASS: &str = include_str!("onepass.wgsl");

/// What a scene's structure fixes beyond its effect plan, given to the shaders as
/// pipeline constants (`override` in raster.wgsl and sample.wgsl) so that the compiler
/// drops what the scene does not have. On llvmpipe that is the difference between
/// skipping work and running it under a mask: every `if` body runs for every
/// invocation, and a loop runs once more after its last lane has left. Few values
/// occur (1 or 3 lights, two projections, labels or none), so few variants are compiled.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SceneConstants {
    /// Lights that `lit()` loops over (the uniform holds at most MAX_LIGHTS).
    pub lights: u32,
    pub perspective: bool,
    /// Whether any mesh is a label (reads the glyph atlas, is not shaded).
    pub labels: bool,
}

impl SceneConstants {
    /// For a pipeline whose entry point reads none of them (they must still be given).
    pub const NONE: SceneConstants = SceneConstants {
        lights: 0,
        perspective: false,
        labels: false,
    };

    pub fn of(scene: &Scene) -> SceneConstants {
        SceneConstants {
            lights: scene.lights.len().min(MAX_LIGHTS) as u32,
            perspective: scene.camera.projection == Projection::Perspective,
            labels: !scene.labels.is_empty(),
        }
    }

    /// The constants of sample.wgsl (the shade pass and the one-pass composite).
    pub fn sample(&self) -> [(&'static str, f64); 3] {
        [
            ("LIGHTS", self.lights as f64),
            ("PERSPECTIVE", self.perspective as u8 as f64),
            ("LABELS", self.labels as u8 as f64),
        ]
    }

    /// The constants of raster.wgsl (the geometry passes), which only `labels` reaches.
    pub fn raster(labels: bool) -> [(&'static str, f64); 1] {
        [("LABELS", labels as u8 as f64)]
    }
}

/// Keeps the lines of `// #if FLAG` blocks whose flag is in `flags` (blocks nest).
pub fn preprocess(source: &str, flags: &[&str]) -> String {
    let mut out = String::with_capacity(source.len());
    let mut stack: Vec<bool> = Vec::new();
    for line in source.lines() {
        let t = line.trim();
        if let Some(flag) = t.strip_prefix("// #if ") {
            stack.push(flags.contains(&flag.trim()));
            continue;
        }
        if t == "// #endif" {
            stack.pop();
            continue;
        }
        if stack.iter().all(|on| *on) {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// The flags a plan sets; `capture` adds the per-layer stores (and the next distance).
pub fn flags(plan: &EffectPlan, capture: bool) -> Vec<&'static str> {
    let mut f = Vec::new();
    if plan.needs_next() || capture {
        f.push("NEXT");
    }
    if plan.needs_neighbours() {
        f.push("NEIGHBOURS");
    }
    match plan.colour {
        Some(ColourSpec::Chromadepth { .. }) => f.push("CHROMADEPTH"),
        Some(ColourSpec::Attention {}) => f.push("ATTENTION"),
        None => {}
    }
    if plan.selective {
        f.push("SELECTIVE");
    }
    if plan.edges.is_some() {
        f.push("EDGES");
    }
    if capture {
        f.push("CAPTURE");
    }
    f
}

fn shade_call(plan: &EffectPlan) -> String {
    match plan.shading {
        ShadingSpec::Unlit {} => "unit3(base)".into(),
        ShadingSpec::Lambert { .. } => {
            "lit(base, n, c.eye, LIGHTS, params.shading.x, params.shading.y, 0.0, 1.0)".into()
        }
        ShadingSpec::Phong { .. } => "lit(base, n, c.eye, LIGHTS, params.shading.x, \
                                      params.shading.y, params.shading.z, params.shading.w)"
            .into(),
        ShadingSpec::Gooch { .. } => {
            "shade_gooch(base, n, c.key, params.shading.x, params.shading.y, params.shading.z, params.shading.w)".into()
        }
        ShadingSpec::Npr { specular, .. } => format!(
            "shade_npr(base, n, c.eye, c.key, params.lights[0].radiance.rgb, c.fill, params.lights[1].radiance.rgb, \
             c.rim, params.lights[2].radiance.rgb, params.shading.x, {specular}, params.shading.y)"
        ),
    }
}

fn fill(template: &str, plan: &EffectPlan, flags: &[&str]) -> String {
    preprocess(template, flags)
        .replace("//{{LIBRARY}}", LIBRARY_WGSL)
        .replace("//{{SAMPLE_ALPHA}}", &plan.wgsl_opacity())
        .replace("//{{SHADE_CALL}}", &shade_call(plan))
}

/// The WGSL of the per-layer shade pass for `plan`.
pub fn shade_source(plan: &EffectPlan, capture: bool) -> String {
    fill(&format!("{SAMPLE}\n{LAYER}"), plan, &flags(plan, capture))
}

/// The WGSL of the one-pass composite for `plan` (which must not read neighbours:
/// [`EffectPlan::neighbour_reason`]), reading the pixels' slots or their lists.
pub fn one_pass_source(plan: &EffectPlan, slots: bool) -> String {
    let template = format!(
        "{}\n{SAMPLE}\n{}\n{ONE_PASS}",
        include_str!("list_nodes.wgsl"),
        include_str!("background.wgsl")
    );
    let mut flags = flags(plan, false);
    flags.push(if slots { "SLOTS" } else { "LISTS" });
    fill(&template, plan, &flags)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::SceneSpec;

    fn source(json: &str, capture: bool) -> String {
        shade_source(&EffectPlan::resolve(&SceneSpec::from_json(json).unwrap()), capture)
    }

    #[test]
    fn preprocessing_keeps_enabled_blocks_and_nests() {
        let src = "a\n// #if X\nb\n// #if Y\nc\n// #endif\nd\n// #endif\ne\n";
        assert_eq!(preprocess(src, &[]), "a\ne\n");
        assert_eq!(preprocess(src, &["X"]), "a\nb\nd\ne\n");
        assert_eq!(preprocess(src, &["X", "Y"]), "a\nb\nc\nd\ne\n");
        assert_eq!(preprocess(src, &["Y"]), "a\ne\n");
    }

    #[test]
    fn a_disabled_effect_is_absent_from_the_shader() {
        // Classic transparency reads neither neighbours nor the next layer.
        let classic = source(r#"{"model": "m.obj"}"#, false);
        assert!(
            !classic.contains("fn neighbour") && !classic.contains("neighbour(pixel"),
            "no neighbour reads"
        );
        assert!(!classic.contains("next_depth, pixel"), "no next-layer reads");
        assert!(!classic.contains("edge_factor(cue"), "no edges");
        assert!(!classic.contains("colour_chromadepth(params"));
        assert!(!classic.contains("textureStore"), "no capture stores");
        // Ghosting reads both; edges and chromadepth appear only when asked for.
        let ghosting = source(r#"{"model": "m.obj", "method": "ghosting"}"#, false);
        assert!(ghosting.contains("neighbour(pixel, vec2") && ghosting.contains("next_distance(pixel, d)"));
        assert!(ghosting.contains("shade_npr(base"));
        let edges = source(
            r#"{"model": "m.obj", "edges": {}, "colour": {"mode": "chromadepth"}}"#,
            false,
        );
        assert!(edges.contains("edge_factor(cue") && edges.contains("colour_chromadepth(params"));
        assert!(edges.contains("neighbour(pixel, vec2") && !edges.contains("next_depth, pixel"));
        // Capture adds the stores and the next distance, for export.
        let captured = source(r#"{"model": "m.obj"}"#, true);
        assert!(captured.contains("textureStore") && captured.contains("next_distance(pixel, d)"));
    }

    #[test]
    fn every_marker_is_filled() {
        let src = source(r#"{"model": "m.obj", "method": "ghosting", "edges": {}}"#, true);
        assert!(!src.contains("{{"), "unfilled marker");
        assert!(
            !src.lines().any(|l| l.trim_start().starts_with("// #")),
            "unprocessed directive"
        );
    }
}
