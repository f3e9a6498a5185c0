//! Label texts: the bundled word lists, one per language (`generator/assets/words.txt`
//! in English, `words-cs.txt` in Czech; public domain), dealt from a deck shuffled by the
//! recipe's seed, so that no word repeats within a package until the list is exhausted
//! (then the deck is reshuffled).
//!
//! Every list keeps the same promises, counted in characters: 4–8 letters, no word a
//! prefix of another, none one letter away from another, and all three again once
//! diacritics are removed (a study may forgive a missing one: `zaba` must still name
//! one word). `scripts/check-words.py` checks a list being edited; the tests here are
//! the rule.

use diaphane_i18n::Language;

use crate::rng::Stream;

static WORDS: &str = include_str!("../assets/words.txt");
static WORDS_CS: &str = include_str!("../assets/words-cs.txt");

/// The words of a language's list, in file order (the pseudo-locale uses English's).
pub fn list(language: Language) -> Vec<&'static str> {
    let text = match language {
        Language::Czech => WORDS_CS,
        Language::English | Language::Pseudo => WORDS,
    };
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .collect()
}

/// The words of the English list, in file order.
pub fn all() -> Vec<&'static str> {
    WORDS
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .collect()
}

pub struct Deck {
    rng: Stream,
    cards: Vec<&'static str>,
    words: Vec<&'static str>,
}

impl Deck {
    /// A deck of the English list.
    pub fn new(seed: u64) -> Deck {
        Deck::of(seed, Language::English)
    }

    /// A deck of `language`'s list.
    pub fn of(seed: u64, language: Language) -> Deck {
        Deck {
            rng: Stream::new(seed, "words"),
            cards: Vec::new(),
            words: list(language),
        }
    }

    pub fn draw(&mut self) -> String {
        if self.cards.is_empty() {
            let mut cards = self.words.clone();
            self.rng.shuffle(&mut cards);
            // Dealt from the end.
            cards.reverse();
            self.cards = cards;
        }
        self.cards.pop().expect("the word list is not empty").to_string()
    }

    /// Two different words (a reshuffle between the two draws could repeat one).
    pub fn draw_pair(&mut self) -> [String; 2] {
        let first = self.draw();
        let mut second = self.draw();
        while second == first {
            second = self.draw();
        }
        [first, second]
    }
}

/// The next word of the deck that is not in `seen`, within two passes over the whole
/// list (a reshuffle may come between); `None` when every word has been seen.
pub fn draw_unseen(deck: &mut Deck, seen: &std::collections::BTreeSet<String>) -> Option<String> {
    let n = deck.words.len();
    if n <= seen.iter().filter(|w| deck.words.contains(&w.as_str())).count() {
        return None;
    }
    (0..2 * n).map(|_| deck.draw()).find(|w| !seen.contains(w))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The text task's fresh words: never one already seen, and a clear `None` (not a
    /// loop) once the list is used up, whatever the deck has dealt before.
    #[test]
    fn an_unseen_word_is_drawn_while_one_is_left() {
        let words = all();
        for dealt in [0, 1, words.len() - 1, words.len(), words.len() + 3] {
            let mut deck = Deck::new(7);
            for _ in 0..dealt {
                deck.draw();
            }
            // Every word but one seen: that one comes, after a reshuffle if need be.
            let left = words[words.len() / 2];
            let seen: std::collections::BTreeSet<String> =
                words.iter().filter(|w| **w != left).map(|w| w.to_string()).collect();
            assert_eq!(
                draw_unseen(&mut deck, &seen).as_deref(),
                Some(left),
                "after {dealt} dealt"
            );
            let all_seen: std::collections::BTreeSet<String> = words.iter().map(|w| w.to_string()).collect();
            assert_eq!(draw_unseen(&mut deck, &all_seen), None);
        }
        // Words outside the list do not count as using it up.
        let mut deck = Deck::new(1);
        let outside: std::collections::BTreeSet<String> = ["zzzz".to_string()].into();
        assert!(draw_unseen(&mut deck, &outside).is_some());
    }

    fn one_letter_apart(a: &str, b: &str) -> bool {
        let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
        a.len() == b.len() && a.iter().zip(&b).filter(|(x, y)| x != y).count() == 1
    }

    /// The word without its diacritics, as a forgiving comparison sees it.
    fn stripped(w: &str) -> String {
        use unicode_normalization::UnicodeNormalization;
        w.nfd()
            .filter(|c| !unicode_normalization::char::is_combining_mark(*c))
            .collect()
    }

    fn keeps_the_promises(words: &[&str], min: usize) {
        use unicode_normalization::UnicodeNormalization;
        assert!(words.len() >= min, "{}", words.len());
        for (i, a) in words.iter().enumerate() {
            let n = a.chars().count();
            assert!((4..=8).contains(&n) && a.chars().all(char::is_lowercase), "{a}");
            assert_eq!(a.nfc().collect::<String>(), *a, "{a} is not NFC");
            for b in &words[i + 1..] {
                for (x, y) in [(a.to_string(), b.to_string()), (stripped(a), stripped(b))] {
                    assert_ne!(x, y, "{a} / {b}");
                    assert!(!x.starts_with(&y) && !y.starts_with(&x), "{a} / {b}");
                    assert!(!one_letter_apart(&x, &y), "{a} / {b}");
                }
            }
        }
    }

    #[test]
    fn the_list_keeps_its_promises() {
        let words = all();
        assert!(words.iter().all(|w| w.bytes().all(|b| b.is_ascii_lowercase())));
        keeps_the_promises(&words, 150);
    }

    #[test]
    fn the_label_font_draws_every_word_of_every_list() {
        for language in Language::ALL {
            for w in list(language) {
                let missing = diaphane_renderer::labels::missing_glyphs(w);
                assert!(missing.is_empty(), "{language}: {w} lacks {missing:?}");
            }
        }
        // The check can fail: a letter outside DejaVu Sans is caught.
        assert_eq!(
            diaphane_renderer::labels::missing_glyphs("a\u{10FFFD}"),
            vec!['\u{10FFFD}']
        );
    }

    #[test]
    fn every_language_s_list_keeps_the_same_promises() {
        for language in Language::ALL {
            keeps_the_promises(&list(language), 150);
        }
        // The Czech list is there for its marks.
        let cs = list(Language::Czech);
        let marked = cs.iter().filter(|w| stripped(w) != **w).count();
        assert!(marked * 3 >= cs.len(), "{marked} of {}", cs.len());
    }

    #[test]
    fn a_deck_deals_every_word_once_before_repeating() {
        let n = all().len();
        let mut deck = Deck::new(3);
        let mut seen: Vec<String> = (0..n).map(|_| deck.draw()).collect();
        seen.sort();
        seen.dedup();
        assert_eq!(seen.len(), n);
        // And the same seed deals the same order.
        let a: Vec<String> = (0..5)
            .map({
                let mut d = Deck::new(9);
                move |_| d.draw()
            })
            .collect();
        let b: Vec<String> = (0..5)
            .map({
                let mut d = Deck::new(9);
                move |_| d.draw()
            })
            .collect();
        assert_eq!(a, b);
    }

    #[test]
    fn pairs_never_repeat_a_word_even_across_a_reshuffle() {
        let n = all().len();
        let mut deck = Deck::new(5);
        for _ in 0..3 * n {
            let [a, b] = deck.draw_pair();
            assert_ne!(a, b);
        }
    }
}
