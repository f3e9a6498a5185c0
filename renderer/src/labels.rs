//! Text labels in the scene: rasterised from the bundled DejaVu Sans with ab_glyph into
//! a coverage atlas, placed as quads in model space, and peeled with the model as meshes
//! of their own (so a label can intersect the model, as in the thesis's depth task).
//!
//! Both renderers read the same atlas texel (nearest, `floor(uv · size)`): a texel with
//! no coverage is no surface at all, any other makes a sample whose opacity is the
//! label's opacity times the coverage, and whose colour is the label's (labels are not
//! shaded). The raster size follows the label's height on screen (twice as many texels
//! as pixels), so text stays sharp at any size.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use glam::{DMat4, DVec3};
use serde::Serialize;

use crate::camera::Camera;
use crate::error::{RenderError, Result};
use crate::spec::LabelSpec;

/// DejaVu Sans 2.37 (Bitstream Vera licence, DejaVu changes public domain):
/// `renderer/assets/fonts/`.
static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// The characters of `text` that the label font has no glyph for (drawn as nothing):
/// a word list or a language whose letters the font lacks would make a label
/// unreadable in every method.
pub fn missing_glyphs(text: &str) -> Vec<char> {
    let Ok(font) = FontRef::try_from_slice(FONT) else {
        return text.chars().collect();
    };
    text.chars()
        .filter(|c| !c.is_whitespace() && font.glyph_id(*c).0 == 0)
        .collect()
}

/// Texels per screen pixel of the label's height, and the bounds of the raster height.
const OVERSAMPLE: f64 = 2.0;
const MIN_RASTER_PX: f64 = 12.0;
const MAX_RASTER_PX: f64 = 256.0;
/// Blank texels around each label's text, so that no glyph touches the quad's edge.
const PAD: u32 = 2;
/// Largest side of the atlas: well inside every adapter's texture limit (WebGPU
/// guarantees 8192). Long or large labels are rasterised smaller to fit.
pub const MAX_ATLAS_SIDE: u32 = 4096;

/// Coverage of every label, stacked vertically; row-major, one byte per texel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LabelAtlas {
    pub width: u32,
    pub height: u32,
    pub coverage: Vec<u8>,
}

impl LabelAtlas {
    /// Coverage in [0, 1] of the texel holding `uv` (nearest; clamped to the atlas).
    pub fn coverage_at(&self, uv: [f64; 2]) -> f32 {
        if self.width == 0 || self.height == 0 {
            return 0.0;
        }
        // The same arithmetic as the shader's, in f32.
        let x = ((uv[0] as f32) * self.width as f32)
            .floor()
            .clamp(0.0, (self.width - 1) as f32) as usize;
        let y = ((uv[1] as f32) * self.height as f32)
            .floor()
            .clamp(0.0, (self.height - 1) as f32) as usize;
        self.coverage[y * self.width as usize + x] as f32 / 255.0
    }
}

/// A label placed in the scene.
#[derive(Clone, Debug, Serialize)]
pub struct PlacedLabel {
    pub text: String,
    /// Mesh id of the label (after the model's meshes).
    pub mesh: u32,
    /// Corners in model coordinates: top left, top right, bottom right, bottom left.
    pub corners: [[f64; 3]; 4],
    /// Atlas coordinates of the same corners.
    pub uv: [[f64; 2]; 4],
    /// The direction the text faces, in model coordinates (unit).
    pub normal: [f64; 3],
    pub colour: [f64; 3],
    pub opacity: f64,
    /// Screen-space bounding box of the quad in pixels: [x_min, y_min, x_max, y_max]
    /// (continuous coordinates, pixel (0, 0) top-left; may extend past the image), or
    /// `None` when a corner lies behind a perspective camera (no finite box exists).
    pub bbox: Option<[f64; 4]>,
    /// Height of the text line on screen at the label's centre, in pixels.
    pub screen_height_px: f64,
}

