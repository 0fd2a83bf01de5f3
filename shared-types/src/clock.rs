//! The clock mode of a run, defined once: the HAL provider chooses it and
//! announces it in the [`crate::TaskBrief`], so no two processes of a run can
//! disagree about how time advances.

use serde::{Deserialize, Serialize};

/// How simulated (or robot) time relates to the wall clock.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[repr(u8)]
pub enum ClockMode {
    /// Deterministic: tick `t+1` starts when every robot sent its command for
    /// `t`; planning latency costs no simulated time (benchmarks, tests).
    #[default]
    Lockstep = 0,
    /// Wall-clock ticks; planning latency costs robot time (deployment).
    Realtime = 1,
}

impl ClockMode {
    /// Every mode in tag order.
    pub const ALL: &'static [ClockMode] = &[ClockMode::Lockstep, ClockMode::Realtime];

    /// Decodes the brief's `clock` tag.
    pub fn from_tag(tag: u8) -> Option<ClockMode> {
        ClockMode::ALL.get(tag as usize).copied()
    }

    /// The wire tag.
    pub const fn tag(self) -> u8 {
        self as u8
    }

    /// The name used on command lines and in results.
    pub const fn name(self) -> &'static str {
        match self {
            ClockMode::Lockstep => "lockstep",
            ClockMode::Realtime => "realtime",
        }
    }
}

impl core::fmt::Display for ClockMode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(feature = "std")]
impl std::str::FromStr for ClockMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ClockMode::ALL
            .iter()
            .copied()
            .find(|m| m.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| format!("unknown clock mode `{s}` (lockstep|realtime)"))
    }
}

#[cfg(test)]
#[cfg(feature = "std")]
mod tests {
    use super::*;

    #[test]
    fn tags_names_and_parsing_round_trip() {
        for &m in ClockMode::ALL {
            assert_eq!(ClockMode::from_tag(m.tag()), Some(m));
            assert_eq!(m.name().parse::<ClockMode>(), Ok(m));
        }
        assert_eq!(ClockMode::from_tag(2), None);
        assert!("wallclock".parse::<ClockMode>().is_err());
    }
}
