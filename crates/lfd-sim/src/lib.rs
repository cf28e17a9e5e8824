//! lfd-sim
