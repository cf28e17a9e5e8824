//! lfd-policy
