//! The bus health check behind `lfd-record --check`: listen for a few
//! seconds and say whether the bus is ready for a recording or a run, and
//! what to do if not.
//!
//! In: a [`Bus`] (SocketCAN on the robot, `MemoryBus` in tests) and how long
//! to listen. Out: a [`HealthReport`]: per interface the frames seen per
//! status id and their rates against the protocol's 100 Hz, the share of
//! complete status cycles (`lfd_rmp::CycleAssembler`'s counts), CAN error
//! frames by class, 0x413 motion commands from another sender, kernel
//! drops, which profile the traffic fits, and a list of problems each with
//! its remedy. Sends nothing.
//!
//! Which profile: the RMP 50/100 and RMP 200/400 send the same identifiers
//! in the same layout at the same rate; only the scale factors differ, and
//! nothing on the wire names the model. So the check says the traffic fits
//! "rmp200 or rmp100" and that the choice is by the model plate; it only
//! tells apart the classic protocol from the RMP 210/220/440 one (0x500 /
//! 0x501 frames, `shared/RMP-PROTOCOL.md`), which this project does not
//! speak.

use std::collections::BTreeMap;
use std::fmt;

use lfd_rmp::{Bus, CycleAssembler, CycleStats, RobotProfile, id};
use serde::Serialize;

use crate::Error;

/// The protocol's status rate (Hz).
pub const EXPECTED_STATUS_HZ: f64 = 100.0;
/// A status id whose rate is off by more than this share is a problem.
pub const RATE_TOLERANCE: f64 = 0.15;
/// Below this share of complete cycles the traffic is partial.
pub const MIN_COMPLETE_SHARE: f64 = 0.95;
/// The bitrate of the RMP's CAN bus (bit/s, `shared/RMP-PROTOCOL.md`): the
/// same for every classic model, so it is not a profile field.
pub const RMP_BITRATE_BPS: u32 = 500_000;

/// The status ids of one cycle (0x400..=0x407).
pub const STATUS_IDS: [u16; 8] = [
    id::CYCLE_START,
    id::ATTITUDE,
    id::WHEEL_SPEEDS,
    id::WHEEL_DISPLACEMENT,
    id::DISPLACEMENT,
    id::MOTOR_TORQUE,
    id::BATTERY_AND_MODE,
    id::COMMAND_ECHO,
];

/// Identifiers of the RMP 210/220/440 protocol (not spoken here).
const OTHER_PROTOCOL_IDS: [u16; 2] = [0x500, 0x501];

/// One status id's traffic.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdRate {
    /// The identifier (hex in the text).
    pub id: u16,
    /// Frames seen.
    pub frames: u64,
    /// Frames per second over the listening time.
    pub rate_hz: f64,
}

/// What one interface carried.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InterfaceHealth {
    /// Interface name.
    pub iface: String,
    /// Every frame seen.
    pub frames: u64,
    /// The status ids 0x400..=0x407.
    pub status: Vec<IdRate>,
    /// Frames by any other id (hex id -> count).
    pub other_ids: BTreeMap<String, u64>,
    /// Status cycles and their defects.
    pub cycles: CycleStats,
    /// Complete cycles / cycles (0 when none).
    pub complete_share: f64,
    /// 0x413 motion or configuration commands seen: another sender.
    pub commands_seen: u64,
    /// Error frames by class (and `controller_<detail>`).
    pub errors: BTreeMap<String, u64>,
    /// Kernel receive-queue drops during the check.
    pub kernel_drops: u64,
}

/// A problem and what to do about it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Problem {
    /// Short name: `silent`, `wrong_bitrate_or_wiring`, `partial_traffic`,
    /// `status_rate`, `another_commander`, `bus_errors`, `other_protocol`,
    /// `kernel_drops`.
    pub kind: &'static str,
    /// The interface.
    pub iface: String,
    /// What was seen and what to do.
    pub advice: String,
}

/// The check's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HealthReport {
    /// Seconds listened.
    pub listened_s: f64,
    /// Per interface.
    pub interfaces: Vec<InterfaceHealth>,
    /// Which profile the traffic fits.
    pub profile_fit: String,
    /// Problems; none means healthy.
    pub problems: Vec<Problem>,
}

impl HealthReport {
    /// No problem found.
    pub fn healthy(&self) -> bool {
        self.problems.is_empty()
    }
}

#[derive(Default)]
struct Acc {
    frames: u64,
    by_id: BTreeMap<u16, u64>,
    asm: CycleAssembler,
    errors: BTreeMap<String, u64>,
    first_drops: Option<u32>,
    last_drops: u32,
}

