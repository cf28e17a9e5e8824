//! CAN error frames as data: what the kernel reports about the bus itself
//! (bus-off, error-passive, lost arbitration, protocol violations, missing
//! ACKs, a controller restart), decoded into the classes of Linux's
//! `linux/can/error.h`.
//!
//! A SocketCAN socket subscribed with `CAN_RAW_ERR_FILTER` delivers these as
//! frames with `CAN_ERR_FLAG` set: the class bits are in the identifier and
//! details in the data bytes. [`crate::Bus::take_error_frame`] hands them to
//! the loops; the recorder and the runtime log them on `/can/error`, and the
//! runtime holds the robot on bus-off and error-passive
//! ([`ErrorFrame::holds_robot`]). Pure: no I/O.

/// Class bits of an error frame's identifier (`linux/can/error.h`).
pub mod class {
    /// TX timeout (by netdevice driver).
    pub const TX_TIMEOUT: u32 = 0x0001;
    /// Lost arbitration.
    pub const LOST_ARBITRATION: u32 = 0x0002;
    /// Controller problems (details in data byte 1).
    pub const CONTROLLER: u32 = 0x0004;
    /// Protocol violations (details in data bytes 2 and 3).
    pub const PROTOCOL: u32 = 0x0008;
    /// Transceiver status.
    pub const TRANSCEIVER: u32 = 0x0010;
    /// No ACK received on transmission.
    pub const ACK: u32 = 0x0020;
    /// Bus off.
    pub const BUS_OFF: u32 = 0x0040;
    /// Bus error (may flood).
    pub const BUS_ERROR: u32 = 0x0080;
    /// Controller restarted.
    pub const RESTARTED: u32 = 0x0100;
    /// Error counters in data bytes 6 and 7.
    pub const COUNTERS: u32 = 0x0200;
    /// Every class: the value of `CAN_ERR_MASK` restricted to known bits.
    pub const ALL: u32 = 0x03FF;
}

/// Controller problem bits (data byte 1 of a [`class::CONTROLLER`] frame).
pub mod controller {
    /// RX buffer overflow.
    pub const RX_OVERFLOW: u8 = 0x01;
    /// TX buffer overflow.
    pub const TX_OVERFLOW: u8 = 0x02;
    /// Reached warning level for RX errors.
    pub const RX_WARNING: u8 = 0x04;
    /// Reached warning level for TX errors.
    pub const TX_WARNING: u8 = 0x08;
    /// Reached error-passive status for RX.
    pub const RX_PASSIVE: u8 = 0x10;
    /// Reached error-passive status for TX.
    pub const TX_PASSIVE: u8 = 0x20;
    /// Recovered to error-active state.
    pub const ACTIVE: u8 = 0x40;
}

/// Names of the classes, in bit order, as `/can/error` and `lfd log info`
/// write them.
const CLASS_NAMES: [(u32, &str); 10] = [
    (class::TX_TIMEOUT, "tx_timeout"),
    (class::LOST_ARBITRATION, "lost_arbitration"),
    (class::CONTROLLER, "controller"),
    (class::PROTOCOL, "protocol"),
    (class::TRANSCEIVER, "transceiver"),
    (class::ACK, "ack"),
    (class::BUS_OFF, "bus_off"),
    (class::BUS_ERROR, "bus_error"),
    (class::RESTARTED, "restarted"),
    (class::COUNTERS, "counters"),
];

/// Names of the controller details.
const CONTROLLER_NAMES: [(u8, &str); 7] = [
    (controller::RX_OVERFLOW, "rx_overflow"),
    (controller::TX_OVERFLOW, "tx_overflow"),
    (controller::RX_WARNING, "rx_warning"),
    (controller::TX_WARNING, "tx_warning"),
    (controller::RX_PASSIVE, "rx_passive"),
    (controller::TX_PASSIVE, "tx_passive"),
    (controller::ACTIVE, "active"),
];

/// One error frame as the kernel delivered it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ErrorFrame {
    /// Index of the interface in [`crate::Bus::ifaces`].
    pub iface: usize,
    /// Receive time (ns since the Unix epoch).
    pub time_ns: u64,
    /// The class bits (the identifier without `CAN_ERR_FLAG`).
    pub class_bits: u32,
    /// The data bytes (details per class).
    pub data: [u8; 8],
}

impl ErrorFrame {
    /// The class names set in this frame, in bit order (unknown bits are
    /// not named; [`ErrorFrame::class_bits`] keeps them).
    pub fn classes(&self) -> impl Iterator<Item = &'static str> + '_ {
        CLASS_NAMES
            .iter()
            .filter(|(bit, _)| self.class_bits & bit != 0)
            .map(|(_, name)| *name)
    }

    /// The controller details (data byte 1) of a controller-class frame.
    pub fn controller_details(&self) -> impl Iterator<Item = &'static str> + '_ {
        let byte = if self.class_bits & class::CONTROLLER != 0 {
            self.data[1]
        } else {
            0
        };
        CONTROLLER_NAMES
            .iter()
            .filter(move |(bit, _)| byte & bit != 0)
            .map(|(_, name)| *name)
    }

    /// Bus-off: the controller has left the bus.
    pub fn is_bus_off(&self) -> bool {
        self.class_bits & class::BUS_OFF != 0
    }

    /// The controller reached error-passive (RX or TX).
    pub fn is_error_passive(&self) -> bool {
        self.class_bits & class::CONTROLLER != 0
            && self.data[1] & (controller::RX_PASSIVE | controller::TX_PASSIVE) != 0
    }

    /// Whether the runtime holds the robot on this frame: bus-off or
    /// error-passive (commands may not reach the robot).
    pub fn holds_robot(&self) -> bool {
        self.is_bus_off() || self.is_error_passive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(class_bits: u32, byte1: u8) -> ErrorFrame {
        ErrorFrame {
            iface: 0,
            time_ns: 0,
            class_bits,
            data: [0, byte1, 0, 0, 0, 0, 0, 0],
        }
    }

    #[test]
    fn classes_are_named_as_the_kernel_reports_them() {
        let f = frame(class::BUS_OFF | class::RESTARTED | 0x8000, 0);
        assert_eq!(f.classes().collect::<Vec<_>>(), ["bus_off", "restarted"]);
        assert!(f.is_bus_off() && f.holds_robot() && !f.is_error_passive());
        let f = frame(
            class::CONTROLLER,
            controller::TX_PASSIVE | controller::RX_WARNING,
        );
        assert_eq!(f.classes().collect::<Vec<_>>(), ["controller"]);
        assert_eq!(
            f.controller_details().collect::<Vec<_>>(),
            ["rx_warning", "tx_passive"]
        );
        assert!(f.is_error_passive() && f.holds_robot());
        let warning = frame(class::CONTROLLER, controller::TX_WARNING);
        assert!(!warning.holds_robot(), "a warning is logged, not a hold");
        let arb = frame(class::LOST_ARBITRATION, controller::TX_PASSIVE);
        assert!(
            !arb.holds_robot(),
            "byte 1 means nothing without the controller class"
        );
        assert_eq!(arb.controller_details().count(), 0);
    }
}
