//! The model file round trip is bit-exact and every kind of damage is refused with its reason.

use kmpc_koopman::file::{self, seal, ModelFileError};
use kmpc_koopman::{train, KoopmanModel, TrainSpec};
use kmpc_vehicle::params::Params;

/// One small model shared by the tests (training in a debug build takes seconds).
fn small_model() -> KoopmanModel {
    static MODEL: std::sync::OnceLock<KoopmanModel> = std::sync::OnceLock::new();
    MODEL
        .get_or_init(|| {
            let mut spec = TrainSpec::standard("lhs-cr70").unwrap();
            spec.samples = 600;
            train(&spec, &Params::hmmwv()).unwrap()
        })
        .clone()
}

fn bits(m: &KoopmanModel) -> Vec<u64> {
    m.a.iter()
        .chain(m.b.iter())
        .chain(m.n.iter().flat_map(|n| n.iter()))
        .map(|v| v.to_bits())
        .collect()
}

/// Splits a file text into its payload.
fn payload(text: &str) -> &str {
    text.split_once('\n').unwrap().1
}

#[test]
fn round_trip_is_bit_exact() {
    let model = small_model();
    let text = file::to_text(&model).unwrap();
    let back = file::from_text(&text, "mem.kmodel").unwrap();
    assert_eq!(bits(&back), bits(&model));
    assert_eq!(back, model);
    assert_eq!(file::to_text(&back).unwrap(), text);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.kmodel");
    std::fs::write(&path, &text).unwrap();
    assert_eq!(file::load(&path).unwrap(), model);
}

#[test]
fn damage_is_refused_with_the_reason() {
    let text = file::to_text(&small_model()).unwrap();
    let body = payload(&text).to_string();
    let name = "damaged.kmodel";
    let check = |t: &str, want: fn(&ModelFileError) -> bool, words: &str| {
        let err = file::from_text(t, name).unwrap_err();
        let msg = err.to_string();
        assert!(want(&err), "unexpected error kind: {msg}");
        assert!(
            msg.contains(name) && msg.contains(words),
            "message `{msg}` lacks `{words}`"
        );
    };
    // Wrong version.
    let v2 = text.replacen("kmpc-koopman-model 1 ", "kmpc-koopman-model 2 ", 1);
    check(
        &v2,
        |e| matches!(e, ModelFileError::Version { .. }),
        "version 2",
    );
    // Not a model file at all.
    check(
        "hello\nworld",
        |e| matches!(e, ModelFileError::NotAModel { .. }),
        "not a kmpc model file",
    );
    // Truncated.
    check(
        &text[..text.len() - 100],
        |e| matches!(e, ModelFileError::Length { .. }),
        "truncated",
    );
    // Same length, one digit changed: checksum.
    let pos = body.find("\"row_major\":[").unwrap() + 14;
    let mut flipped = body.clone().into_bytes();
    flipped[pos] = if flipped[pos] == b'1' { b'2' } else { b'1' };
    let flipped = format!(
        "{}\n{}",
        text.split_once('\n').unwrap().0,
        String::from_utf8(flipped).unwrap()
    );
    check(
        &flipped,
        |e| matches!(e, ModelFileError::Checksum { .. }),
        "SHA-256",
    );
    // Wrong dimensions, correctly sealed.
    let dims = seal(&body.replacen("\"nz\":72", "\"nz\":71", 1));
    check(
        &dims,
        |e| matches!(e, ModelFileError::Dimensions { .. }),
        "nz = 71",
    );
    let start = body.find("\"b\":{\"rows\":72").unwrap();
    let short_b = seal(&format!(
        "{}\"b\":{{\"rows\":71{}",
        &body[..start],
        &body[start + 14..]
    ));
    check(
        &short_b,
        |e| matches!(e, ModelFileError::Dimensions { .. }),
        "B is 71x2",
    );
    // A non-finite entry (NaN/inf are stored as null), correctly sealed.
    let a = body.find("\"a\":{").unwrap();
    let first = a + body[a..].find("\"row_major\":[").unwrap() + 13;
    let end = first + body[first..].find(',').unwrap();
    let nan = seal(&format!("{}null{}", &body[..first], &body[end..]));
    check(
        &nan,
        |e| matches!(e, ModelFileError::NonFinite { .. }),
        "non-finite entry in A",
    );
    // Malformed JSON, correctly sealed.
    check(
        &seal(&body[..body.len() - 1]),
        |e| matches!(e, ModelFileError::Syntax { .. }),
        "malformed",
    );
    // A missing file names the path.
    let err = file::load(std::path::Path::new("/nonexistent/x.kmodel")).unwrap_err();
    assert!(err.to_string().contains("/nonexistent/x.kmodel"));
}

#[test]
fn non_finite_models_are_never_written() {
    let mut model = small_model();
    model.a[(3, 4)] = f64::NAN;
    let err = file::to_text(&model).unwrap_err();
    assert!(err.to_string().contains("non-finite"), "{err}");
}
