//! Label texts: the bundled word list (`generator/assets/words.txt`, public domain),
//! dealt from a deck shuffled by the recipe's seed, so that no word repeats within a
//! package until the list is exhausted (then the deck is reshuffled).

use crate::rng::Stream;

static WORDS: &str = include_str!("../assets/words.txt");

/// The words of the bundled list, in file order.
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
}

impl Deck {
    pub fn new(seed: u64) -> Deck {
        Deck {
            rng: Stream::new(seed, "words"),
            cards: Vec::new(),
        }
    }

    pub fn draw(&mut self) -> String {
        if self.cards.is_empty() {
            let mut cards = all();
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
    let n = all().len();
    if n <= seen.iter().filter(|w| all().contains(&w.as_str())).count() {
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
        a.len() == b.len() && a.bytes().zip(b.bytes()).filter(|(x, y)| x != y).count() == 1
    }

    #[test]
    fn the_list_keeps_its_promises() {
        let words = all();
        assert!(words.len() >= 150, "{}", words.len());
        for (i, a) in words.iter().enumerate() {
            assert!(
                (4..=8).contains(&a.len()) && a.bytes().all(|b| b.is_ascii_lowercase()),
                "{a}"
            );
            for b in &words[i + 1..] {
                assert_ne!(a, b);
                assert!(!a.starts_with(b) && !b.starts_with(a), "{a} / {b}");
                assert!(!one_letter_apart(a, b), "{a} / {b}");
            }
        }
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
