//! lfd-task
