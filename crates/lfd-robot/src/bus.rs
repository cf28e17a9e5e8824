//! The bus the robot's loops run against: the one trait and the in-memory
//! bus of tests (`lfd-rmp`), and SocketCAN behind it (`lfd-can`).

pub use lfd_can::{RealtimeClock, SocketBus};
pub use lfd_rmp::bus::{Bus, BusFrame, MemoryBus, MemoryBusError};