/// Listens on every interface of `bus` for `seconds` (or until `stop`),
/// then judges. Sends nothing.
pub fn check_bus<B: Bus>(
    bus: &mut B,
    seconds: f64,
    stop: &dyn Fn() -> bool,
) -> Result<HealthReport, Error> {
    let names: Vec<String> = bus.ifaces().to_vec();
    let mut acc: Vec<Acc> = names.iter().map(|_| Acc::default()).collect();
    let profile = RobotProfile::rmp200();
    let start_ns = bus.now_ns();
    let end_ns = start_ns.saturating_add((seconds * 1e9).round() as u64);
    loop {
        let now = bus.now_ns();
        if now >= end_ns || stop() {
            break;
        }
        let got = bus
            .recv((end_ns - now).min(50_000_000))
            .map_err(|e| Error::bus(&e))?;
        if let Some(rx) = got
            && let Some(a) = acc.get_mut(rx.iface)
        {
            a.frames += 1;
            *a.by_id.entry(rx.frame.id).or_default() += 1;
            a.asm.push_frame(rx.time_ns, &rx.frame, &profile);
            a.first_drops.get_or_insert(rx.drops_total);
            a.last_drops = rx.drops_total;
        }
        while let Some(e) = bus.take_error_frame() {
            if let Some(a) = acc.get_mut(e.iface) {
                let rec = lfd_log::CanErrorRecord::new(0, &e);
                for k in rec.count_keys() {
                    *a.errors.entry(k).or_default() += 1;
                }
            }
        }
    }
    let listened_s = (bus.now_ns().saturating_sub(start_ns) as f64 * 1e-9).max(1e-9);
    let mut interfaces = Vec::new();
    let mut problems = Vec::new();
    for (name, mut a) in names.into_iter().zip(acc) {
        a.asm.finish();
        let cycles = a.asm.stats();
        let h = judge(name, a, cycles, listened_s, &mut problems);
        interfaces.push(h);
    }
    let any_status = interfaces
        .iter()
        .any(|i| i.status.iter().any(|s| s.frames > 0));
    let profile_fit = if any_status {
        "rmp200 or rmp100: the classic RMP protocol (0x400..0x407); the RMP 50/100 and \
         200/400 send the same frames, only the scales differ, so nothing on the wire tells \
         them apart: choose --profile by the robot's model plate"
            .to_string()
    } else if problems.iter().any(|p| p.kind == "other_protocol") {
        "neither: this looks like the RMP 210/220/440 protocol, which lfd does not speak".into()
    } else {
        "unknown: no RMP status traffic".into()
    };
    Ok(HealthReport {
        listened_s,
        interfaces,
        profile_fit,
        problems,
    })
}

