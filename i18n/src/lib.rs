//! The languages a study can be taken in, and the participant-facing words of the
//! server and the generator, from Fluent catalogues (`locales/{lang}/server.ftl`; the
//! participant's page has its own, `participant.ftl`, read by `@fluent/bundle` in the
//! browser). Fluent, not a table of our own: Czech has three plural forms, and a
//! translator edits `.ftl` files with the tools they already know.
//!
//! **The pseudo-locale** `en-XA` is English with every ASCII letter replaced by an
//! accented look-alike ([`pseudo`]). A study in it shows, on every screen, which words
//! did not come from a catalogue: they are the ones with a plain letter left. The
//! browser applies the same table (`web/static/i18n.js`).

use std::borrow::Cow;
use std::sync::OnceLock;

use fluent_bundle::concurrent::FluentBundle;
use fluent_bundle::{FluentArgs, FluentResource, FluentValue};

/// A language a study is taken in. The dashboard stays English.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Language {
    #[default]
    English,
    Czech,
    /// `en-XA`: English, every letter marked ([`pseudo`]); for checking that no string
    /// escapes the catalogue.
    Pseudo,
}

#[derive(Debug, thiserror::Error)]
#[error("unknown language {0:?}: the study languages are en, cs and en-XA (the pseudo-locale for tests)")]
pub struct UnknownLanguage(pub String);

impl Language {
    pub const ALL: [Language; 3] = [Language::English, Language::Czech, Language::Pseudo];

    /// The BCP 47 tag, as the page's `lang` and the recipe say it.
    pub fn code(self) -> &'static str {
        match self {
            Language::English => "en",
            Language::Czech => "cs",
            Language::Pseudo => "en-XA",
        }
    }

    pub fn parse(tag: &str) -> Result<Language, UnknownLanguage> {
        Language::ALL
            .into_iter()
            .find(|l| l.code().eq_ignore_ascii_case(tag.trim()))
            .ok_or_else(|| UnknownLanguage(tag.to_string()))
    }

    /// Whether this is the default (a recipe need not say it).
    pub fn is_english(&self) -> bool {
        *self == Language::English
    }

    /// The catalogue this language's words come from (the pseudo-locale marks English).
    fn catalogue(self) -> usize {
        match self {
            Language::English | Language::Pseudo => 0,
            Language::Czech => 1,
        }
    }
}

impl std::fmt::Display for Language {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.code())
    }
}

impl serde::Serialize for Language {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.code())
    }
}

impl<'de> serde::Deserialize<'de> for Language {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let tag = String::deserialize(d)?;
        Language::parse(&tag).map_err(serde::de::Error::custom)
    }
}

/// The server's and the generator's catalogues, by [`Language::catalogue`].
pub const SERVER_CATALOGUES: [(&str, &str); 2] = [
    ("en", include_str!("../../locales/en/server.ftl")),
    ("cs", include_str!("../../locales/cs/server.ftl")),
];

/// The participant page's catalogues (served to the browser as they are).
pub const PARTICIPANT_CATALOGUES: [(&str, &str); 2] = [
    ("en", include_str!("../../locales/en/participant.ftl")),
    ("cs", include_str!("../../locales/cs/participant.ftl")),
];

const PLAIN: &str = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ";
const MARKED: &str = "ȧƀƈḓḗƒɠħīĵķŀḿƞǿƥɋřşŧŭṽẇẋẏẑȦƁƇḒḖƑƓĦĪĴĶĿḾȠǾƤɊŘŞŦŬṼẆẊẎẐ";

/// The pseudo-locale's mark: every ASCII letter replaced by its accented look-alike;
/// digits, punctuation and every other character kept.
pub fn pseudo(text: &str) -> Cow<'_, str> {
    if !text.bytes().any(|b| b.is_ascii_alphabetic()) {
        return Cow::Borrowed(text);
    }
    Cow::Owned(
        text.chars()
            .map(|c| match PLAIN.find(c) {
                Some(i) => MARKED.chars().nth(i).unwrap_or(c),
                None => c,
            })
            .collect(),
    )
}

fn mark(text: &str) -> Cow<'_, str> {
    pseudo(text)
}

type Bundle = FluentBundle<FluentResource>;

/// Every language's bundle, built once. A catalogue that does not parse is a bug in
/// this build (the tests parse them all), so it fails loudly here.
fn bundles() -> &'static [Bundle; 3] {
    static BUNDLES: OnceLock<[Bundle; 3]> = OnceLock::new();
    BUNDLES.get_or_init(|| Language::ALL.map(build))
}

