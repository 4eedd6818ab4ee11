//! `docs/parameters.md` is generated from the parameter declaration; this test fails when it
//! is stale. Regenerate with `FTQUAD_BLESS=1 cargo test -p ftquad-fcs --test parameters_doc`.

use std::path::PathBuf;

#[test]
fn parameters_doc_is_up_to_date() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/parameters.md");
    let want = fcs::params::markdown_table();
    if std::env::var_os("FTQUAD_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&path, &want).expect("write docs/parameters.md");
        return;
    }
    let have = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        have == want,
        "docs/parameters.md is stale (or missing): regenerate it with\n\n    FTQUAD_BLESS=1 cargo test -p ftquad-fcs --test parameters_doc\n"
    );
}
