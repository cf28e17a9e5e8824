//! lfd-log
