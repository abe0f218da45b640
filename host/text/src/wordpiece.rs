//! BERT's uncased tokenisation: clean text, space out CJK ideographs, strip accents (NFD,
//! drop combining marks), lowercase, split on whitespace and punctuation, then greedy
//! longest-match WordPiece with `##` continuations over `vocab.txt`.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use unicode_general_category::{GeneralCategory as G, get_general_category};
use unicode_normalization::UnicodeNormalization;

/// Longest word WordPiece tries to split; longer words become `[UNK]`.
const MAX_WORD_CHARS: usize = 100;

/// A WordPiece vocabulary.
#[derive(Debug, Clone)]
pub struct WordPiece {
    vocab: HashMap<String, i64>,
    cls: i64,
    sep: i64,
    unk: i64,
    pad: i64,
}

fn is_control(c: char) -> bool {
    if matches!(c, '\t' | '\n' | '\r') {
        return false;
    }
    matches!(get_general_category(c), G::Control | G::Format | G::PrivateUse | G::Surrogate | G::Unassigned)
}

fn is_whitespace(c: char) -> bool {
    matches!(c, ' ' | '\t' | '\n' | '\r') || get_general_category(c) == G::SpaceSeparator
}

fn is_punctuation(c: char) -> bool {
    let cp = c as u32;
    if (33..=47).contains(&cp) || (58..=64).contains(&cp) || (91..=96).contains(&cp) || (123..=126).contains(&cp) {
        return true;
    }
    matches!(
        get_general_category(c),
        G::ConnectorPunctuation
            | G::DashPunctuation
            | G::OpenPunctuation
            | G::ClosePunctuation
            | G::InitialPunctuation
            | G::FinalPunctuation
            | G::OtherPunctuation
    )
}

fn is_cjk(c: char) -> bool {
    let cp = c as u32;
    matches!(cp,
        0x4E00..=0x9FFF | 0x3400..=0x4DBF | 0x20000..=0x2A6DF | 0x2A700..=0x2B73F
        | 0x2B740..=0x2B81F | 0x2B820..=0x2CEAF | 0xF900..=0xFAFF | 0x2F800..=0x2FA1F)
}

/// Normalises and splits `text` into words and punctuation marks.
pub fn pre_tokenize(text: &str) -> Vec<String> {
    let mut cleaned = String::with_capacity(text.len());
    for c in text.chars() {
        if c == '\0' || c == '\u{fffd}' || is_control(c) {
            continue;
        }
        if is_whitespace(c) {
            cleaned.push(' ');
        } else if is_cjk(c) {
            cleaned.push(' ');
            cleaned.push(c);
            cleaned.push(' ');
        } else {
            cleaned.push(c);
        }
    }
    let stripped: String = cleaned.nfd().filter(|&c| get_general_category(c) != G::NonspacingMark).collect();
    let lower = stripped.to_lowercase();
    let mut words = Vec::new();
    for w in lower.split(is_whitespace).filter(|w| !w.is_empty()) {
        let mut cur = String::new();
        for c in w.chars() {
            if is_punctuation(c) {
                if !cur.is_empty() {
                    words.push(std::mem::take(&mut cur));
                }
                words.push(c.to_string());
            } else {
                cur.push(c);
            }
        }
        if !cur.is_empty() {
            words.push(cur);
        }
    }
    words
}

impl WordPiece {
    /// Reads a `vocab.txt` (one token per line, id = line number).
    pub fn from_vocab_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).with_context(|| format!("reading vocabulary {}", path.display()))?;
        Self::from_vocab(&text).with_context(|| format!("vocabulary {}", path.display()))
    }

    /// Parses a vocabulary's text.
    pub fn from_vocab(text: &str) -> Result<Self> {
        let vocab: HashMap<String, i64> = text.lines().enumerate().map(|(i, t)| (t.to_string(), i as i64)).collect();
        let id = |t: &str| vocab.get(t).copied().with_context(|| format!("vocabulary has no {t}"));
        let (cls, sep, unk, pad) = (id("[CLS]")?, id("[SEP]")?, id("[UNK]")?, id("[PAD]")?);
        if vocab.len() < 5 {
            bail!("vocabulary has only {} entries", vocab.len());
        }
        Ok(WordPiece { vocab, cls, sep, unk, pad })
    }

    fn word_pieces(&self, word: &str, out: &mut Vec<i64>) {
        let chars: Vec<char> = word.chars().collect();
        if chars.len() > MAX_WORD_CHARS {
            out.push(self.unk);
            return;
        }
        let mark = out.len();
        let mut start = 0;
        while start < chars.len() {
            let mut end = chars.len();
            let mut found = None;
            while start < end {
                let mut piece: String = chars[start..end].iter().collect();
                if start > 0 {
                    piece.insert_str(0, "##");
                }
                if let Some(&id) = self.vocab.get(&piece) {
                    found = Some(id);
                    break;
                }
                end -= 1;
            }
            let Some(id) = found else {
                out.truncate(mark);
                out.push(self.unk);
                return;
            };
            out.push(id);
            start = end;
        }
    }

    /// Token ids without `[CLS]`/`[SEP]`.
    pub fn tokenize(&self, text: &str) -> Vec<i64> {
        let mut ids = Vec::new();
        for w in pre_tokenize(text) {
            self.word_pieces(&w, &mut ids);
        }
        ids
    }

    /// `[CLS] tokens… [SEP]`, cut to `N` tokens, zero-padded, with its attention mask.
    pub fn encode_padded<const N: usize>(&self, text: &str) -> ([i64; N], [i64; N]) {
        let mut ids = [self.pad; N];
        let mut mask = [0i64; N];
        let toks = self.tokenize(text);
        let body = toks.len().min(N.saturating_sub(2));
        let seq = std::iter::once(self.cls).chain(toks.into_iter().take(body)).chain(std::iter::once(self.sep));
        for (i, t) in seq.take(N).enumerate() {
            ids[i] = t;
            mask[i] = 1;
        }
        (ids, mask)
    }
}