fn judge(
    iface: String,
    a: Acc,
    cycles: CycleStats,
    listened_s: f64,
    problems: &mut Vec<Problem>,
) -> InterfaceHealth {
    let status: Vec<IdRate> = STATUS_IDS
        .iter()
        .map(|&sid| {
            let frames = a.by_id.get(&sid).copied().unwrap_or(0);
            IdRate {
                id: sid,
                frames,
                rate_hz: frames as f64 / listened_s,
            }
        })
        .collect();
    let other_ids: BTreeMap<String, u64> = a
        .by_id
        .iter()
        .filter(|(k, _)| !STATUS_IDS.contains(k))
        .map(|(k, v)| (format!("0x{k:03x}"), *v))
        .collect();
    let commands_seen = a.by_id.get(&id::COMMAND).copied().unwrap_or(0);
    let complete = cycles.cycles.saturating_sub(cycles.incomplete_cycles);
    let complete_share = if cycles.cycles == 0 {
        0.0
    } else {
        complete as f64 / cycles.cycles as f64
    };
    let kernel_drops = u64::from(
        a.last_drops
            .wrapping_sub(a.first_drops.unwrap_or(a.last_drops)),
    );
    let mut add = |kind: &'static str, advice: String| {
        problems.push(Problem {
            kind,
            iface: iface.clone(),
            advice,
        })
    };
    let error_total: u64 = a
        .errors
        .iter()
        .filter(|(k, _)| !k.starts_with("controller_"))
        .map(|(_, v)| v)
        .sum();
    let status_frames: u64 = status.iter().map(|s| s.frames).sum();
    if a.frames == 0 && error_total == 0 {
        add(
            "silent",
            format!(
                "no frame in {listened_s:.1} s: is the RMP powered on (green button)? Is the \
                 interface up at {RMP_BITRATE_BPS} bit/s (`ip -details link show {iface}`)? Is \
                 the cable on a CU channel?"
            ),
        );
    } else if status_frames == 0 && error_total > 0 {
        add(
            "wrong_bitrate_or_wiring",
            format!(
                "{error_total} error frames and no status: most likely the wrong bitrate (the \
                 RMP runs at {RMP_BITRATE_BPS} bit/s: `ip link set {iface} down; ip link set \
                 {iface} type can bitrate {RMP_BITRATE_BPS} restart-ms 100; ip link set {iface} \
                 up`), else wiring or termination"
            ),
        );
    }
    if OTHER_PROTOCOL_IDS.iter().any(|i| a.by_id.contains_key(i)) {
        add(
            "other_protocol",
            "0x500/0x501 frames: an RMP 210/220/440 protocol, not spoken by lfd".into(),
        );
    }
    if status_frames > 0 {
        let missing: Vec<String> = status
            .iter()
            .filter(|s| s.frames == 0)
            .map(|s| format!("0x{:03x}", s.id))
            .collect();
        if !missing.is_empty() || complete_share < MIN_COMPLETE_SHARE {
            add(
                "partial_traffic",
                format!(
                    "{:.0} % of {} status cycles complete{}: check that the RMP is fully \
                     booted and nothing filters frames; a recording would miss state",
                    complete_share * 100.0,
                    cycles.cycles,
                    if missing.is_empty() {
                        String::new()
                    } else {
                        format!(" (never seen: {})", missing.join(" "))
                    }
                ),
            );
        }
        let off: Vec<String> = status
            .iter()
            .filter(|s| {
                s.frames > 0
                    && ((s.rate_hz - EXPECTED_STATUS_HZ).abs() / EXPECTED_STATUS_HZ
                        > RATE_TOLERANCE)
            })
            .map(|s| format!("0x{:03x} at {:.1} Hz", s.id, s.rate_hz))
            .collect();
        if !off.is_empty() {
            add(
                "status_rate",
                format!(
                    "expected about {EXPECTED_STATUS_HZ:.0} Hz per status id, saw {}: frames are \
                     lost (bus errors, an overloaded host) or this is not an RMP",
                    off.join(", ")
                ),
            );
        }
    }
    if commands_seen > 0 {
        add(
            "another_commander",
            format!(
                "{commands_seen} 0x413 commands ({:.1} Hz) from another sender: stop it (another \
                 lfd-teleop or lfd-run, a joystick driver) before lfd-run or lfd-teleop; two \
                 commanders fight over the robot",
                commands_seen as f64 / listened_s
            ),
        );
    }
    let serious: u64 = [
        "bus_off",
        "controller_rx_passive",
        "controller_tx_passive",
        "protocol",
    ]
    .iter()
    .map(|k| a.errors.get(*k).copied().unwrap_or(0))
    .sum();
    if serious > 0 && status_frames > 0 {
        add(
            "bus_errors",
            format!(
                "{serious} bus-off / error-passive / protocol errors: check the bitrate \
                 ({RMP_BITRATE_BPS} bit/s), the termination (120 ohm at each end) and the cable"
            ),
        );
    }
    if kernel_drops > 0 {
        add(
            "kernel_drops",
            format!(
                "the kernel dropped {kernel_drops} frames (receive queue full): the host is \
                 overloaded; raise net.core.rmem_max or stop other load"
            ),
        );
    }
    InterfaceHealth {
        iface,
        frames: a.frames,
        status,
        other_ids,
        cycles,
        complete_share,
        commands_seen,
        errors: a.errors,
        kernel_drops,
    }
}