impl PlacedLabel {
    /// The two triangles of the quad (indices into `corners`), counter-clockwise seen
    /// from the side the text faces.
    pub const TRIANGLES: [[usize; 3]; 2] = [[3, 2, 1], [3, 1, 0]];
}

fn font() -> FontRef<'static> {
    FontRef::try_from_slice(FONT).expect("the bundled font parses")
}

/// The camera's right and up directions and its viewing direction, in model space.
fn camera_axes(cam: &Camera) -> (DVec3, DVec3, DVec3) {
    let inv: DMat4 = cam.model_view().inverse();
    let r = inv.transform_vector3(DVec3::X).normalize_or(DVec3::X);
    let u = inv.transform_vector3(DVec3::Y).normalize_or(DVec3::Y);
    let towards_eye = inv.transform_vector3(DVec3::Z).normalize_or(DVec3::Z);
    (r, u, towards_eye)
}

/// Places and rasterises the labels of a scene; `first_mesh` is the model's mesh count.
pub fn layout(labels: &[LabelSpec], cam: &Camera, first_mesh: u32) -> Result<(Vec<PlacedLabel>, LabelAtlas)> {
    let font = font();
    let (cam_right, cam_up, cam_eye) = camera_axes(cam);
    let mut bitmaps = Vec::with_capacity(labels.len());
    let mut raster_px = Vec::with_capacity(labels.len());
    let mut placed = Vec::with_capacity(labels.len());
    for (i, l) in labels.iter().enumerate() {
        if let Some(c) = l.text.chars().find(|c| font.glyph_id(*c).0 == 0) {
            return Err(RenderError::spec(
                format!("labels[{i}].text"),
                format!("the character {c:?} is not in the bundled font (DejaVu Sans)"),
            ));
        }
        // Orientation: the given normal and up, or facing the camera and upright on screen.
        let normal = l.normal.map(DVec3::from).map(|n| n.normalize()).unwrap_or(cam_eye);
        let up_hint = l.up.map(DVec3::from).unwrap_or(cam_up);
        let mut up = up_hint - normal * up_hint.dot(normal);
        if up.length_squared() < 1e-12 {
            // Up along the normal: take the camera's up, or its right, instead.
            up = [cam_up, cam_right]
                .into_iter()
                .map(|a| a - normal * a.dot(normal))
                .find(|a| a.length_squared() > 1e-12)
                .unwrap_or(DVec3::Y);
        }
        let up = up.normalize();
        let right = up.cross(normal);
        let centre = DVec3::from(l.position);

        // Height on screen at the centre decides the raster size.
        let mv = cam.model_view();
        let project = |p: DVec3| cam.project_view(mv.transform_point3(p));
        let half = up * (l.height / 2.0);
        let screen_height_px = match (project(centre + half), project(centre - half)) {
            (Some(a), Some(b)) => ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt(),
            _ => 0.0,
        };
        let mut px = (screen_height_px * OVERSAMPLE).clamp(MIN_RASTER_PX, MAX_RASTER_PX);
        // Text width grows with the raster height; keep the line inside the atlas.
        // The bitmap is ceil(px · advance) + 2 PAD wide.
        let advance = text_advance(&font, &l.text).max(1e-6);
        px = px.min((MAX_ATLAS_SIDE - 2 * PAD - 2) as f64 / advance).max(1.0);
        raster_px.push(px);
        let bitmap = rasterise(&font, &l.text, px as f32);
        let width = l.height * bitmap.1 as f64 / bitmap.2 as f64;
        let w2 = right * (width / 2.0);
        let corners = [
            centre - w2 + half,
            centre + w2 + half,
            centre + w2 - half,
            centre - w2 - half,
        ];
        let projected: Option<Vec<[f64; 3]>> = corners.iter().map(|c| project(*c)).collect();
        let bbox = projected.map(|ps| {
            ps.iter().fold(
                [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY],
                |b, p| [b[0].min(p[0]), b[1].min(p[1]), b[2].max(p[0]), b[3].max(p[1])],
            )
        });
        placed.push(PlacedLabel {
            text: l.text.clone(),
            mesh: first_mesh + i as u32,
            corners: corners.map(|c| c.to_array()),
            uv: [[0.0; 2]; 4],
            normal: normal.to_array(),
            colour: l.colour.0,
            opacity: l.opacity,
            bbox,
            screen_height_px,
        });
        bitmaps.push(bitmap);
    }
    // Many tall labels together could exceed the atlas height: rasterise them all
    // proportionally smaller then (their quads keep their size; only texels shrink).
    let total: u32 = bitmaps.iter().map(|b| b.2).sum();
    if total > MAX_ATLAS_SIDE {
        let scale = MAX_ATLAS_SIDE as f64 / total as f64 * 0.95;
        for ((l, px), b) in labels.iter().zip(&raster_px).zip(&mut bitmaps) {
            *b = rasterise(&font, &l.text, ((px * scale).max(1.0)) as f32);
        }
    }
    // Stack the bitmaps; each label's uv covers exactly its texels.
    let atlas_w = bitmaps.iter().map(|b| b.1).max().unwrap_or(0);
    let atlas_h: u32 = bitmaps.iter().map(|b| b.2).sum();
    let mut coverage = vec![0u8; atlas_w as usize * atlas_h as usize];
    let mut y0 = 0u32;
    for ((bits, w, h), p) in bitmaps.iter().zip(&mut placed) {
        for row in 0..*h {
            let dst = ((y0 + row) * atlas_w) as usize;
            coverage[dst..dst + *w as usize].copy_from_slice(&bits[(row * w) as usize..((row + 1) * w) as usize]);
        }
        let (u1, v0, v1) = (
            *w as f64 / atlas_w as f64,
            y0 as f64 / atlas_h as f64,
            (y0 + h) as f64 / atlas_h as f64,
        );
        p.uv = [[0.0, v0], [u1, v0], [u1, v1], [0.0, v1]];
        y0 += h;
    }
    Ok((
        placed,
        LabelAtlas {
            width: atlas_w,
            height: atlas_h,
            coverage,
        },
    ))
}

