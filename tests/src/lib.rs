//! Integration tests of the kmpc workspace live in `tests/`.
