//! Dev-only helpers for the tests.