impl fmt::Display for HealthReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "listened {:.1} s", self.listened_s)?;
        for i in &self.interfaces {
            writeln!(f, "{}: {} frames", i.iface, i.frames)?;
            let rates: Vec<String> = i
                .status
                .iter()
                .map(|s| format!("0x{:03x} {:.1} Hz", s.id, s.rate_hz))
                .collect();
            writeln!(
                f,
                "  status     {} (expected {EXPECTED_STATUS_HZ:.0} Hz each)",
                rates.join(", ")
            )?;
            writeln!(
                f,
                "  cycles     {} ({:.1} % complete, {} dropped)",
                i.cycles.cycles,
                i.complete_share * 100.0,
                i.cycles.dropped_cycles
            )?;
            if !i.other_ids.is_empty() {
                let o: Vec<String> = i
                    .other_ids
                    .iter()
                    .map(|(k, v)| format!("{k}={v}"))
                    .collect();
                writeln!(f, "  other ids  {}", o.join(" "))?;
            }
            writeln!(f, "  0x413      {} from another sender", i.commands_seen)?;
            if i.errors.is_empty() {
                writeln!(f, "  errors     none")?;
            } else {
                let e: Vec<String> = i.errors.iter().map(|(k, v)| format!("{k}={v}")).collect();
                writeln!(f, "  errors     {}", e.join(" "))?;
            }
        }
        writeln!(f, "profile    {}", self.profile_fit)?;
        if self.problems.is_empty() {
            writeln!(f, "HEALTHY: ready to record or run")
        } else {
            writeln!(f, "UNHEALTHY:")?;
            for p in &self.problems {
                writeln!(f, "  {} ({}): {}", p.kind, p.iface, p.advice)?;
            }
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfd_rmp::error_frame::{class, controller};
    use lfd_rmp::{ErrorFrame, MemoryBus};

    const T0: u64 = 1_000_000_000_000;

    /// Queues `cycles` 100 Hz status cycles made of `ids` (servo counter in
    /// 0x402 advancing by one).
    fn status(bus: &mut MemoryBus, ids: &[u16], cycles: u64) {
        for c in 0..cycles {
            let t = T0 + c * 10_000_000;
            for (k, &sid) in ids.iter().enumerate() {
                let mut data = [0u8; 8];
                if sid == id::WHEEL_SPEEDS {
                    data[6..8].copy_from_slice(&(c as u16).to_be_bytes());
                }
                bus.push_rx(
                    0,
                    t + k as u64 * 100_000,
                    lfd_rmp::CanFrame::with_data(sid, data),
                    0,
                );
            }
        }
    }

    fn kinds(r: &HealthReport) -> Vec<&'static str> {
        r.problems.iter().map(|p| p.kind).collect()
    }

    #[test]
    fn full_status_at_100_hz_is_healthy() {
        let mut bus = MemoryBus::new(&["can0"], T0);
        status(&mut bus, &STATUS_IDS, 300);
        let r = check_bus(&mut bus, 3.0, &|| false).expect("check");
        assert!(r.healthy(), "{r}");
        let i = &r.interfaces[0];
        assert!(
            i.status.iter().all(|s| (s.rate_hz - 100.0).abs() < 1.0),
            "{r}"
        );
        assert!(i.complete_share > 0.99, "{r}");
        assert!(r.profile_fit.starts_with("rmp200 or rmp100"), "{r}");
        assert!(r.to_string().contains("HEALTHY"));
    }

    #[test]
    fn a_silent_bus_says_to_power_the_rmp_and_check_the_bitrate() {
        let mut bus = MemoryBus::new(&["can0"], T0);
        let r = check_bus(&mut bus, 1.0, &|| false).expect("check");
        assert_eq!(kinds(&r), ["silent"]);
        assert!(r.problems[0].advice.contains("powered"), "{r}");
        assert!(r.profile_fit.starts_with("unknown"), "{r}");
    }

    #[test]
    fn partial_traffic_names_the_missing_ids() {
        let mut bus = MemoryBus::new(&["can0"], T0);
        status(&mut bus, &STATUS_IDS[..5], 200);
        let r = check_bus(&mut bus, 2.0, &|| false).expect("check");
        assert_eq!(kinds(&r), ["partial_traffic"], "{r}");
        assert!(r.problems[0].advice.contains("0x405 0x406 0x407"), "{r}");
    }

    #[test]
    fn a_slow_bus_and_another_commander_are_problems() {
        let mut bus = MemoryBus::new(&["can0"], T0);
        // Every other cycle only: 50 Hz.
        for c in 0..100u64 {
            for (k, &sid) in STATUS_IDS.iter().enumerate() {
                let mut data = [0u8; 8];
                if sid == id::WHEEL_SPEEDS {
                    data[6..8].copy_from_slice(&(c as u16).to_be_bytes());
                }
                let t = T0 + c * 20_000_000 + k as u64 * 100_000;
                bus.push_rx(0, t, lfd_rmp::CanFrame::with_data(sid, data), 0);
            }
            bus.push_rx(
                0,
                T0 + c * 20_000_000 + 5_000_000,
                lfd_rmp::CanFrame::with_data(id::COMMAND, [0; 8]),
                0,
            );
        }
        let r = check_bus(&mut bus, 2.0, &|| false).expect("check");
        assert_eq!(kinds(&r), ["status_rate", "another_commander"], "{r}");
        assert_eq!(r.interfaces[0].commands_seen, 100);
    }

    #[test]
    fn error_frames_are_counted_by_class_and_without_status_mean_the_bitrate() {
        let mut bus = MemoryBus::new(&["can0"], T0);
        for k in 0..5 {
            bus.push_error(ErrorFrame {
                iface: 0,
                time_ns: T0 + k * 1_000_000,
                class_bits: class::PROTOCOL | class::CONTROLLER,
                data: [0, controller::RX_PASSIVE, 0, 0, 0, 0, 0, 0],
            });
        }
        let r = check_bus(&mut bus, 0.5, &|| false).expect("check");
        assert_eq!(kinds(&r), ["wrong_bitrate_or_wiring"], "{r}");
        assert!(r.problems[0].advice.contains("bitrate 500000"), "{r}");
        let e = &r.interfaces[0].errors;
        assert_eq!(e.get("protocol"), Some(&5));
        assert_eq!(e.get("controller_rx_passive"), Some(&5));
    }
}
