//! Colours as a spec writes them: `[r, g, b]`, `[r, g, b, a]` or hex.

use super::*;

/// A colour with alpha (the background), display-referred, components in [0, 1].
///
/// Written as `[r, g, b]`, `[r, g, b, a]` or `"#rrggbb"` / `"#rrggbbaa"`; always
/// serialised as `[r, g, b, a]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Colour(pub [f64; 4]);

/// A colour without alpha (surfaces and lights, whose opacity is a separate field):
/// `[r, g, b]` or `"#rrggbb"`. An alpha here would be ambiguous with `opacity`, so it is
/// an error rather than something silently ignored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rgb(pub [f64; 3]);

impl Colour {
    pub const WHITE: Colour = Colour([1.0, 1.0, 1.0, 1.0]);

    pub fn rgb(&self) -> [f64; 3] {
        [self.0[0], self.0[1], self.0[2]]
    }

    pub fn alpha(&self) -> f64 {
        self.0[3]
    }
}

impl Rgb {
    pub const WHITE: Rgb = Rgb([1.0, 1.0, 1.0]);
}

pub(crate) fn colour_from_hex(s: &str) -> Option<[f64; 4]> {
    let hex = s.strip_prefix('#')?;
    if !(hex.len() == 6 || hex.len() == 8) || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    let byte = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16).ok().map(|v| v as f64 / 255.0);
    let a = if hex.len() == 8 { byte(6)? } else { 1.0 };
    Some([byte(0)?, byte(2)?, byte(4)?, a])
}

/// Parses either colour form; `with_alpha` says whether a fourth component is allowed.
pub(crate) struct ColourVisitor {
    pub(crate) with_alpha: bool,
}

impl ColourVisitor {
    pub(crate) fn expected(&self) -> &'static str {
        if self.with_alpha {
            "[r, g, b], [r, g, b, a] with components in [0, 1], or \"#rrggbb\" / \"#rrggbbaa\""
        } else {
            "[r, g, b] with components in [0, 1], or \"#rrggbb\" (opacity is a separate field)"
        }
    }
}

impl<'de> Visitor<'de> for ColourVisitor {
    type Value = [f64; 4];
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(self.expected())
    }
    fn visit_str<E: de::Error>(self, v: &str) -> std::result::Result<[f64; 4], E> {
        match colour_from_hex(v) {
            Some(c) if self.with_alpha || v.len() == 7 => Ok(c),
            _ => Err(E::custom(format!("colour {v:?} is not {}", self.expected()))),
        }
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<[f64; 4], A::Error> {
        let max = if self.with_alpha { 4 } else { 3 };
        let mut c = [1.0f64; 4];
        let mut n = 0;
        while let Some(v) = seq.next_element::<f64>()? {
            if n == max {
                return Err(de::Error::custom(format!(
                    "too many components; expected {}",
                    self.expected()
                )));
            }
            if !(0.0..=1.0).contains(&v) {
                return Err(de::Error::custom(format!("colour component {v} is outside [0, 1]")));
            }
            c[n] = v;
            n += 1;
        }
        if n < 3 {
            return Err(de::Error::custom(format!(
                "a colour has at least 3 components, got {n}"
            )));
        }
        Ok(c)
    }
}

impl Serialize for Colour {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.0.serialize(s)
    }
}

impl<'de> Deserialize<'de> for Colour {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        d.deserialize_any(ColourVisitor { with_alpha: true }).map(Colour)
    }
}

impl Serialize for Rgb {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.0.serialize(s)
    }
}

impl<'de> Deserialize<'de> for Rgb {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        d.deserialize_any(ColourVisitor { with_alpha: false })
            .map(|c| Rgb([c[0], c[1], c[2]]))
    }
}
