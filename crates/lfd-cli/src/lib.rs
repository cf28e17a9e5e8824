//! lfd-cli