/// Advance of the text per pixel of raster height (kerning included).
fn text_advance(font: &FontRef<'_>, text: &str) -> f64 {
    let scaled = font.as_scaled(PxScale::from(1000.0));
    let mut pen = 0.0f32;
    let mut previous = None;
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(p) = previous {
            pen += scaled.kern(p, id);
        }
        pen += scaled.h_advance(id);
        previous = Some(id);
    }
    pen as f64 / 1000.0
}

/// Rasterises one line of text at `px` pixels per line height: (coverage, width, height).
fn rasterise(font: &FontRef<'_>, text: &str, px: f32) -> (Vec<u8>, u32, u32) {
    // ab_glyph scales so that ascent − descent = px.
    let scaled = font.as_scaled(PxScale::from(px));
    let ascent = scaled.ascent();
    let mut pen = 0.0f32;
    let mut glyphs = Vec::new();
    let mut previous = None;
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(p) = previous {
            pen += scaled.kern(p, id);
        }
        glyphs.push(id.with_scale_and_position(px, point(pen + PAD as f32, ascent + PAD as f32)));
        pen += scaled.h_advance(id);
        previous = Some(id);
    }
    let w = (pen.ceil() as u32 + 2 * PAD).max(1);
    let h = ((scaled.ascent() - scaled.descent()).ceil() as u32 + 2 * PAD).max(1);
    let mut bits = vec![0u8; (w * h) as usize];
    for g in glyphs {
        if let Some(outline) = font.outline_glyph(g) {
            let b = outline.px_bounds();
            outline.draw(|x, y, c| {
                let (px, py) = (b.min.x as i64 + x as i64, b.min.y as i64 + y as i64);
                if px >= 0 && py >= 0 && (px as u32) < w && (py as u32) < h {
                    let i = (py as u32 * w + px as u32) as usize;
                    bits[i] = bits[i].max((c.clamp(0.0, 1.0) * 255.0).round() as u8);
                }
            });
        }
    }
    (bits, w, h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{CameraSpec, Rgb};

    fn label(text: &str) -> LabelSpec {
        LabelSpec {
            text: text.into(),
            position: [0.0, 0.0, 0.0],
            height: 0.2,
            normal: None,
            up: None,
            colour: Rgb([0.0; 3]),
            opacity: 1.0,
        }
    }

    fn camera() -> Camera {
        Camera::fit(&CameraSpec::default(), [200, 100], [0.0; 3], 1.0)
    }

    #[test]
    fn a_label_faces_the_camera_and_reads_left_to_right() {
        let (placed, atlas) = layout(&[label("Ab")], &camera(), 2).unwrap();
        let p = &placed[0];
        assert_eq!(p.mesh, 2);
        // Default camera looks down −Z: the label faces +Z, top left corner left and up.
        assert!((DVec3::from(p.normal) - DVec3::Z).length() < 1e-12);
        assert!(p.corners[0][0] < p.corners[1][0] && p.corners[0][1] > p.corners[3][1]);
        // 0.2 of the unit sphere's 2 units of height at 100 px is 10 px on screen.
        assert!((p.screen_height_px - 10.0).abs() < 1e-9, "{}", p.screen_height_px);
        let b = p.bbox.unwrap();
        assert!(b[3] - b[1] > 9.9 && b[2] > b[0]);
        // Some ink, and none in the padding.
        assert!(atlas.coverage.iter().any(|c| *c > 200));
        assert_eq!(atlas.coverage_at([0.0, 0.0]), 0.0);
    }

    #[test]
    fn labels_stack_in_the_atlas_and_layout_is_deterministic() {
        let labels = [label("one"), label("two words")];
        let (a, atlas_a) = layout(&labels, &camera(), 0).unwrap();
        let (b, atlas_b) = layout(&labels, &camera(), 0).unwrap();
        assert_eq!(atlas_a, atlas_b);
        assert_eq!(
            a[0].uv[2][1], a[1].uv[0][1],
            "the second label starts where the first ends"
        );
        assert!(a[1].uv[1][0] == 1.0, "the widest label spans the atlas");
        assert_eq!(b[1].corners, a[1].corners);
    }

    #[test]
    fn a_character_outside_the_font_is_an_error_naming_the_label() {
        let e = layout(&[label("ok"), label("\u{10FFFD}")], &camera(), 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("labels[1].text"), "{e}");
    }

    #[test]
    fn huge_and_many_labels_keep_the_atlas_within_its_limit() {
        let mut big = label(&"W".repeat(64));
        big.height = 1.9;
        let many: Vec<LabelSpec> = (0..32).map(|_| big.clone()).collect();
        let (_, atlas) = layout(&many, &camera(), 0).unwrap();
        assert!(
            atlas.width <= MAX_ATLAS_SIDE && atlas.height <= MAX_ATLAS_SIDE,
            "{}×{}",
            atlas.width,
            atlas.height
        );
        assert!(atlas.coverage.iter().any(|c| *c > 0));
    }

    #[test]
    fn a_label_behind_a_perspective_camera_has_no_bounding_box() {
        let spec = CameraSpec {
            projection: crate::spec::Projection::Perspective,
            ..Default::default()
        };
        let cam = Camera::fit(&spec, [100, 100], [0.0; 3], 1.0);
        let mut l = label("behind");
        l.position = [0.0, 0.0, 10.0];
        let (p, _) = layout(&[l], &cam, 0).unwrap();
        assert_eq!(p[0].bbox, None);
    }

    #[test]
    fn an_up_along_the_normal_falls_back() {
        let mut l = label("x");
        l.normal = Some([0.0, 1.0, 0.0]);
        l.up = Some([0.0, 2.0, 0.0]);
        let (p, _) = layout(&[l], &camera(), 0).unwrap();
        assert!(p[0].corners.iter().flatten().all(|v| v.is_finite()));
    }
}
