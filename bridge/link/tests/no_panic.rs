//! Decoding never panics, whatever the bytes.

use footfall_link::{decode_any, Topic};
use proptest::prelude::*;

/// JSON-like text built from the pieces Footfall payloads are made of, so that parsing gets
/// past the first byte and into the validation code.
fn jsonish() -> impl Strategy<Value = String> {
    let token = prop_oneof![
        Just("{".to_string()),
        Just("}".to_string()),
        Just("[".to_string()),
        Just("]".to_string()),
        Just(",".to_string()),
        Just(":".to_string()),
        Just("null".to_string()),
        Just("1e400".to_string()),
        Just("-0".to_string()),
        Just("18446744073709551616".to_string()),
        "-?[0-9]{1,3}(\\.[0-9]{1,3})?".prop_map(|s| s),
        prop::sample::select(vec![
            "header", "stamp", "frame", "seq", "x", "y", "yaw", "radius", "points", "circles", "polygons", "t",
            "samples", "steps", "side", "left", "right", "double", "support", "mode", "com", "cop",
        ])
        .prop_map(|k| format!("\"{k}\"")),
    ];
    prop::collection::vec(token, 0..60).prop_map(|v| v.concat())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..200), topic in 0..Topic::ALL.len()) {
        let _ = decode_any(Topic::ALL[topic], &bytes);
    }

    #[test]
    fn json_like_text(text in jsonish(), topic in 0..Topic::ALL.len()) {
        let _ = decode_any(Topic::ALL[topic], text.as_bytes());
    }
}

#[test]
fn deep_nesting_is_an_error_not_a_stack_overflow() {
    let deep = "[".repeat(100_000);
    for topic in Topic::ALL {
        assert!(decode_any(topic, deep.as_bytes()).is_err());
    }
}
