//! The RMP's operational mode: reported in 0x406 (status) and commanded
//! with configuration id 16 (command), so it lives apart from both.

use serde::{Deserialize, Serialize};

/// Operational mode reported in 0x406 (and commanded with config id 16).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OperationalMode {
    /// 0.
    Disabled,
    /// 1.
    Tractor,
    /// 2.
    Balance,
    /// 3.
    PowerDown,
    /// Any other value, kept verbatim.
    Other(u16),
}

impl OperationalMode {
    /// From the wire value.
    pub fn from_raw(v: u16) -> Self {
        match v {
            0 => Self::Disabled,
            1 => Self::Tractor,
            2 => Self::Balance,
            3 => Self::PowerDown,
            other => Self::Other(other),
        }
    }

    /// To the wire value.
    pub fn to_raw(self) -> u16 {
        match self {
            Self::Disabled => 0,
            Self::Tractor => 1,
            Self::Balance => 2,
            Self::PowerDown => 3,
            Self::Other(v) => v,
        }
    }
}
