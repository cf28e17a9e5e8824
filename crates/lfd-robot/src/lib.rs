//! lfd-robot