fn build(lang: Language) -> Bundle {
    let (tag, text) = SERVER_CATALOGUES[lang.catalogue()];
    let id: unic_langid::LanguageIdentifier = tag.parse().expect("a catalogue's tag is valid");
    let mut bundle = FluentBundle::new_concurrent(vec![id]);
    // No FSI/PDI marks around arguments: the words go into HTML, CSV and stimuli.
    bundle.set_use_isolating(false);
    if lang == Language::Pseudo {
        bundle.set_transform(Some(mark));
    }
    let resource = FluentResource::try_new(text.to_string())
        .unwrap_or_else(|(_, e)| panic!("locales/{tag}/server.ftl does not parse: {e:?}"));
    bundle
        .add_resource(resource)
        .unwrap_or_else(|e| panic!("locales/{tag}/server.ftl repeats a message: {e:?}"));
    bundle
}

/// One argument of a message.
#[derive(Clone, Debug)]
pub enum Arg<'a> {
    Text(&'a str),
    Number(f64),
}

/// The message `id` in `lang`, with its arguments. A message the catalogue lacks is a
/// bug that the tests catch ([`tests::every_catalogue_has_the_same_messages`]); here it
/// shows as its id in braces rather than failing the request.
pub fn message(lang: Language, id: &str, args: &[(&str, Arg<'_>)]) -> String {
    let bundle = &bundles()[Language::ALL.iter().position(|l| *l == lang).unwrap_or(0)];
    let Some(pattern) = bundle.get_message(id).and_then(|m| m.value()) else {
        return format!("{{{id}}}");
    };
    let mut fluent_args = FluentArgs::new();
    for (name, value) in args {
        match value {
            Arg::Text(t) => fluent_args.set(*name, FluentValue::from(*t)),
            Arg::Number(n) => fluent_args.set(*name, FluentValue::from(*n)),
        }
    }
    let mut errors = Vec::new();
    let text = bundle.format_pattern(pattern, Some(&fluent_args), &mut errors);
    text.into_owned()
}

/// The ids of a catalogue's messages, in order (for the tests' comparisons).
pub fn message_ids(text: &str) -> Vec<String> {
    let resource = match FluentResource::try_new(text.to_string()) {
        Ok(r) | Err((r, _)) => r,
    };
    resource
        .entries()
        .filter_map(|e| match e {
            fluent_syntax::ast::Entry::Message(m) => Some(m.id.name.to_string()),
            _ => None,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_catalogue_parses_and_has_the_same_messages() {
        for catalogues in [SERVER_CATALOGUES, PARTICIPANT_CATALOGUES] {
            for (tag, text) in catalogues {
                assert!(
                    FluentResource::try_new(text.to_string()).is_ok(),
                    "{tag} does not parse"
                );
            }
            let mut en = message_ids(catalogues[0].1);
            let mut cs = message_ids(catalogues[1].1);
            assert!(en.len() > 10);
            en.sort();
            cs.sort();
            assert_eq!(en, cs, "en and cs must have the same messages");
        }
    }

    #[test]
    fn the_pseudo_locale_marks_every_letter_and_nothing_else() {
        assert_eq!(pseudo("Trial 3 of 20."), "Ŧřīȧŀ 3 ǿƒ 20.");
        assert_eq!(pseudo("42 — ok?"), "42 — ǿķ?");
        assert!(matches!(pseudo("123 …"), Cow::Borrowed(_)));
        assert_eq!(PLAIN.chars().count(), MARKED.chars().count());
        // Every mark is one character that is not itself an ASCII letter.
        assert!(MARKED.chars().all(|c| !c.is_ascii()));
    }

    #[test]
    fn every_message_formats_in_every_language_with_no_plain_letter_in_the_pseudo_locale() {
        for id in message_ids(SERVER_CATALOGUES[0].1) {
            let args = [
                ("count", Arg::Number(3.0)),
                ("minutes", Arg::Number(5.0)),
                ("word", Arg::Text("42")),
                ("days", Arg::Number(2.0)),
                ("date", Arg::Text("1")),
                ("contact", Arg::Text("1")),
            ];
            for lang in Language::ALL {
                let text = message(lang, &id, &args);
                assert!(!text.is_empty() && !text.starts_with('{'), "{lang} {id}: {text:?}");
                if lang == Language::Pseudo {
                    assert!(!text.bytes().any(|b| b.is_ascii_alphabetic()), "{id}: {text:?}");
                }
            }
        }
    }

    #[test]
    fn czech_counts_take_their_three_forms() {
        let minutes = |n: f64| message(Language::Czech, "consent-duration", &[("minutes", Arg::Number(n))]);
        assert_ne!(minutes(1.0), minutes(2.0));
        assert_ne!(minutes(2.0), minutes(5.0));
        assert_eq!(minutes(2.0).replace('2', "3"), minutes(3.0));
        assert_eq!(
            message(Language::English, "consent-duration", &[("minutes", Arg::Number(1.0))]),
            "It takes about 1 minute."
        );
    }

    #[test]
    fn languages_read_as_their_tags() {
        for l in Language::ALL {
            assert_eq!(Language::parse(l.code()).unwrap(), l);
        }
        assert_eq!(Language::parse(" CS ").unwrap(), Language::Czech);
        assert!(Language::parse("de").unwrap_err().to_string().contains("en, cs"));
    }
}
