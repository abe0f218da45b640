//! Rust tokenisation and embeddings against Python (HF tokenizer ids, sentence-transformers
//! embeddings) on the 53 sentences of models/export_text_encoder.py.
//! Tolerance: token ids exact; embedding cosine ≥ 0.99999 (tract vs PyTorch f32).

use ltm_sim::npy;
use ltm_text::{MAX_TOKENS, TextEncoder, default_model_dir};

fn repo_text() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/text")
}

fn sentences() -> Vec<String> {
    let raw = std::fs::read_to_string(repo_text().join("golden_sentences.json")).unwrap();
    // The file is a JSON list of strings; parse it with the tiny subset we need.
    let v: Vec<String> = parse_json_strings(&raw);
    assert_eq!(v.len(), 53);
    v
}

fn parse_json_strings(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut chars = s.chars().peekable();
    while let Some(c) = chars.next() {
        if c != '"' {
            continue;
        }
        let mut cur = String::new();
        while let Some(c) = chars.next() {
            match c {
                '"' => break,
                '\\' => match chars.next() {
                    Some('n') => cur.push('\n'),
                    Some('t') => cur.push('\t'),
                    Some('u') => {
                        let h: String = (0..4).filter_map(|_| chars.next()).collect();
                        let mut cp = u32::from_str_radix(&h, 16).unwrap();
                        if (0xD800..0xDC00).contains(&cp) {
                            // surrogate pair
                            assert_eq!(chars.next(), Some('\\'));
                            assert_eq!(chars.next(), Some('u'));
                            let l: String = (0..4).filter_map(|_| chars.next()).collect();
                            let lo = u32::from_str_radix(&l, 16).unwrap();
                            cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
                        }
                        cur.push(char::from_u32(cp).unwrap());
                    }
                    Some(o) => cur.push(o),
                    None => break,
                },
                o => cur.push(o),
            }
        }
        out.push(cur);
    }
    out
}

#[test]
fn token_ids_match_the_hf_tokenizer() {
    let enc = TextEncoder::load(default_model_dir()).unwrap();
    let want = npy::read::<i64>(repo_text().join("golden_ids.npy")).unwrap();
    assert_eq!(want.shape[1], MAX_TOKENS);
    let mut bad = Vec::new();
    for (i, s) in sentences().iter().enumerate() {
        let (ids, _) = enc.tokenizer().encode_padded::<MAX_TOKENS>(s);
        let w = &want.data[i * MAX_TOKENS..(i + 1) * MAX_TOKENS];
        if ids[..] != w[..] {
            bad.push(format!("{s:?}: got {:?}\n want {:?}", &ids[..12], &w[..12]));
        }
    }
    assert!(bad.is_empty(), "{} mismatches:\n{}", bad.len(), bad.join("\n"));
}

#[test]
fn embeddings_match_sentence_transformers() {
    let enc = TextEncoder::load(default_model_dir()).unwrap();
    let want = npy::read::<f32>(repo_text().join("golden_embeddings.npy")).unwrap();
    let d = want.shape[1];
    let mut worst = 1.0f32;
    for (i, s) in sentences().iter().enumerate() {
        let e = enc.embed(s).unwrap();
        let w = &want.data[i * d..(i + 1) * d];
        let cos: f32 = e.iter().zip(w).map(|(a, b)| a * b).sum();
        worst = worst.min(cos);
        assert!(cos >= 0.99999, "{s:?}: cosine {cos}");
    }
    println!("min cosine over 53 sentences: {worst}");
    // the cache returns the same vector
    let a = enc.embed("open the drawer").unwrap();
    assert_eq!(a, enc.embed("open the drawer").unwrap());
}

#[test]
fn missing_model_dir_is_a_named_error() {
    let e = TextEncoder::load("/nonexistent/ltm-text").unwrap_err();
    assert!(format!("{e:#}").contains("vocab.txt"), "{e:#}");
}
